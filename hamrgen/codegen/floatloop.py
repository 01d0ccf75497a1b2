"""Float64 reference of the on-board loop, evaluated from the same tick IR as the C core.

:func:`~hamrgen.codegen.realtick.evaluate` runs a transmission's :class:`~hamrgen.codegen.plan.Program` in real
arithmetic: each statement's real coefficients, constant, clamp and gate (the values the
integer statement was quantised from). With numpy operations it is the float loop
(:class:`FloatLoop`, all 4 transmissions of a batch of robots at once); with CasADi
operations it is the CasADi comparison tick (:mod:`hamrgen.codegen.casadi_tick`). The
integer twin and the C printer read the same statements, so the four cannot drift apart.

Per tick, given the raw ADC counts of V^m and V (B, 8): convert with the calibrated LSB
and offsets, run each transmission's estimator, apply the control law, and return DAC
counts (B, 8) (round half up, clipped to the DAC range) and the estimate. This is the
yardstick the fixed-point firmware is measured against.
"""

from __future__ import annotations

import weakref

import numpy as np

from hamrgen.codegen.floatnative import NativeTick
from hamrgen.codegen.plan import LEARN_TAGS, Program, Stmt, build_programs, learning_gains, learning_harmonics
from hamrgen.codegen.realtick import NUMPY, evaluate
from hamrgen.codegen.render import reference_tables
from hamrgen.codegen.twin import (LearnSeq, Sequencer, anchor_tables, guard_table, learning_basis,
                                 learning_gain_inputs, learning_ticks, restart_flags)
from hamrgen.design.pipeline import Design
from hamrgen.robot.shape import N_LEGS



def stack(progs: list[Program]) -> list[Stmt]:
    """The legs' statements as one list with per-leg coefficient vectors (the programs
    share their statement structure), for evaluation on (..., legs) arrays."""
    out = []
    for sts in zip(*(p.stmts for p in progs)):
        st0 = sts[0]
        srcs = list(dict.fromkeys(src for st in sts for _, src in st.real_terms))
        terms = tuple((np.array([dict((s_, c) for c, s_ in st.real_terms).get(src, 0.0)
                                 for st in sts]), src) for src in srcs)
        gate = tuple((g, np.array([st.real_gate[j][1] for st in sts]))
                     for j, (g, _) in enumerate(st0.real_gate))
        clamp = st0.real_clamp
        out.append(Stmt(st0.target, [], 0, const=st0.const, kind=st0.kind, operands=st0.operands,
                        guard=st0.guard, real_terms=terms,
                        real_const=np.array([st.real_const for st in sts]), real_clamp=clamp,
                        coef=np.array([st.coef for st in sts]), real_gate=gate, pairs=st0.pairs,
                        real_limit=np.array([st.real_limit for st in sts])))
    return out


#: float_programs by design (id, with a weak reference that tells a reused id): a design's
#: loops (one per stride frequency in the tuning's evaluation and the SIL) share them, and
#: building them costs about 0.4 s
_PROGRAMS: dict[int, tuple[weakref.ref, list[Program]]] = {}


def float_programs(des: Design) -> list[Program]:
    """The tick IR of ``des`` for float evaluation: the generated core's statements (their
    real parts do not depend on the bounds, so integer ranges are not enforced here, and
    a design without references takes the drive range as its table bounds). Built once
    per design object; the programs are read, never changed."""
    hit = _PROGRAMS.get(id(des))
    if hit is not None and hit[0]() is des:
        return hit[1]
    progs = _float_programs(des)
    key = id(des)
    _PROGRAMS[key] = (weakref.ref(des, lambda _, key=key: _PROGRAMS.pop(key, None)), progs)
    return progs


def _float_programs(des: Design) -> list[Program]:
    if des.references:
        ref_bound = np.max([np.abs(r.x_ref).max(axis=(0, 1)) for r in des.references.values()],
                           axis=0)
        uf_bound = max(np.abs(f.cmd_V).max() for ffs in des.feedforward.values() for f in ffs)
    else:
        ref_bound, uf_bound = np.full(4, 1e-3), des.board.v_max_V
    return build_programs(des, ref_bound, uf_bound, strict=False)


class FloatLoop:
    """The float loop of a design's tick IR, for ``batch`` robots sharing one design.

    ``native``: the statements run as compiled C (:mod:`hamrgen.codegen.floatnative`, the
    same results bit for bit, 5-6 x faster per tick); False: numpy (the specification)."""

    def __init__(self, progs: list[Program], batch: int = 1, native: bool = True):
        self.progs = progs
        self.stmts = stack(progs)
        p = progs[0]
        self.native = (NativeTick(self.stmts, p.first_tick, p.feedback, len(progs))
                       if native else None)
        self.carried, self.first_tick = p.carried, p.first_tick
        self.feedback_terms, self.outputs = p.feedback, p.outputs
        self.dac_lsb_V, self.dac_max = p.dac_lsb_V, p.dac_max
        self.batch = batch
        self.anchoring = "ath" in p.inputs
        self.guard_refs = "sgon" in p.inputs
        self.persistent, self.extra_names = p.persistent, tuple(p.c_inputs)
        self.reset()

    #: signals a native run (hamrgen.sil.float_lockstep) records per tick for :meth:`observe`
    RECORD: tuple[str, ...] = ()

    def observe(self, records: dict[str, np.ndarray]) -> None:
        """What a subclass learns from a native run's ``RECORD`` signals, (T, B, legs) by
        name, as its ``step`` would have tick by tick (here: nothing)."""

    @classmethod
    def of(cls, des: Design, batch: int = 1, native: bool = True) -> "FloatLoop":
        return cls(float_programs(des), batch, native)

    def reset(self) -> None:
        z = np.zeros((self.batch, N_LEGS))
        self.sig: dict[str, np.ndarray] = {state: z.copy() for state, _ in self.carried}
        for state in self.persistent:
            self.sig[state] = z.copy()
        self._first = True

    @property
    def x_hat(self) -> np.ndarray:
        """Estimates (B, 4, 6): state deviation from rest."""
        return np.stack([self.sig[f"x{i}"] for i in range(6)], axis=2)

    @property
    def gated(self) -> np.ndarray:
        """(B, 4): the innovation gate closed (no correction) on the last tick."""
        return self.sig["gok0"] == 0

    def step(self, vm_counts: np.ndarray, v_counts: np.ndarray, x_ref: np.ndarray,
             u_f_V: np.ndarray, feedback: bool | np.ndarray = True,
             resync: np.ndarray | None = None, run: np.ndarray | None = None,
             anchor_m: np.ndarray | None = None, extra: dict | None = None,
             guard_on: bool | np.ndarray = True) -> np.ndarray:
        """One tick. ``extra``: the learning term's inputs (name -> (B, 4), real units;
        required when the design learns); ``guard_on`` (B,) or one bool: the stop guard
        acts on the running reference (a design that guards per reference:
        :meth:`~hamrgen.design.pipeline.Design.stop_guard_on`). ``x_ref`` (B, 4, 4) and ``u_f_V`` (B, 4, 2); ``feedback``: for all, or
        per robot (B,) bools (False: the feed-forward alone); ``resync`` (B,) bools: ticks
        were missed before this one (no correction, as in the core); ``anchor_m`` (B, 4)
        or (4,): the lift positions from which each transmission may anchor (a design that
        anchors: required); returns DAC counts (B, 8)."""
        s = self.sig
        if self.anchoring:
            if anchor_m is None:
                raise ValueError("this design anchors: FloatLoop.step needs anchor_m "
                                 "(Design.anchor_threshold_m / anchor_idle_m)")
            s["ath"] = np.broadcast_to(np.asarray(anchor_m, float), (self.batch, N_LEGS))
        if self.extra_names:
            if extra is None:
                raise ValueError("this design learns: FloatLoop.step needs the learning inputs "
                                 "(FloatCore forms them)")
            shape = (self.batch, N_LEGS)
            for name in self.extra_names:
                v = extra[name]
                s[name] = v if getattr(v, "shape", None) == shape else np.broadcast_to(
                    np.asarray(v, float), shape)
        vm = np.asarray(vm_counts, float).reshape(self.batch, N_LEGS, 2)
        v = np.asarray(v_counts, float).reshape(self.batch, N_LEGS, 2)
        xr = np.broadcast_to(x_ref, (self.batch, N_LEGS, 4))
        uf = np.broadcast_to(u_f_V, (self.batch, N_LEGS, 2))
        for a in range(2):
            s[f"vm_raw{a}"], s[f"v_raw{a}"], s[f"uf{a}"] = vm[..., a], v[..., a], uf[..., a]
        for i in range(4):
            s[f"xr{i}"] = xr[..., i]
        s["resync"] = (np.zeros((self.batch, N_LEGS)) if resync is None else
                       np.repeat(np.asarray(resync, float).reshape(-1, 1), N_LEGS, axis=1))
        if self.guard_refs:
            s["sgon"] = np.repeat(np.broadcast_to(np.asarray(guard_on, float), (self.batch,)).reshape(-1, 1),
                                  N_LEGS, axis=1)
        # run: the integrators run (driving, integral action on; else they are held at 0)
        s["run"] = (np.ones((self.batch, N_LEGS)) if run is None else
                    np.repeat(np.asarray(run, float).reshape(-1, 1), N_LEGS, axis=1))
        fb = None if feedback is True else np.reshape(np.asarray(feedback, float), (-1, 1))
        if self.native is not None:
            self.native.run(s, self.batch, self._first, fb)
        else:
            evaluate(self.stmts, s, NUMPY, self._first, self.first_tick,
                     None if fb is None else dict.fromkeys(self.feedback_terms, fb))
        for state, src in self.carried:
            s[state] = s[src]
        self._first = False
        cmd = np.stack([s[o] for o in self.outputs], axis=2).reshape(self.batch, 2 * N_LEGS)
        return np.clip(np.floor(cmd / self.dac_lsb_V + 0.5), 0, self.dac_max).astype(np.int32)


class FloatCore:
    """The float loop behind the firmware core's interface, for ``n`` instances.

    Same command, phase and table lookup as ``hamr_ctrl_step`` (the shared
    :class:`~hamrgen.codegen.twin.Sequencer`), with the design's float references and
    feed-forward at the table points where the core holds their integers: fixed and float
    runs differ only by the arithmetic. ``step(vm, v)`` -> DAC counts (n, 8); u_0 while
    disabled; a tick after missed ticks (``seq.missed``) makes no correction, as in the core.
    """

    def __init__(self, des, core, n: int = 1):
        tables = [reference_tables(des, r["key"], core.table_points) for r in core.refs]
        self.xr_table = np.array([t[0] for t in tables])   # (R, 4, P, 4) m, m/s
        self.uf_table = np.array([t[1] for t in tables])   # (R, 4, P, 2) V
        # the anchor thresholds as the core holds them (its integers in volts)
        ath, idle = anchor_tables(core)
        sc = np.array([p.signals["ath"].scale if "ath" in p.signals else 0.0
                       for p in core.programs])
        self.ath_table_m, self.ath_idle_m = ath * sc, idle * sc
        self.guard_table = guard_table(core)
        self.seq = Sequencer([r["dphase"] for r in core.refs], [r["offsets"] for r in core.refs],
                             core.table_points, n)
        self.loop = FloatLoop(core.programs, n)
        self.learn = None
        if core.learn:
            self.learn = LearnSeq(core, n, real=True, gains_real=learning_gains_real(des, core))
        self.u0_counts = core.u0_counts
        self.n = n
        self.init()

    def init(self) -> None:
        self.loop.reset()
        self.seq.init()
        if self.learn is not None:
            self.learn.init()
        self.x_ref = np.zeros((self.n, N_LEGS, 4))
        self.u_f_V = np.zeros((self.n, N_LEGS, 2))
        self.anchor_m = np.zeros((self.n, N_LEGS))
        self.ticks = np.zeros(self.n, np.int64)   # the core's tick count (its learning ticks)

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        return self.seq.command(ref, enable, which)

    def integral(self, on: bool, which=slice(None)) -> None:
        """As ``<prefix>_ctrl_integral``: integral action on, or off (a rig's fixed floor)."""
        self.seq.set_integral(on, which)

    def step(self, vm_counts: np.ndarray, v_counts: np.ndarray) -> np.ndarray:
        seq = self.seq
        seq.advance()
        idx = [seq.index(leg) for leg in range(N_LEGS)]
        xr = np.stack([self.xr_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        uf = np.stack([self.uf_table[seq.ref, leg, idx[leg]] for leg in range(N_LEGS)], axis=1)
        self.x_ref, self.u_f_V = xr, uf
        # the anchor thresholds of the tick: the running reference's, or the idle ones
        self.anchor_m = np.where(seq.enabled[:, None], self.ath_table_m[seq.ref],
                                 self.ath_idle_m[None, :])
        extra = None
        if self.learn is not None:
            extra, changed = self.learn.inputs(seq, self.ticks)
            self.learn_in, self.learn_zeroed = extra, changed
            if changed.any():
                for name in self.learn.weights:   # a new reference starts from zero weights
                    self.loop.sig[name] = np.where(changed[:, None], 0.0, self.loop.sig[name])
        dac = self.loop.step(vm_counts, v_counts, xr, uf, feedback=True, resync=seq.resync,
                             run=seq.run, anchor_m=self.anchor_m, extra=extra,
                             guard_on=True if self.guard_table is None else self.guard_table[seq.ref])
        self.ticks = self.ticks + 1
        return np.where(seq.enabled[:, None], dac, self.u0_counts).astype(np.int32)

    @property
    def q_hat_m(self) -> np.ndarray:
        """Estimated deflections (n, 8), channel order."""
        return self.loop.x_hat[:, :, [0, 2]].reshape(self.n, 2 * N_LEGS)

    @property
    def q_ref_m(self) -> np.ndarray:
        return self.x_ref[:, :, [0, 2]].reshape(self.n, 2 * N_LEGS)


def learning_gains_real(des: Design, core) -> np.ndarray:
    """(R, legs, learned, 2 H_max + 1): each reference's learning gains as the design has
    them (:func:`~hamrgen.codegen.plan.learning_gains`)."""
    return np.stack([learning_gains(des, r["key"]) for r in core.refs])


class PhaseLearning:
    """The learning term's inputs for the float loop of experiments that run on time, not
    on the core's phase accumulator (hamrgen.sil.experiments): per robot of the batch its
    reference (None: the core is disabled, nothing is learned), the legs' stride phase
    from the time, the wraps, the learning ticks (tick k of the run is the core's k-th)
    and the gains."""

    def __init__(self, des: Design, keys: list[str | None]):
        self.H = learning_harmonics(des)
        self.tags = [LEARN_TAGS[a] for a in des.learned_actuators]
        B = len(keys)
        self.active = np.array([k is not None for k in keys])
        self.freq = np.array([des.references[k].spec.freq_Hz if k else 0.0 for k in keys])
        self.offsets = np.array([des.references[k].phase_offsets if k else np.zeros(N_LEGS)
                                 for k in keys], float)
        self.gain = np.stack([learning_gains(des, k) if k else
                              np.zeros((N_LEGS, len(self.tags), 2 * self.H + 1)) for k in keys])
        self.prev = np.full((B, N_LEGS), -1.0)
        self.pending = np.zeros((B, N_LEGS), bool)
        self._gains: dict | None = None
        self._idle: dict | None = None

    def constant_inputs(self) -> dict[str, np.ndarray]:
        """The inputs that do not change during a run: the gains (B, legs) by name."""
        if self._gains is None:   # (the references do not change during the run)
            self._gains = learning_gain_inputs(self.gain, self.tags, self.H)
        return self._gains

    def varying_names(self) -> list[str]:
        """The inputs that change from tick to tick: the flags and the stride basis."""
        return ["lb0", "lu", "la", "lw", *(f"lb{j}" for j in range(1, 2 * self.H + 1))]

    def chunk(self, k0: int, k1: int, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """The varying inputs of ticks k0 .. k1 - 1, name -> (k1 - k0, B, legs), as
        :meth:`inputs` gives them tick by tick (and with its state carried on): only a
        learning tick has any that is not 0."""
        out = {n: np.zeros((k1 - k0,) + self.prev.shape) for n in self.varying_names()}
        for k in np.flatnonzero(learning_ticks(np.arange(k0, k1), N_LEGS).any(axis=1)) + k0:
            got = self.inputs(int(k), t_s[k])
            for n, a in out.items():
                a[k - k0] = got[n]
        return out

    def inputs(self, k: int, t_s: float) -> dict[str, np.ndarray]:
        if self._gains is None:   # (the references do not change during the run)
            self._gains = learning_gain_inputs(self.gain, self.tags, self.H)
        la1 = learning_ticks(np.array([k]), N_LEGS)
        if not la1.any():
            # no leg's learning tick: every flag and the basis are 0 (the pending restarts
            # take the disabled robots on the next learning tick, as restart_flags does)
            if self._idle is None:
                z = np.zeros(self.prev.shape)
                z.setflags(write=False)   # shared by every input: read only
                self._idle = {"lb0": z, "lu": z, "la": z, "lw": z,
                              **{f"lb{j}": z for j in range(1, 2 * self.H + 1)}, **self._gains}
            return self._idle
        phase = np.mod(self.freq[:, None] * t_s + self.offsets, 1.0)
        act = self.active[:, None]
        la = np.broadcast_to(la1, phase.shape)
        # a wrap: the phase fell since the leg's last learning tick
        wrap = la & (phase < self.prev)
        self.prev = np.where(la, phase, self.prev)
        lw, self.pending = restart_flags(self.pending, wrap, act, la)
        out = {"lb0": np.where(la, 1.0, 0.0), "lu": (wrap & act).astype(float),
               "la": la.astype(float), "lw": lw.astype(float)}
        out.update({n: np.where(la, v, 0.0) for n, v in learning_basis(phase, self.H).items()})
        out.update(self._gains)
        return out
