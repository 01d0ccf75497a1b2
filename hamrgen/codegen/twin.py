"""Python twin of the generated firmware core: the same integers, computed with numpy.

Executes each transmission's :class:`~hamrgen.codegen.plan.Program` with the arithmetic
rule of :mod:`hamrgen.codegen.fixedpoint`, vectorised over a batch of robots. Tests compare
it with the compiled C tick by tick.
"""

from __future__ import annotations

import numpy as np

from hamrgen.codegen.fixedpoint import round_shift, to_int32
from hamrgen.codegen.plan import Program
from hamrgen.codegen.telemetry import TELEMETRY_DTYPE

class TransmissionTwin:
    """Integer state and tick of one transmission for a batch of ``n`` instances."""

    def __init__(self, prog: Program, n: int = 1):
        self.prog = prog
        self.n = n
        self.reset()

    def reset(self) -> None:
        self.sig: dict[str, np.ndarray] = {}
        for state, _ in self.prog.carried:
            self.sig[state] = np.zeros(self.n, np.int32)
        self.resid: dict[str, np.ndarray] = {st.key: np.zeros(self.n, np.int64)
                                             for st in self.prog.stmts if st.carry}
        self.first = True

    def step(self, vm_raw: np.ndarray, v_raw: np.ndarray, xr: np.ndarray, uf: np.ndarray,
             resync: np.ndarray | None = None) -> np.ndarray:
        """One tick. ``vm_raw``, ``v_raw`` (n, 2) counts; ``xr`` (n, 4), ``uf`` (n, 2) table
        integers; ``resync`` (n,) bool: ticks were missed before this one. Returns DAC
        counts (n, 2) int32."""
        s = self.sig
        s["resync"] = (np.zeros(self.n, np.int32) if resync is None
                       else np.asarray(resync).astype(np.int32))
        for a in range(2):
            s[f"vm_raw{a}"] = vm_raw[:, a].astype(np.int32)
            s[f"v_raw{a}"] = v_raw[:, a].astype(np.int32)
            s[f"uf{a}"] = uf[:, a].astype(np.int32)
        for i in range(4):
            s[f"xr{i}"] = xr[:, i].astype(np.int32)
        for st in self.prog.stmts:
            if st.guard is None:
                s[st.target] = self._eval(st)
            else:  # runs where the guard holds; elsewhere target and residual stay
                run = (s[st.guard[0]] != 0) == st.guard[1]
                old = s.get(st.target, np.zeros(self.n, np.int32))
                s[st.target] = np.where(run, self._eval(st, run), old)
            if self.first:
                # first tick: the previous samples are taken equal to the current ones
                for prev in self.prog.first_tick.get(st.target, ()):
                    s[prev] = s[st.target].copy()
        for state, src in self.prog.carried:
            s[state] = s[src]
        self.first = False
        return np.stack([s[o] for o in self.prog.outputs], axis=1)

    def _eval(self, st, run: np.ndarray | None = None) -> np.ndarray:
        s = self.sig
        if st.kind == "flag":
            ok = np.ones(self.n, bool) if not st.operands else s[st.operands[0]] == 0
            for g, t in st.gate:
                ok &= np.abs(s[g].astype(np.int64)) <= t
            return ok.astype(np.int32)
        if st.kind == "pick":
            cond, a, b = st.operands
            other = 0 if b is None else s[b]
            return np.where(s[cond] != 0, s[a], other).astype(np.int32)
        if st.kind == "count":
            cond, prev = st.operands
            down = np.maximum(s[prev] - 1, 0)
            return np.where(s[cond] != 0, down, st.const).astype(np.int32)
        if st.kind == "mul":
            a, b = st.operands
            acc = s[a].astype(np.int64) * s[b].astype(np.int64)
        else:
            acc = np.full(self.n, st.const, np.int64)
            for k, src in st.terms:
                acc = acc + np.int64(k) * s[src].astype(np.int64)
        if st.carry:
            acc = acc + self.resid[st.key]
        out = round_shift(acc, st.shift)
        if st.carry:
            new = acc - (out << np.int64(st.shift))
            self.resid[st.key] = new if run is None else np.where(run, new, self.resid[st.key])
        if st.clamp is not None:
            out = np.clip(out, st.clamp[0], st.clamp[1])
        return to_int32(out)


class Sequencer:
    """The core's reference sequencing (``<prefix>_ctrl_step``'s mailbox, missed-tick
    counter, phase and table index logic) for ``n`` instances: shared by the twin and the
    float core."""

    def __init__(self, dphase: np.ndarray, offsets: np.ndarray, table_points: int, n: int):
        self.dphase = np.asarray(dphase, np.uint64)       # (R,)
        self.offsets = np.asarray(offsets, np.uint64)     # (R, 4)
        self.shift = np.uint64(32 - int(np.log2(table_points)))
        self.n_refs = len(self.dphase)
        self.n = n
        self.init()

    def init(self) -> None:
        n = self.n
        self.phase = np.zeros(n, np.uint64)
        self.ref = np.zeros(n, np.int64)
        self.enabled = np.zeros(n, bool)
        # the mailbox word: ref | enable << 8 | sequence << 16
        self.next_ref = np.zeros(n, np.int64)
        self.next_enabled = np.zeros(n, bool)
        self.next_seq = np.zeros(n, np.int64)
        self.cmd_seq = np.zeros(n, np.int64)        # sequence last taken at a boundary
        self.missed_pending = np.zeros(n, np.uint64)  # missed_in - missed_seen, mod 2^32
        self.resync = np.zeros(n, bool)             # this tick was preceded by missed ticks

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        if not 0 <= ref < self.n_refs:
            return -1
        self.next_ref[which] = ref
        self.next_enabled[which] = bool(enable)
        self.next_seq[which] = (self.next_seq[which] + 1) & 0xFFFF
        return 0

    def advance(self) -> None:
        """The start of a tick: take the missed ticks reported since the last one, advance
        the phase, take the mailbox's command at a boundary."""
        mask = np.uint64(2 ** 32 - 1)
        m = self.missed_pending
        self.resync = m != 0
        step = (m * self.dphase[self.ref]) & mask
        self.phase = np.where(self.resync & self.enabled, (self.phase + step) & mask, self.phase)
        self.missed_pending = np.zeros(self.n, np.uint64)
        nxt = (self.phase + self.dphase[self.ref]) & mask
        boundary = (nxt < self.phase) | ~self.enabled
        change = boundary & ((self.next_ref != self.ref) | (self.next_enabled != self.enabled))
        self.ref = np.where(change, self.next_ref, self.ref)
        self.enabled = np.where(change, self.next_enabled, self.enabled)
        self.cmd_seq = np.where(boundary, self.next_seq, self.cmd_seq)
        self.phase = np.where(change, np.uint64(0), nxt)

    def missed(self, n_ticks: int, which=slice(None)) -> None:
        """``<prefix>_ctrl_missed``: ``n_ticks`` more for the next tick to take (mod 2^32)."""
        mask = np.uint64(2 ** 32 - 1)
        self.missed_pending[which] = (self.missed_pending[which] + np.uint64(n_ticks)) & mask

    def index(self, leg: int) -> np.ndarray:
        """Table index of ``leg`` at the current phase, (n,) int64."""
        mask = np.uint64(2 ** 32 - 1)
        return (((self.phase + self.offsets[self.ref, leg]) & mask) >> self.shift).astype(np.int64)


class CoreTwin:
    """The whole generated core (4 transmissions, phase, references, mailbox, input
    saturation, telemetry) in numpy, for ``n`` independent instances; mirrors
    ``<prefix>_ctrl_step`` of the generated C."""

    def __init__(self, core, n: int = 1):
        self.core = core
        self.n = n
        self.xr_table = np.array([r["xr"] for r in core.refs], np.int64)   # (R, 4, P, 4)
        self.uf_table = np.array([r["uf"] for r in core.refs], np.int64)   # (R, 4, P, 2)
        self.seq = Sequencer([r["dphase"] for r in core.refs], [r["offsets"] for r in core.refs],
                             self.xr_table.shape[2], n)
        self.tx = [TransmissionTwin(p, n) for p in core.programs]
        self.gate_flag = next(st.target for st in core.programs[0].stmts if st.kind == "flag")
        self.init()

    def init(self) -> None:
        for t in self.tx:
            t.reset()
        self.seq.init()
        self.xr = np.zeros((self.n, 4, 4), np.int64)
        self.ticks = np.zeros(self.n, np.uint64)
        self.clamped = np.zeros(self.n, np.uint64)
        self.gate_open = np.ones((self.n, 4), np.uint8)

    def missed(self, n_ticks: int, which=slice(None)) -> None:
        """Mirror of ``<prefix>_ctrl_missed``."""
        self.seq.missed(n_ticks, which)

    def command(self, ref: int, enable: bool, which=slice(None)) -> int:
        return self.seq.command(ref, enable, which)

    def step(self, vm: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``vm``, ``v`` (n, 8) ADC counts (as the C's uint16_t: taken modulo 2^16) ->
        DAC counts (n, 8)."""
        adc_max = self.core.adc_max
        vm16 = np.asarray(vm).astype(np.uint16)
        v16 = np.asarray(v).astype(np.uint16)
        over = (vm16 > adc_max).sum(axis=1) + (v16 > adc_max).sum(axis=1)
        self.clamped = np.minimum(self.clamped + over.astype(np.uint64), np.uint64(2 ** 32 - 1))
        vm_c = np.minimum(vm16, adc_max).astype(np.int32)
        v_c = np.minimum(v16, adc_max).astype(np.int32)
        seq = self.seq
        seq.advance()
        dac = np.empty((self.n, 8), np.int32)
        for leg, t in enumerate(self.tx):
            idx = seq.index(leg)
            xr = self.xr_table[seq.ref, leg, idx]
            uf = self.uf_table[seq.ref, leg, idx]
            self.xr[:, leg] = xr
            out = t.step(vm_c[:, 2 * leg:2 * leg + 2], v_c[:, 2 * leg:2 * leg + 2], xr, uf, seq.resync)
            self.gate_open[:, leg] = (t.sig[self.gate_flag] != 0)
            dac[:, 2 * leg:2 * leg + 2] = np.where(seq.enabled[:, None], out,
                                                    self.core.u0_counts)
        self.ticks = (self.ticks + np.uint64(1)) & np.uint64(2 ** 32 - 1)
        return dac

    def x_hat(self) -> np.ndarray:
        """Estimates (n, 4, 6) as integers."""
        return np.stack([np.stack([t.sig[f"x{i}"] for i in range(6)], axis=1) for t in self.tx], axis=1)

    def telemetry(self) -> np.ndarray:
        """The telemetry records (n,) of :data:`~hamrgen.codegen.telemetry.TELEMETRY_DTYPE`
        the C core gives after the same ticks."""
        out = np.zeros(self.n, TELEMETRY_DTYPE)
        out["tick"] = self.ticks
        out["clamped"] = self.clamped
        out["phase"] = self.seq.phase
        out["x_hat"] = self.x_hat()
        out["x_ref"] = self.xr
        out["rec_left"] = np.stack([t.sig["rec_p0"] for t in self.tx], axis=1)
        out["gate_open"] = self.gate_open
        out["ref"] = self.seq.ref
        out["enabled"] = self.seq.enabled
        out["cmd_seq"] = self.seq.cmd_seq
        return out
