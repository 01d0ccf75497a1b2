"""The integer program of one transmission's tick, with provable bounds and Q formats.

A design (float matrices) becomes a list of statements over named int32 signals (the
arithmetic rule is ``hamrgen.codegen.fixedpoint``). The Python twin executes this list;
the C templates print it. Both therefore compute the same integers by construction, and
the tests check that they do.

Signals of transmission ``t`` (``a`` = 0 swing, 1 lift; ``i`` = state index):

* inputs: ``vm_raw[a]``, ``v_raw[a]`` (ADC counts), ``xr[i]`` (reference table, i < 4),
  ``uf[a]`` (feed-forward table, volts); states carried between ticks:
  ``x[i]`` (estimate), ``vm_p[a]``, ``v_p[a]``, ``vlp_p[a]``, ``cb_p[a]``;
* per tick: ``vm``, ``v`` (volts), ``vlp`` (dielectric low-pass of V), ``d``, ``dd``,
  ``cb`` (cubic of V about u_0), ``dvlp``, ``dcb``, ``f_mv``, ``f_pv``, ``f_vv`` (voltage
  differences), ``ua`` (process input), ``xp`` (prediction), ``inn`` (innovation), ``gok``
  (gate open), ``inc`` (innovation clipped to the gate), ``gcz`` (gate closed), ``gcl``
  (closed ticks left before a closure is a fault, carried as ``gcl_p``), ``lng`` / ``lnd`` /
  ``flt`` / ``gus`` (closed too long / a landing / a fault / the innovation used;
  hamrgen.design.landing), ``ing`` (gated innovation), ``rec`` (recovery ticks left,
  carried as ``rec_p``), ``xn`` (update: the nominal or, while recovering, the recovery gain),
  ``e`` (reference error), ``cmd`` (DAC counts).

Bounds: ADC counts lie in [0, 2^bits - 1] and table values are known, so every signal
has a bound: interval arithmetic for the feed-forward parts, and for the estimate the
l1 norm of the impulse response of x_k = (I - K H) A x_{k-1} + G w_k from all its inputs
w (each at its own bound), summed until its tail is below 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hamrgen.codegen.fixedpoint import ACC_LIMIT, INT32_MAX, SIGNAL_LIMIT, quantize
from hamrgen.design.estimator import DELAYED
from hamrgen.design.guard import stop_guards
from hamrgen.design.learning import DECIMATION
from hamrgen.errors import CodegenError

HEADROOM = 1.02  # bounds grow by 2 % for the rounding the analysis does not model
#: ``forced``'s key for "integrate in a scale coarser than the error's" (not a statement):
#: the error's own scale caps the integral at what a 32-bit word holds, which binds when
#: L_i is small (a long integral time, docs/codegen.md)
Z_RESCALED = "<z rescaled>"
#: the rescaled integrators' limit in their integers, the same on every leg (one clamp
#: constant in the shared routine)
Z_LIMIT = 1 << 28


@dataclass
class Signal:
    name: str
    scale: float      # real units per LSB
    bound: float      # provable bound on |real value|
    unit: str
    doc: str = ""

    @property
    def int_bound(self) -> int:
        return int(math.ceil(self.bound / self.scale))

    @property
    def headroom_bits(self) -> float:
        return math.log2((INT32_MAX + 1) / max(self.int_bound, 1))


@dataclass
class Stmt:
    """``target = round_shift(const + sum K_j src_j, shift)``, optionally clamped.

    ``kind == "mul"``: ``target = round_shift(src_0 * src_1, shift)`` (terms ignored).
    ``kind == "flag"``: ``target = 1`` if every ``|g| <= T`` for ``(g, T)`` in ``gate``
    and the optional veto ``src_0`` is 0, else 0 (the innovation gate). ``kind == "pick"``: ``target = src_1 if src_0 != 0 else
    src_2`` (``src_2`` None: 0). ``kind == "count"``: ``target = (src_1 > 0 ? src_1 - 1 : 0)
    if src_0 != 0 else const`` (the recovery countdown). No rounding in these.
    """

    target: str
    terms: list[tuple[int, str]]
    shift: int
    const: int = 0
    clamp: tuple[int, int] | None = None
    kind: str = "lin"
    operands: tuple | None = None
    acc_bound: int = 0
    carry: bool = False   # error feedback: the rounding residual joins the next tick's sum
    natural: int = 0      # the shift this leg alone would use (max for lin, min for mul)
    gate: tuple[tuple[str, int], ...] = ()
    guard: tuple[str, bool] | None = None   # run only if (src != 0) == flag; else keep target
    resid: str | None = None                # error-feedback residual's name (default target)
    # The same statement in real units (what the float loop and the CasADi tick evaluate):
    # lin: const + sum c_j src_j, clamped to real_clamp; mul: coef * src_0 * src_1;
    # flag: |g| <= T for (g, T) in real_gate.
    real_terms: tuple[tuple[float, str], ...] = ()
    real_const: float = 0.0
    real_clamp: tuple[float, float] | None = None
    coef: float = 1.0
    real_gate: tuple[tuple[str, float], ...] = ()
    # mac: target = (reset != 0 ? 0 : base) + round_shift(sum sign a b, shift), clamped to
    # +-limit (per leg); operands = (base or None, reset or None)
    pairs: tuple[tuple[int, str, str], ...] = ()
    limit: int = 0
    real_limit: float = 0.0
    #: the shift shared across legs is the largest natural one (the target's scale follows
    #: the shift: products) rather than the smallest (coefficients that must fit)
    fit_up: bool = False
    #: lin: a 32-bit sum's shift (``Program.lin(narrow=True)``), its coefficient checked
    #: against NARROW_MIN_COEF at the shift the legs share
    narrow: bool = False

    @property
    def key(self) -> str:
        """Identifies the statement across legs (shared shifts) and names its residual."""
        return self.resid or self.target


@dataclass
class Program:
    """One transmission's integer tick."""

    leg: str
    signals: dict[str, Signal] = field(default_factory=dict)
    stmts: list[Stmt] = field(default_factory=list)
    #: shifts imposed so that every leg's statement has the same F (one shared C routine)
    forced: dict[str, int] = field(default_factory=dict)
    #: False: the program is for real-arithmetic evaluation only (float loop, CasADi), so
    #: integer ranges are not enforced (its integer parts are then not for printing)
    strict: bool = True
    #: the exact 32-bit integrator would cap this leg's integral below its limit (more
    #: than the bounds' HEADROOM): every leg then integrates in a coarser scale
    z_capped: bool = False
    dac_limits: tuple[int, int] = (0, 0)   # DAC counts the drive limits allow
    u0_counts: int = 0                     # DAC count of u_0 (output while disabled)
    dac_lsb_V: float = 1.0                 # output scale: cmd volts -> DAC counts
    dac_max: int = 0
    #: inputs per tick: ADC counts, reference and feed-forward table values, the resync flag
    inputs: tuple[str, ...] = ()
    #: carried state: (state signal, the signal of this tick it takes for the next one)
    carried: tuple[tuple[str, str], ...] = ()
    #: on the first tick after reset, right after computing a signal, these carried
    #: states are set to it (the loop starts as if it had been at rest at the first sample)
    first_tick: dict[str, tuple[str, ...]] = field(default_factory=dict)
    #: the feedback terms of the control law (zero when the loop runs feed-forward only)
    feedback: tuple[str, ...] = ()
    #: outputs: the DAC command of each actuator
    outputs: tuple[str, ...] = ()
    #: states updated in place (a statement reads and writes them; zero after reset)
    persistent: tuple[str, ...] = ()
    #: C expressions of inputs that are not of the fixed kinds (the learning term's)
    c_inputs: dict[str, str] = field(default_factory=dict)
    #: index of the first statement of the learning section (None: no learning term): the
    #: statements from it on run on the leg's learning tick only, after the tick's carried
    #: state is stored, and read only inputs, persistent states and the sources of carried
    #: states (the C prints them as a routine of their own, hamrgen.codegen.render)
    learn_from: int | None = None

    def add(self, name: str, bound: float, unit: str, doc: str = "", scale: float | None = None) -> Signal:
        if not np.isfinite(bound):
            if self.strict:
                raise CodegenError(f"signal {self.leg}.{name}: its bound is not finite")
            bound = 1.0
        bound = max(bound * HEADROOM, 1e-30)
        s = Signal(name, scale if scale is not None else bound / SIGNAL_LIMIT, bound, unit, doc)
        if s.int_bound > INT32_MAX and self.strict:
            raise CodegenError(f"signal {self.leg}.{name}: bound {bound:.4g} {unit} does not fit a "
                            f"32-bit word at scale {s.scale:.4g}; the design's gains are too large")
        self.signals[name] = s
        return s

    def lin(self, target: str, terms: list[tuple[float, str]], const: float = 0.0,
            clamp: tuple[int, int] | None = None, carry: bool = False,
            guard: tuple[str, bool] | None = None, resid: str | None = None,
            real_clamp: tuple[float, float] | None = None, narrow: bool = False) -> None:
        """Append ``target = const + sum c_j src_j`` (real coefficients and constant);
        ``clamp`` in the target's integers, ``real_clamp`` the same limits in its units.

        ``narrow``: a 32-bit sum: the largest shift whose accumulator, rounding half
        included, stays below 2^31 (C prints it without 64-bit products), provided the
        largest coefficient keeps NARROW_MIN_COEF steps; else the 64-bit shift."""
        t = self.signals[target]
        ks = [(c * self.signals[s].scale / t.scale, s) for c, s in terms if c != 0.0]
        kc = const / t.scale
        kmax = max([abs(k) for k, _ in ks] + [1e-300])
        mag = sum(abs(k) * self.signals[s].int_bound for k, s in ks) + abs(kc)
        shift = 0
        # exact sums and differences of equally scaled signals, plus a whole constant (a
        # count of flags): no shift, so no rounding and, within 2^31, 32-bit arithmetic
        unit = (all(abs(abs(k) - 1.0) < 1e-12 for k, _ in ks) and float(kc).is_integer()
                and abs(kc) < SIGNAL_LIMIT)
        for f in range(0, 62):
            if unit:
                break
            if kmax * 2.0 ** f >= INT32_MAX or mag * 2.0 ** f >= ACC_LIMIT / 2:
                break
            shift = f
        key = resid or target
        # (the legs share one shift: where it would leave a leg's coefficient too coarse,
        # build_programs marks the statement WIDE and every leg takes its 64-bit shift)
        narrowed = False
        if narrow and not unit and key + WIDE not in self.forced:
            s32 = _narrow_shift(ks, kc, self.signals)
            if s32 is not None and kmax * 2.0 ** s32 >= NARROW_MIN_COEF:
                shift, narrowed = s32, True
        natural = shift
        if key in self.forced:
            if self.forced[key] > natural and self.strict:
                raise CodegenError(f"statement {self.leg}.{key}: shared shift {self.forced[key]} "
                                f"exceeds this leg's limit {natural}")
            shift = self.forced[key]
        q = [(quantize(k, shift), s) for k, s in ks]
        q = [(k, s) for k, s in q if k != 0]
        acc = sum(abs(k) * self.signals[s].int_bound for k, s in q) + abs(quantize(kc, shift))
        if carry and shift:
            acc += 1 << (shift - 1)
        if acc >= ACC_LIMIT and self.strict:
            raise CodegenError(f"statement {self.leg}.{target}: accumulator bound {acc:.3g} "
                            "exceeds 2^62")
        self.stmts.append(Stmt(target, q, shift, quantize(kc, shift), clamp, acc_bound=acc,
                               carry=carry and shift > 0, natural=natural, guard=guard,
                               resid=resid, real_terms=tuple((c, s) for c, s in terms if c != 0.0),
                               real_const=const, real_clamp=real_clamp, narrow=narrowed))

    def mul(self, target: str, a: str, b: str, coef: float, unit: str, doc: str = "") -> None:
        """Append ``target = coef * a * b`` (coef > 0); the target's scale follows the shift."""
        sa, sb = self.signals[a], self.signals[b]
        prod = sa.int_bound * sb.int_bound
        natural = max(0, math.ceil(math.log2(max(prod, 1))) - 30)
        shift = max(natural, self.forced.get(target, 0))
        scale = coef * sa.scale * sb.scale * 2.0 ** shift
        bound = coef * sa.bound * sb.bound
        self.signals[target] = Signal(target, scale, bound * HEADROOM, unit, doc)
        self.stmts.append(Stmt(target, [], shift, kind="mul", operands=(a, b), acc_bound=prod,
                               natural=natural, coef=coef))


    def flag(self, target: str, limits: list[tuple[str, float]], veto: str | None = None,
             doc: str = "") -> None:
        """Append ``target = 1 if veto == 0 and all |g| <= T else 0`` (T in g's units)."""
        self.signals[target] = Signal(target, 1.0, 1.0, "1", doc)
        g = tuple((name, int(min(math.floor(t / self.signals[name].scale), INT32_MAX))
                   if np.isfinite(t) else INT32_MAX) for name, t in limits)
        self.stmts.append(Stmt(target, [], 0, kind="flag", gate=g, acc_bound=1,
                               operands=(veto,) if veto else None,
                               real_gate=tuple((name, float(t)) for name, t in limits)))

    def pick(self, target: str, cond: str, a: str, b: str | None) -> None:
        """Append ``target = a if cond != 0 else b`` (b None: 0); a, b share the target's scale."""
        t = self.signals[target]
        for src in (a, b):
            if src is not None and self.signals[src].scale != t.scale:
                raise AssertionError(f"{self.leg}.{target}: {src} has another scale")
        self.stmts.append(Stmt(target, [], 0, kind="pick", operands=(cond, a, b),
                               acc_bound=t.int_bound))

    def count(self, target: str, cond: str, prev: str, reload: int, doc: str = "") -> None:
        """Append ``target = (prev > 0 ? prev - 1 : 0) if cond != 0 else reload``."""
        self.signals[target] = Signal(target, 1.0, float(reload), "tick", doc)
        self.signals[prev] = Signal(prev, 1.0, float(reload), "tick", doc + " (previous tick)")
        self.stmts.append(Stmt(target, [], 0, const=reload, kind="count", operands=(cond, prev),
                               acc_bound=reload))


    def mac(self, target: str, pairs: list[tuple[int, str, str]], bound: float, unit: str,
            base: str | None = None, reset: str | None = None, guard: tuple[str, bool] | None = None,
            shift: int | None = None, natural: int | None = None, doc: str = "",
            declare: bool = False) -> None:
        """Append ``target = (reset ? 0 : base) + sum sign a b``, limited to +-``bound``.

        Every product ``a b`` has the same scale s_a s_b. Without ``shift`` the target's
        scale follows (s_a s_b 2^F, F the smallest that fits ``bound`` in the signal
        range); with ``shift`` the target exists and its scale is s_a s_b 2^shift (the
        caller chose the scales so). The sum is formed in int64, rounded, added to the
        base and limited before it is narrowed: the limit is the proof of the range.
        ``declare``: only give the target its scale (a statement before this one reads it)."""
        sc = [self.signals[a].scale * self.signals[b].scale for _, a, b in pairs]
        if max(sc) > min(sc) * (1 + 1e-9):
            raise AssertionError(f"{self.leg}.{target}: products of different scales")
        prod = sum(self.signals[a].int_bound * self.signals[b].int_bound for _, a, b in pairs)
        if shift is None:
            need = bound * HEADROOM / (sc[0] * SIGNAL_LIMIT)
            natural = max(0, math.ceil(math.log2(max(need, 1.0))))
            sh = max(natural, self.forced.get(target, 0))
            scale = sc[0] * 2.0 ** sh
            if target not in self.signals:
                self.signals[target] = Signal(target, scale, bound * HEADROOM, unit, doc)
            elif abs(self.signals[target].scale / scale - 1) > 1e-9:
                raise AssertionError(f"{self.leg}.{target}: scale changed")
            fit_up = True
        else:
            sh = shift
            natural = shift if natural is None else natural
            fit_up = False
            if abs(self.signals[target].scale / (sc[0] * 2.0 ** sh) - 1) > 1e-9:
                raise AssertionError(f"{self.leg}.{target}: the products' scale is not the target's")
        if declare:
            return
        t = self.signals[target]
        limit = int(math.floor(bound / t.scale))
        if (prod >= ACC_LIMIT or limit > INT32_MAX) and self.strict:
            raise CodegenError(f"statement {self.leg}.{target}: accumulator bound {prod:.3g} "
                               "exceeds 2^62")
        self.stmts.append(Stmt(target, [], sh, kind="mac", operands=(base, reset), acc_bound=prod,
                               natural=natural, guard=guard, pairs=tuple(pairs), limit=limit,
                               real_limit=bound, fit_up=fit_up))


    def clip(self, target: str, src: str, limit: float, doc: str = "") -> None:
        """Append ``target = src`` limited to +-``limit`` (real units, per leg): a ``mac``
        with no products, in ``src``'s own scale, so no rescaling and no rounding."""
        s = self.signals[src]
        self.signals[target] = Signal(target, s.scale, min(s.bound, limit), s.unit, doc)
        lim = int(min(math.floor(limit / s.scale), s.int_bound))
        self.stmts.append(Stmt(target, [], 0, kind="mac", operands=(src, None), acc_bound=0,
                               natural=0, pairs=(), limit=lim, real_limit=lim * s.scale,
                               fit_up=False))


#: a 32-bit sum (``Program.lin(narrow=True)``) keeps at least this many steps in its
#: largest coefficient (a relative step of 0.4 %); with fewer it takes the 64-bit shift
NARROW_MIN_COEF = 256
#: ``forced``'s key suffix for "this 32-bit sum takes its 64-bit shift on every leg"
WIDE = "<wide>"


def _narrow_shift(ks: list[tuple[float, str]], kc: float, signals: dict) -> int | None:
    """The largest shift F whose quantized sum, plus the rounding half 2^(F-1), is proven
    below 2^31 (None: not even F = 0)."""
    best = None
    for f in range(0, 31):
        q = [abs(quantize(k, f)) for k, _ in ks]
        acc = (sum(qk * signals[s].int_bound for qk, (_, s) in zip(q, ks))
               + abs(quantize(kc, f)) + ((1 << (f - 1)) if f else 0))
        if max(q + [0]) > INT32_MAX or acc >= 2 ** 31:
            break
        best = f
    return best


def l1_gain(M: np.ndarray, G: np.ndarray, exact_steps: int = 4096, tol: float = 1e-12) -> np.ndarray:
    """An upper bound on sum_k |M^k G| (elementwise).

    The first ``exact_steps`` terms are summed exactly; after that the sum is doubled
    with S_2N <= S_N + |M^N| S_N (each further block is M^N times an earlier one), until
    |M^N| is below ``tol``: a valid, slightly conservative bound in a few dozen products.
    """
    P = G.copy()
    total = np.abs(P)
    Mn = np.eye(M.shape[0])
    for _ in range(exact_steps - 1):
        P = M @ P
        total += np.abs(P)
    Mn = np.linalg.matrix_power(M, exact_steps)
    for _ in range(64):
        if np.abs(Mn).max() < tol:
            return total
        total = total + np.abs(Mn) @ total
        Mn = Mn @ Mn
    raise CodegenError("estimator error dynamics converge too slowly for a bound analysis")


def cubic(v: float, u0: float) -> float:
    return u0 * ((v - u0) / u0) ** 3


def estimator_bounds(est, ks, u0, v_hi, offs, cb_lo, cb_hi, gate_V, K_recovery=None):
    """Bounds on the prediction, innovation and estimate for any ADC input sequence.

    The tick is linear in its carried state z = [x (6), vm_p, v_p, v1_p, cb_p (2 each)]
    and its inputs w = [vm, v, cb, g] (volts; cb, the cubic of V, enters as an independent
    bounded input; the correction c = K g of the gated innovation g, which is either the
    innovation within +-gate_V or 0, with K the nominal or the recovery gain, is an
    independent input within +-max(|K|, |K_r|) gate_V, whatever the switching). With w = w_c + w~, |w~| <= half range, every output o satisfies
    |o| <= |o_ss(w_c)| + sum_k |h_k| half_range, h the impulse response from w; this keeps
    the cancellations between V_k and V_{k-1} that a per-input bound would lose.
    """
    def tick(z, w):
        x, vm_p, v_p, v1_p, cb_p = z[:6], z[6:8], z[8:10], z[10:12], z[12:14]
        vm, v, cb, c = w[:2], w[2:4], w[4:6], w[6:12]
        v1 = np.array(ks) * v1_p + (1 - np.array(ks)) * v
        ua = 0.5 * (v + v_p) - u0
        u = np.r_[v, v_p, vm_p, v1 - v1_p, cb - cb_p]
        xp = est.A @ x + est.B @ ua
        inn = vm - est.H @ xp - est.D @ u
        xn = xp + c
        return np.r_[xn, vm, v, v1, cb], np.r_[xp, inn, xn]

    nz, nw = 14, 12
    kmax = np.abs(est.K) if K_recovery is None else np.maximum(np.abs(est.K), np.abs(K_recovery))
    c_hi = kmax @ np.full(2, gate_V)
    z0, w0 = np.zeros(nz), np.zeros(nw)
    cz, co = tick(z0, w0)
    Az = np.column_stack([tick(e, w0)[0] - cz for e in np.eye(nz)])
    Bz = np.column_stack([tick(z0, e)[0] - cz for e in np.eye(nw)])
    Cz = np.column_stack([tick(e, w0)[1] - co for e in np.eye(nz)])
    Dz = np.column_stack([tick(z0, e)[1] - co for e in np.eye(nw)])
    lo = np.r_[[-o[0] for o in offs], [-o[1] for o in offs], cb_lo, -c_hi]
    hi = np.r_[[v_hi - o[0] for o in offs], [v_hi - o[1] for o in offs], cb_hi, c_hi]
    wc, half = (lo + hi) / 2, (hi - lo) / 2
    zss = np.linalg.solve(np.eye(nz) - Az, Bz @ wc + cz)
    oss = Cz @ zss + Dz @ wc + co
    # impulse response of the outputs: Dz at lag 0, then Cz Az^(k-1) Bz
    gain = np.abs(Dz) + np.abs(Cz) @ l1_gain(Az, Bz)
    bound = np.abs(oss) + gain @ half
    return bound[:6], bound[6:8], bound[8:14]


def build_programs(des, ref_bounds: np.ndarray, uf_bound_V: float,
                   strict: bool = True) -> list[Program]:
    """Programs of all transmissions with one shift per statement across the legs.

    Each leg is built alone first; then every statement takes the smallest of the legs'
    largest admissible shifts (products: the largest required shift) and the legs are
    rebuilt with it, until the shifts settle. The coefficients stay per leg.
    """
    forced: dict[str, int] = {}
    for _ in range(10):
        progs = [build_program(des, i, ref_bounds, uf_bound_V, forced, strict)
                 for i in range(len(des.robot.legs))]
        if any(p.z_capped for p in progs) and not forced.get(Z_RESCALED):
            forced = {Z_RESCALED: 1}   # every leg's integrator in its own coarser scale
            continue
        new = shared_shifts(progs, forced)
        wide = {k for k in new if k.endswith(WIDE)}
        if wide <= set(forced) and all(s.shift == new[s.key] for p in progs for s in p.stmts):
            return progs
        forced = new
    raise CodegenError("fixed-point shifts did not settle across the legs")


def shared_shifts(progs: list[Program], forced: dict[str, int]) -> dict[str, int]:
    """The next ``forced`` of :func:`build_programs`: per statement the smallest of the legs'
    largest admissible shifts (products: the largest required shift), the markers kept;
    a 32-bit sum whose shared shift would leave some leg's largest coefficient under
    NARROW_MIN_COEF steps is marked WIDE (every leg then takes its 64-bit shift)."""
    new = {k: v for k, v in forced.items() if k == Z_RESCALED or k.endswith(WIDE)}
    for sts in zip(*(p.stmts for p in progs)):
        t = sts[0].key
        assert all(s.key == t for s in sts)
        new[t] = (max if sts[0].kind == "mul" or sts[0].fit_up else min)(s.natural for s in sts)
        # any leg, a 32-bit one or one that took its 64-bit shift alone: the shared shift is
        # the smallest, which may be another leg's 32-bit shift
        if any(st.narrow for st in sts) and any(
                max([abs(k) for k, _ in st.terms] + [0]) * 2.0 ** (new[t] - st.shift)
                < NARROW_MIN_COEF for st in sts):
            new[t + WIDE] = 1
            del new[t]      # rebuilt at each leg's 64-bit shift, then shared
    return new


def _declare_feedback(p: Program, ctl, board, ref_bounds: np.ndarray) -> dict[int, tuple]:
    """Declare the reference and error signals and the integrators' carried state (the
    estimator's anchor reads the last tick's integral, before the controller computes
    this tick's); returns each integrated actuator's (zmax, zlim).

    Integral action's limit zmax: the integrated error whose drive reaches the whole
    headroom about u_0 on its own (beyond, the drive is saturated anyway and a larger
    integral would only wind up). In the error's own integers the integration is exact
    (no rounding, nothing to feed back) and a plain 32-bit addition, so zlim is also at
    most what keeps the sum of the integral and one tick's error in a 32-bit word; the
    limit is a per-leg clip. Where that cap binds (Z_RESCALED) the integral has its own
    scale."""
    for i in range(4):
        # reference and error in the estimate's scale (fits: |x_ref| << |x| bound), so the
        # error is a plain subtraction
        xs = p.signals[f"x{i}"]
        p.add(f"xr{i}", ref_bounds[i], xs.unit, "reference table", scale=xs.scale)
        p.add(f"e{i}", (ref_bounds[i] + xs.bound) / HEADROOM, xs.unit, scale=xs.scale)
    out: dict[int, tuple] = {}
    if not ctl.integral:
        return out
    for a in ctl.integrated:
        zmax = board.headroom_V / float(np.abs(ctl.Li[:, a]).max())
        es = p.signals[f"e{2 * a}"]
        if p.forced.get(Z_RESCALED):
            p.add(f"zi{a}", zmax, "m", "integrated position error", scale=zmax / Z_LIMIT)
            p.signals[f"zi_p{a}"] = Signal(f"zi_p{a}", zmax / Z_LIMIT, p.signals[f"zi{a}"].bound,
                                           "m", "integrated error (previous tick)")
            out[a] = (zmax, None)
            continue
        zlim = min(zmax, (INT32_MAX - 1 - es.int_bound) * es.scale)
        if zlim <= 0:
            raise CodegenError(f"signal {p.leg}.e{2 * a}: the position error's bound leaves "
                               "no room for its integral in a 32-bit word")
        zlim = int(math.floor(zlim / es.scale)) * es.scale
        # capped by more than the bounds' own margin: the integral would lose authority
        p.z_capped |= zlim * HEADROOM < zmax
        p.signals[f"zi_p{a}"] = Signal(f"zi_p{a}", es.scale, zlim, "m",
                                       "integrated error (previous tick)")
        out[a] = (zmax, zlim)
    return out


def build_program(des, leg_index: int, ref_bounds: np.ndarray, uf_bound_V: float,
                  forced: dict[str, int] | None = None, strict: bool = True) -> Program:
    """Integer program of one transmission of design ``des`` (hamrgen.design.pipeline.Design).

    ``ref_bounds`` (4,) bounds |x_ref| over every table; ``uf_bound_V`` bounds |u_f|.
    """
    board = des.board
    leg = des.robot.legs[leg_index]
    est, ctl = des.estimators[leg_index], des.controllers[leg_index]
    cals = des.calibration[2 * leg_index:2 * leg_index + 2]
    u0 = board.u0_V
    adc_lsb, adc_max, dac_lsb = board.adc_lsb_V, board.adc_max, board.dac_lsb_V
    h = des.robot.period_s
    p = Program(leg, forced=dict(forced or {}), strict=strict)
    v_hi = adc_max * adc_lsb
    for a in range(2):
        p.add(f"vm_raw{a}", adc_max, "count", "raw ADC V^m", scale=1.0)
        p.add(f"v_raw{a}", adc_max, "count", "raw ADC V", scale=1.0)
    for a, cal in enumerate(cals):
        # one bound, hence one scale, for all voltages of an actuator: their differences
        # then have unit coefficients and cost a 32-bit subtraction. That needs the sum of
        # two bounds below 2^31, so each stays one count under SIGNAL_LIMIT (at 2^30 the
        # proof misses by one and every difference took two 64-bit products)
        bvm = bv = v_hi + max(abs(cal.offset_vm_V), abs(cal.offset_v_V))
        v_scale = bv * HEADROOM / (SIGNAL_LIMIT - 2)
        for nm in ("vm", "vm_p", "v", "v_p", "vlp", "vlp_p"):
            p.add(f"{nm}{a}", bv, "V", scale=v_scale)
        p.lin(f"vm{a}", [(adc_lsb, f"vm_raw{a}")], const=-cal.offset_vm_V)
        p.lin(f"v{a}", [(adc_lsb, f"v_raw{a}")], const=-cal.offset_v_V)
        k = math.exp(-h / cal.tau1_s)
        p.lin(f"vlp{a}", [(k, f"vlp_p{a}"), (1 - k, f"v{a}")])
        dmax = max(bv - u0, u0 + bv)
        p.add(f"d{a}", dmax, "V")
        p.lin(f"d{a}", [(1.0, f"v{a}")], const=-u0)
        p.mul(f"dd{a}", f"d{a}", f"d{a}", 1.0, "V^2")
        p.mul(f"cb{a}", f"dd{a}", f"d{a}", 1.0 / u0 ** 2, "V", "u0 ((V - u0)/u0)^3")
        p.signals[f"cb_p{a}"] = Signal(f"cb_p{a}", p.signals[f"cb{a}"].scale, p.signals[f"cb{a}"].bound, "V")
        # differences of two values in the same interval stay within its width, and that
        # fits the voltages' own scale (so the subtraction needs no rescaling)
        width = v_hi + abs(cal.offset_vm_V - cal.offset_v_V)
        vs = p.signals[f"v{a}"].scale
        p.add(f"dvlp{a}", width, "V", scale=vs)
        p.lin(f"dvlp{a}", [(1.0, f"vlp{a}"), (-1.0, f"vlp_p{a}")])
        p.add(f"dcb{a}", 2 * p.signals[f"cb{a}"].bound / HEADROOM, "V",
              scale=p.signals[f"cb{a}"].scale)
        p.lin(f"dcb{a}", [(1.0, f"cb{a}"), (-1.0, f"cb_p{a}")])
        p.add(f"ua{a}", bv + u0, "V")
        p.lin(f"ua{a}", [(0.5, f"v{a}"), (0.5, f"v_p{a}")], const=-u0)
    # measurement inputs in the estimator's order
    ks = [math.exp(-h / c.tau1_s) for c in cals]
    offs = [(c.offset_vm_V, c.offset_v_V) for c in cals]
    cb_lo = [cubic(-offs[a][1], u0) for a in range(2)]
    cb_hi = [cubic(v_hi - offs[a][1], u0) for a in range(2)]
    gate_V = des.options.innovation_gate_V
    k_rec = des.recovery_gains[leg_index]
    if strict or np.isfinite(gate_V):
        xpb, innb, xb = estimator_bounds(est, ks, u0, v_hi, offs, cb_lo, cb_hi, gate_V, k_rec)
    else:  # no gate: nothing bounds the estimate; the scales are then nominal
        xpb, innb, xb = np.full(6, 1e-3), np.full(2, 1e3), np.full(6, 1e-3)
    # both candidate updates share the estimate's scale (the pick copies integers)
    xcand = np.maximum(np.abs(est.K), np.abs(k_rec)) @ np.full(2, gate_V) + xpb
    # A delayed position (x4 = q_s(k-1), x5 = q_l(k-1): its row of A a unit vector, no input)
    # takes the scale of the position it copies, so that its prediction is that integer:
    # no product, no rounding, no residual (about 24 instructions a row on a Cortex-M)
    # The set is the estimator's structure (DELAYED), the same on every leg (the legs share
    # one code); a leg whose rows are not those copies is refused, not printed wrongly.
    copies = dict(DELAYED)
    for i, j in copies.items():
        row = np.zeros(6)
        row[j] = 1.0
        if not np.array_equal(est.A[i], row) or np.any(est.B[i]):
            raise CodegenError(f"transmission {p.leg}: estimate state {i} is not a copy of "
                               f"state {j} (its row of A, B); the tick prints it as one")
    xbound = [max(xb[i], xcand[i]) for i in range(6)]
    for i, j in copies.items():
        xbound[i] = xbound[j] = max(xbound[i], xbound[j])
    for i in range(6):
        unit = "m" if i in (0, 2, 4, 5) else "m/s"
        p.add(f"x{i}", xbound[i], unit, "estimate")
    for i in range(6):
        if i in copies:
            j = copies[i]
            # x{i} has x{j}'s bound, so its scale too: the copy is exact
            p.signals[f"xp{i}"] = replace(p.signals[f"x{i}"], name=f"xp{i}", doc="prediction (a copy)")
            p.lin(f"xp{i}", [(1.0, f"x{j}")])
            continue
        p.add(f"xp{i}", xpb[i], p.signals[f"x{i}"].unit, "prediction")
        # The estimate's slowest error mode is within 1e-4 of the unit circle: rounding
        # errors would random-walk in it. Error feedback (the residual of each rounding
        # joins the next tick's sum) makes them average out instead.
        p.lin(f"xp{i}", [(est.A[i, j], f"x{j}") for j in range(6)]
              + [(est.B[i, a], f"ua{a}") for a in range(2)], carry=True)
    # Innovation in difference form. The measurement weights of V_k, V_{k-1} and V^m_{k-1}
    # sum to one, so  V^m - d0 V - d1 V_p - d2 V^m_p = (V^m - V_p) - d0 (V - V_p)
    # - d2 (V^m_p - V_p): a constant level cancels exactly in integers too (quantised
    # weights that summed to 1 +- eps would turn the 112 V bias into a drift).
    meas: dict[int, list[tuple[float, str]]] = {}
    for r in range(2):
        width = v_hi + abs(cals[r].offset_vm_V - cals[r].offset_v_V)
        for nm, a_, b_ in (("f_mv", f"vm{r}", f"v_p{r}"), ("f_pv", f"vm_p{r}", f"v_p{r}"),
                           ("f_vv", f"v{r}", f"v_p{r}")):
            p.add(f"{nm}{r}", width, "V", scale=p.signals[f"v{r}"].scale)
            p.lin(f"{nm}{r}", [(1.0, a_), (-1.0, b_)])
        dr = est.D[r, r::2]  # weights of V_k, V_{k-1}, V^m_{k-1}, dV1, dcb for actuator r
        meas[r] = [(1.0, f"f_mv{r}"), (-dr[0], f"f_vv{r}"), (-dr[2], f"f_pv{r}"),
                   (-dr[3], f"dvlp{r}"), (-dr[4], f"dcb{r}")]
    for r in range(2):
        p.add(f"inn{r}", innb[r], "V", "innovation")
        p.lin(f"inn{r}", meas[r] + [(-est.H[r, j], f"xp{j}") for j in range(6)])
    # Innovation gate: a sample whose innovation exceeds gate_V on either channel (a stuck
    # or railed ADC, a glitch) does not correct the estimate; the tick runs on the model.
    # For recovery_s after the last gated tick the update uses the recovery gain, whose
    # error dynamics settle in milliseconds (the nominal filter's slowest mode: ~20 s).
    # resync: the firmware was told that ticks were missed (hamr_ctrl_missed)
    p.add("resync", 1.0, "1", "ticks were missed: no correction this tick", scale=1.0)
    p.flag("gok0", [(f"inn{q}", gate_V) for q in range(2)], veto="resync",
           doc="innovation within the gate")
    landing = des.landing_ticks if np.isfinite(gate_V) else 0
    if landing:
        # Landings (hamrgen.design.landing): the floor stopping a leg that the in-air model
        # says is moving closes the gate for a few ticks, by no more than a dead stop at
        # the fastest reference velocity gives; a faulty sensor keeps it closed, or closes
        # it by more. A closed tick within `landing` ticks of the closure's start and with
        # both innovations within landing_innovation_V is a landing: the update takes the
        # innovation clipped to the gate (the velocity the leg lost is real, and the
        # position is only integrated from it) and no recovery follows. Any other closed
        # tick is a fault: the measurement is dropped and the recovery gain runs after it.
        # The clip is in the innovation's own scale with each leg's gate as its limit (a
        # per-leg coefficient): no rescaling, so no rounding to feed back; |ing| <= gate_V
        # as before, so the bounds stand.
        for r in range(2):
            p.clip(f"inc{r}", f"inn{r}", gate_V, "innovation clipped to the gate")
        peak = des.landing_innovation_V[leg_index]
        p.flag("gcz", [("gok0", 0.5)], doc="the gate closed this tick (or ticks were missed)")
        p.count("gcl0", "gcz", "gcl_p0", landing + 1, "closed ticks left before a closure is a fault")
        p.flag("lng", [("gcl0", 0.5)], doc="closed for longer than a landing")
        p.flag("lnd", [("lng", 0.5)] + [(f"inn{r}", float(peak[r])) for r in range(2)],
               doc="no longer and no larger than a landing")
        p.flag("flt", [("gok0", 0.5), ("lnd", 0.5)], doc="closed, and not a landing: a fault")
        p.flag("gus", [("flt", 0.5)], veto="resync",
               doc="the (clipped) innovation corrects the estimate: no fault, no missed ticks")
        src, use = "inc", "gus"
    else:
        src, use = "inn", "gok0"
    for r in range(2):
        p.signals[f"ing{r}"] = Signal(f"ing{r}", p.signals[f"{src}{r}"].scale,
                                      p.signals[f"{src}{r}"].bound, "V", "gated innovation")
        p.pick(f"ing{r}", use, f"{src}{r}", None)
    p.count("rec0", use, "rec_p0", des.recovery_ticks, "recovery ticks left")
    trust = "rec_p0"
    z_limits = _declare_feedback(p, ctl, board, ref_bounds)
    if des.anchoring:
        # Anchoring (hamrgen.design.anchor): the leg in the air, where the model holds. The
        # lift's predicted position at or above the threshold ath (its reference's, or the
        # idle one) and both innovations within the model-trusting filter's own spread.
        # ath <= x <= ath + 2 W is one |.| <= W test of g = x - ath - W (W: every x fits).
        # The window is on the position, not on the drive: the feedback's velocity term
        # (the body's damping, hamrgen.design.pipeline.derived_k_d) and the integral's
        # stance offset move the drive against the leg's phase, and a window on the drive
        # opened with the rear feet still down (docs/design.md, "Anchoring")
        xs2 = p.signals["xp2"]
        w_m = xs2.bound
        p.signals["ath"] = Signal("ath", xs2.scale, xs2.bound, "m", "anchor threshold of the lift position")
        p.add("gan", 3 * w_m, "m", "lift position above the anchor threshold, less W")
        p.lin("gan", [(1.0, "xp2"), (-1.0, "ath")], const=-w_m)
        lim = des.anchor_innovation_V[leg_index]
        hold = des.anchor_latch_ticks
        if hold:
            # The veto, latched. A landing shows in the innovation as the foot meets the
            # floor; the load it leaves does not (the model's DC is wrong under it). The
            # test's spread is the model-trusting filter's steady state, and for its first
            # time constant an anchored stretch is the estimate converging onto the model,
            # so the test applies only once the stretch has settled (arl: anchored ticks
            # still needed, reloaded on a tick not anchored). From then on a veto is the
            # model failing, and it holds the anchor off to the window's end (hl: a count
            # cleared outside the window; `hold` only has to outlast the longest window).
            arm = des.anchor_arm_ticks
            p.flag("win", [("gan", w_m)], doc="the lift position in the anchor window")
            p.flag("iok", [(f"inn{r}", float(lim[r])) for r in range(2)], veto="resync",
                   doc="both innovations within the model-trusting filter's spread")
            p.signals["anc_p0"] = Signal("anc_p0", 1.0, 1.0, "1", "anchored on the last tick")
            p.count("arl0", "anc_p0", "arl_p0", arm, "anchored ticks before a veto latches")
            p.flag("arm", [("arl0", 0.5)], doc="anchored long enough for a veto to latch")
            # okw = 0 exactly on a latching veto: in the window, a veto, armed
            p.add("okw", 3.0, "1", "not a latching veto (0: one)", scale=1.0)
            p.lin("okw", [(-1.0, "win"), (1.0, "iok"), (-1.0, "arm")], const=2.0)
            p.count("hld0", "okw", "hl_p0", hold, "ticks the anchor stays off after a veto")
            p.signals["hl0"] = Signal("hl0", 1.0, float(hold), "tick",
                                      "the veto's latch: held to the window's end")
            p.pick("hl0", "win", "hld0", None)
            p.flag("anc", [("gan", w_m), ("hl0", 0.5)], veto="resync",
                   doc="anchored: the leg in the air, no veto since the stretch settled")
        else:
            p.flag("anc", [("gan", w_m)] + [(f"inn{r}", float(lim[r])) for r in range(2)],
                   veto="resync", doc="anchored: the leg in the air and the model holding")
        p.add("mt", des.recovery_ticks + 1.0, "tick", "model-trusting gain this tick (!= 0)", scale=1.0)
        p.lin("mt", [(1.0, "rec_p0"), (1.0, "anc")])
        trust = "mt"
    for i in range(6):
        xs = p.signals[f"x{i}"]
        p.signals[f"xn{i}"] = Signal(f"xn{i}", xs.scale, xs.bound, xs.unit, "estimate (updated)")
        # one of the two runs each tick (constant time per branch): the recovery gain while
        # ticks of recovery are left or anchored, else the nominal gain; each has its own
        # residual
        for nm, gain, branch in (("xb", k_rec, True), ("xa", est.K, False)):
            p.lin(f"xn{i}", [(1.0, f"xp{i}")] + [(gain[i, r], f"ing{r}") for r in range(2)],
                  carry=True, guard=(trust, branch), resid=f"{nm}{i}")
    # controller
    lo, hi = board.dac_limits
    for i in range(4):   # (xr, e declared by _declare_feedback)
        p.lin(f"e{i}", [(1.0, f"xr{i}"), (-1.0, f"xn{i}")])
    eb = np.array([p.signals[f"e{i}"].bound for i in range(4)])
    # run: the integrators run: the core drives this transmission (enabled) and integral
    # action is on (<prefix>_ctrl_integral: off against a floor that does not give way, a
    # rig's). Else the integrator is held at 0, so a loop enabled or switched back on after
    # any time starts without a wound-up integral
    p.add("run", 1.0, "1", "the integrators run (enabled, integral action on): else they are reset",
          scale=1.0)
    zb = np.zeros(2)
    ints = ctl.integrated
    if ctl.integral:
        for a in ints:
            zmax, zlim = z_limits[a]
            es = p.signals[f"e{2 * a}"]
            # Anti-windup (conditional integration): while the last tick's command sat on a
            # drive rail the error is not integrated (more integral could not move the drive)
            p.signals[f"ez{a}"] = Signal(f"ez{a}", es.scale, es.bound, "m", "error integrated this tick")
            p.pick(f"ez{a}", f"free_p{a}", f"e{2 * a}", None)
            if p.forced.get(Z_RESCALED):
                # The error's scale cannot hold the limit on some leg: the integral in a
                # scale that puts zmax at Z_LIMIT on every leg, its rounding fed back
                # (carry), so that the sum stays exact over time
                zs = p.signals[f"zi{a}"].scale
                p.add(f"zt{a}", zmax + es.bound, "m", "integrated position error, tentative", scale=zs)
                p.lin(f"zt{a}", [(1.0, f"zi_p{a}"), (1.0, f"ez{a}")], clamp=(-Z_LIMIT, Z_LIMIT),
                      carry=True, real_clamp=(-zmax, zmax))
                p.pick(f"zi{a}", "run", f"zt{a}", None)
                zb[a] = p.signals[f"zi{a}"].bound
                continue
            p.signals[f"zt{a}"] = Signal(f"zt{a}", es.scale, zlim + es.int_bound * es.scale, "m",
                                         "integrated position error, before its limit")
            p.lin(f"zt{a}", [(1.0, f"zi_p{a}"), (1.0, f"ez{a}")])
            p.clip(f"zc{a}", f"zt{a}", zlim, "integrated position error, limited")
            p.signals[f"zi{a}"] = Signal(f"zi{a}", es.scale, zlim, "m", "integrated position error")
            p.pick(f"zi{a}", "run", f"zc{a}", None)
            zb[a] = p.signals[f"zi{a}"].bound
    learned = des.learned_actuators
    du_max = board.headroom_V
    if learned:
        shifts = _learning_synthesis(p, des, leg_index, learned, du_max)
    guards = {g.actuator: g for g in stop_guards(des, leg_index)}
    per_ref = bool(guards) and des.stop_guard_per_reference
    if per_ref:
        # sgon: the running reference is one the guard acts on (a per-reference table)
        p.add("sgon", 1.0, "1", "the stop guard acts on the running reference", scale=1.0)
    for a, g in guards.items():
        _stop_guard(p, a, g, per_ref)
    for a in range(2):
        p.add(f"uf{a}", uf_bound_V, "V", "feed-forward table")
        g = guards.get(a)
        law_bound = (uf_bound_V + np.abs(ctl.L[a]) @ eb + np.abs(ctl.Li[a]) @ zb
                     + (du_max if a in learned else 0.0))
        law = ([(1.0, f"uf{a}")] + [(ctl.L[a, i], f"e{i}") for i in range(4)]
               + [(ctl.Li[a, b], f"zi{b}") for b in ints]
               + ([(1.0, f"du{a}")] if a in learned else []))
        push_V = g.gain_V_per_m * p.signals[f"sg{a}"].bound if g else 0.0
        if g:
            # the law's command in whole counts first, then the guard's push: the guard's
            # large gain would otherwise set the sum's shift (its coefficient must fit 32
            # bits) and round the law's terms differently; so where the guard is 0 the
            # command is the law's, count for count. The push is one product in whole
            # counts, bounded by the drive range: a 32-bit sum (no 64-bit multiply)
            p.add(f"cml{a}", law_bound, "V", "the law's command, before the stop guard", scale=dac_lsb)
            p.lin(f"cml{a}", law)
            p.add(f"sgp{a}", push_V, "V", "the stop guard's push", scale=dac_lsb)
            p.lin(f"sgp{a}", [(g.gain_V_per_m, f"sg{a}")], narrow=True)
            law = [(1.0, f"cml{a}"), (-1.0, f"sgp{a}")]
        p.add(f"cmd{a}", law_bound + push_V, "V", "DAC command", scale=dac_lsb)
        p.lin(f"cmd{a}", law, clamp=(lo, hi), real_clamp=(board.v_min_V, board.v_max_V))
    # the actuators whose rail state the next tick needs: the integrators' and the learned
    free = tuple(sorted(set(ints) | set(learned)))
    if free:
        for a in free:
            # free: the command is strictly inside the drive limits, |2 cmd - (lo + hi)| <=
            # hi - lo - 2 in half DAC counts (exact integers), carried to the next tick
            p.add(f"cmc{a}", (hi - lo) / 2 * dac_lsb / HEADROOM, "V", "command about the limits' centre",
                  scale=dac_lsb / 2)
            p.lin(f"cmc{a}", [(1.0, f"cmd{a}")], const=-(lo + hi) / 2 * dac_lsb)
            p.flag(f"free{a}", [(f"cmc{a}", (hi - lo - 2) / 2 * dac_lsb)],
                   doc="the command is inside the drive limits")
            p.signals[f"free_p{a}"] = Signal(f"free_p{a}", 1.0, 1.0, "1", "free, previous tick")
    if learned:
        _learning_update(p, des, leg_index, learned, du_max, shifts)
    p.dac_limits = (lo, hi)
    p.u0_counts = board.u0_counts
    p.dac_lsb_V, p.dac_max = dac_lsb, board.dac_max
    p.inputs = (*(f"{n}{a}" for a in range(2) for n in ("vm_raw", "v_raw")),
                *(f"xr{i}" for i in range(4)), "uf0", "uf1", *(("ath",) if des.anchoring else ()),
                *(("sgon",) if per_ref else ()),
                *learning_inputs(p), "resync", "run")
    p.carried = (*((f"{st}{a}", f"{src}{a}") for a in range(2)
                   for st, src in (("vm_p", "vm"), ("v_p", "v"), ("vlp_p", "vlp"), ("cb_p", "cb"))),
                 *((f"x{i}", f"xn{i}") for i in range(6)), ("rec_p0", "rec0"),
                 *((("gcl_p0", "gcl0"),) if "gcl0" in p.signals else ()),
                 *((("hl_p0", "hl0"), ("anc_p0", "anc"), ("arl_p0", "arl0"))
                   if "hl0" in p.signals else ()),
                 *((f"zi_p{a}", f"zi{a}") for a in ints),
                 *((f"free_p{a}", f"free{a}") for a in free))
    p.first_tick = {f"{src}{a}": tuple(f"{st}{a}" for st in sts) for a in range(2)
                    for src, sts in (("vm", ("vm_p",)), ("v", ("v_p", "vlp_p")), ("cb", ("cb_p",)))}
    # the feedback terms (0 in a feed-forward-only float run): the errors and the stop
    # guard, which acts on the estimate too
    p.feedback = tuple(f"e{i}" for i in range(4)) + tuple(f"sg{a}" for a in sorted(guards))
    p.outputs = ("cmd0", "cmd1")
    return p


def _stop_guard(p: Program, a: int, g, per_ref: bool = False) -> None:
    """The stop guard of actuator ``a`` (:mod:`hamrgen.design.guard`): ``sg{a}``, the
    estimate's distance beyond the references' envelope, limited to the stop margin, in
    the estimate's own scale. Exact integer steps: the estimate about the envelope's centre
    (a whole constant), limited to the envelope's half width and to it plus the margin (two
    per-leg limits), and the difference of the two; the command is the law's minus K sg{a}
    (a sum after the law's, :func:`build_program`).
    ``per_ref``: that difference only where the running reference is guarded (input
    ``sgon``), else 0: the paper's law, command for command."""
    x = f"xn{2 * a}"
    xs = p.signals[x]
    n = int(round(g.centre_m / xs.scale))      # the centre in whole counts: no rounding
    p.signals[f"sgs{a}"] = Signal(f"sgs{a}", xs.scale, xs.bound + abs(n) * xs.scale, "m",
                                  "estimate about the references' envelope centre")
    p.stmts.append(Stmt(f"sgs{a}", [(1, x)], 0, -n, acc_bound=xs.int_bound + abs(n),
                        real_terms=((1.0, x),), real_const=-n * xs.scale))
    p.clip(f"sgi{a}", f"sgs{a}", g.half_m, "estimate within the references' envelope")
    p.clip(f"sgo{a}", f"sgs{a}", g.half_m + g.margin_m, "estimate within the envelope and the stop margin")
    doc = "stop guard: the estimate beyond the references' envelope"
    d = f"sgd{a}" if per_ref else f"sg{a}"
    p.signals[d] = Signal(d, xs.scale, g.margin_m, "m", doc)
    p.lin(d, [(1.0, f"sgo{a}"), (-1.0, f"sgi{a}")])
    if per_ref:
        p.signals[f"sg{a}"] = Signal(f"sg{a}", xs.scale, g.margin_m, "m", doc + ", on a guarded reference")
        p.pick(f"sg{a}", "sgon", d, None)


# -- the stride-phase learning feed-forward (hamrgen.design.learning) -----------------------

#: the learning basis' integer scale: cos and sin in 2^-14 (products with 30-bit weights
#: stay far inside 2^62 for any number of harmonics the ideal Q-filter keeps)
BASIS_BITS = 14
LEARN_TAGS = "sl"   # the learned actuator's letter: swing, lift


def learning_harmonics(des) -> int:
    """H_max: the most harmonics any reference learns (the statements cover them all; a
    reference with fewer gets zero basis values above its own)."""
    return max([des.learning_plan(k).harmonics for k in des.references] or [0])


def stride_samples(des) -> int:
    """The most learning ticks one stride holds (one in DECIMATION of its ticks, its phase
    steps not a whole number of ticks): the stride sums' bound."""
    n = max(des.learning_plan(k).ticks_per_stride for k in des.references) + 2.0
    return math.ceil(n / DECIMATION) + 1


def learning_gains(des, key: str) -> np.ndarray:
    """(legs, learned, 2 H_max + 1): reference ``key``'s learning gains in the order of the
    gain inputs, [Re G_0 .. Re G_H, Im G_1 .. Im G_H] of H_max (0 above its own H)."""
    H = learning_harmonics(des)
    acts = des.learned_actuators
    plan = des.learning_plan(key)
    out = np.zeros((len(des.models), len(acts), 2 * H + 1))
    for i, a in enumerate(acts):
        g = plan.gain[:, a, :plan.harmonics + 1]
        out[:, i, :plan.harmonics + 1] = g.real
        out[:, i, H + 1:H + 1 + plan.harmonics] = g.imag[:, 1:]
    return out


def learning_inputs(p: Program) -> tuple[str, ...]:
    return tuple(n for n in p.c_inputs)


def _learning_synthesis(p: Program, des, leg: int, learned: tuple[int, ...],
                        du_max: float) -> dict[int, tuple[int, int]]:
    """The learning term's signals, declared before the law that adds the learned drive
    (its statements are the learning section, :func:`_learning_update`); returns each
    learned actuator's weight-update shift (and its natural value)."""
    shifts: dict[int, tuple[int, int]] = {}
    H = learning_harmonics(des)
    K = 2 * H + 1
    for k in range(K):
        p.add(f"lb{k}", 1.0 / HEADROOM, "1", "learning basis: 1, cos h phi, sin h phi", scale=2.0 ** -BASIS_BITS)
        p.c_inputs[f"lb{k}"] = f"lb[{k}]"
    for flag, doc in (("lu", "the leg's stride wrapped since its last learning tick, enabled: update the weights"),
                      ("la", "this leg's learning tick (one in DECIMATION, round robin)"),
                      ("lw", "restart the sums (the first learning tick after a wrap, or disabled)")):
        p.add(flag, 1.0 / HEADROOM, "1", doc, scale=1.0)
        p.c_inputs[flag] = flag
    plans = [des.learning_plan(k) for k in des.references]
    n_samples = stride_samples(des)
    for a in learned:
        tag = LEARN_TAGS[a]
        e_bound = p.signals[f"e{2 * a}"].bound + des.learning_leak_m_per_V[leg, a] * du_max
        p.add(f"ler{a}", e_bound / HEADROOM, "m", "learning error e - c du")
        lep = p.signals[f"ler{a}"]
        p.add(f"lq{a}", lep.bound / HEADROOM, "m", "learning error, 16 bits",
              scale=lep.bound / 2 ** 15)
        lq = p.signals[f"lq{a}"]
        p.signals[f"lqp{a}"] = Signal(f"lqp{a}", lq.scale, lq.bound, "m", "learning error of a trusted tick")
        for k in range(K):
            # the stride's sum of lqp b_k: its scale follows from lq's and the basis' (the
            # learning section updates it and the weights from it)
            p.mac(f"le{tag}{k}", [(1, f"lqp{a}", f"lb{k}")], n_samples * lq.bound,
                  "m", doc="stride sum", declare=True)
        s_e = p.signals[f"le{tag}0"].scale
        for k in range(K):
            p.add(f"lw{tag}{k}", du_max / HEADROOM, "V", "learned weight")
        s_w = p.signals[f"lw{tag}0"].scale
        g_max = max([float(np.abs(pl.gain[leg, a]).max()) for pl in plans if pl.harmonics >= 0] + [1e-30])
        # the gains' scale puts the largest at <= 2^30: s_g = s_w / (s_e 2^F)
        natural = int(math.floor(math.log2(SIGNAL_LIMIT * s_w / (g_max * HEADROOM * s_e))))
        key = f"lw{tag}0"
        sh = min(natural, p.forced.get(key, natural))
        if sh < 0 and p.strict:
            raise CodegenError(f"learning gains of {p.leg} do not fit their scale")
        s_g = s_w / (s_e * 2.0 ** sh)
        for h in range(H + 1):
            for part in ("c", "s") if h else ("c",):
                nm = f"lg{part}{tag}{h}"
                p.signals[nm] = Signal(nm, s_g, g_max * HEADROOM, "V/m", "learning gain Re/Im G_h")
                p.c_inputs[nm] = f"lg{tag}[{h if part == 'c' else H + h}]"
        p.add(f"du{a}", du_max / HEADROOM, "V", "learned drive (held)", scale=s_w)
        shifts[a] = (sh, natural)
        p.persistent += (tuple(f"lw{tag}{k}" for k in range(K)) + tuple(f"le{tag}{k}" for k in range(K))
                         + (f"du{a}", f"lep{a}"))
    return shifts


def _learning_update(p: Program, des, leg: int, learned: tuple[int, ...], du_max: float,
                     shifts: dict[int, tuple[int, int]]) -> None:
    """The tick's learning error, stored for the learning section, then the learning
    section (:attr:`Program.learn_from`): on the leg's learning tick, the weights' stride
    update (after a wrap, from the sums of the stride that ended), the stride sums
    (restarted on lw) and the learned drive du = sum W_k b_k, held from the next tick."""
    H = learning_harmonics(des)
    K = 2 * H + 1
    n_samples = stride_samples(des)
    for a in learned:
        # conditional learning: a tick after one whose command sat on a drive rail teaches
        # nothing but the leak (more learned drive could not move it), as the integrator's
        # anti-windup; stored every tick (one word), as the section runs after the tick
        e = p.signals[f"e{2 * a}"]
        p.signals[f"lep{a}"] = Signal(f"lep{a}", e.scale, e.bound, "m", "position error of a free tick")
        p.pick(f"lep{a}", f"free_p{a}", f"e{2 * a}", None)
    p.learn_from = len(p.stmts)
    for a in learned:
        tag = LEARN_TAGS[a]
        c = float(des.learning_leak_m_per_V[leg, a])
        # the learning error e - c du, du the drive this tick held
        p.lin(f"ler{a}", [(1.0, f"lep{a}"), (-c, f"du{a}")], guard=("la", True))
        # the learning error in 16 bits: its products with the 14-bit basis and their
        # stride sums then stay in 32-bit arithmetic (the learning needs no more resolution
        # than 2^-15 of the error's proven bound)
        p.lin(f"lq{a}", [(1.0, f"ler{a}")], guard=("la", True))
        # nor does a tick whose estimate is not trusted teach: the innovation gate closed,
        # or the recovery after it still running (a sensing fault would otherwise be
        # learned as a load, and unlearned only over many strides)
        if f"ltr{a}" not in p.signals:
            p.flag(f"ltr{a}", [("rec0", 0.0)], doc="no recovery running: the estimate may teach")
        lq = p.signals[f"lq{a}"]
        p.signals[f"lqp{a}"] = Signal(f"lqp{a}", lq.scale, lq.bound, "m", "learning error of a trusted tick")
        p.pick(f"lqp{a}", f"ltr{a}", f"lq{a}", None)
        # the weights' update reads the sums of the stride that ended, before they restart
        sh, natural = shifts[a]
        key = f"lw{tag}0"
        for k in range(K):
            h = (k + 1) // 2
            if k == 0:
                pairs = [(1, f"lgc{tag}0", f"le{tag}0")]
            elif k % 2:   # cos: Re G Sc + Im G Ss
                pairs = [(1, f"lgc{tag}{h}", f"le{tag}{k}"), (1, f"lgs{tag}{h}", f"le{tag}{k + 1}")]
            else:         # sin: Re G Ss - Im G Sc
                pairs = [(1, f"lgc{tag}{h}", f"le{tag}{k}"), (-1, f"lgs{tag}{h}", f"le{tag}{k - 1}")]
            p.mac(f"lw{tag}{k}", pairs, du_max, "V", base=f"lw{tag}{k}", guard=("lu", True),
                  shift=sh, natural=natural)
            p.stmts[-1].resid = key if k else None   # one shared shift for the group
        for k in range(K):
            p.mac(f"le{tag}{k}", [(1, f"lqp{a}", f"lb{k}")], n_samples * lq.bound, "m",
                  base=f"le{tag}{k}", reset="lw", guard=("la", True),
                  doc="stride sum of the learning error x basis")
        # the learned drive from the new weights, held until the leg's next learning tick
        p.mac(f"du{a}", [(1, f"lw{tag}{k}", f"lb{k}") for k in range(K)], du_max, "V",
              base=None, guard=("la", True), shift=BASIS_BITS, doc="learned drive")
