"""The integer program of one transmission's tick, with provable bounds and Q formats.

A design (float matrices) becomes a list of statements over named int32 signals (the
arithmetic rule is ``hamrgen.codegen.fixedpoint``). The Python twin executes this list;
the C templates print it. Both therefore compute the same integers by construction, and
the tests check that they do.

Signals of transmission ``t`` (``a`` = 0 swing, 1 lift; ``i`` = state index):

* inputs: ``vm_raw[a]``, ``v_raw[a]`` (ADC counts), ``xr[i]`` (reference table, i < 4),
  ``uf[a]`` (feed-forward table, DAC counts as a signal); states carried between ticks:
  ``x[i]`` (estimate), ``vm_p[a]``, ``v_p[a]``, ``v1_p[a]``, ``cb_p[a]``;
* per tick: ``vm``, ``v`` (volts), ``v1`` (dielectric low-pass), ``d``, ``dd``, ``cb``
  (cubic of V about u_0), ``dv1``, ``dcb``, ``ua`` (process input), ``xp`` (prediction),
  ``inn`` (innovation), ``x`` (update), ``e`` (reference error), ``cmd`` (DAC counts).

Bounds: ADC counts lie in [0, 2^bits - 1] and table values are known, so every signal
has a bound: interval arithmetic for the feed-forward parts, and for the estimate the
l1 norm of the impulse response of x_k = (I - K H) A x_{k-1} + G w_k from all its inputs
w (each at its own bound), summed until its tail is below 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hamrgen.codegen.fixedpoint import ACC_LIMIT, INT32_MAX, SIGNAL_LIMIT, quantize
from hamrgen.errors import UserError

HEADROOM = 1.02  # bounds grow by 2 % for the rounding the analysis does not model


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
    """

    target: str
    terms: list[tuple[int, str]]
    shift: int
    const: int = 0
    clamp: tuple[int, int] | None = None
    kind: str = "lin"
    operands: tuple[str, str] | None = None
    acc_bound: int = 0


@dataclass
class Program:
    """One transmission's integer tick."""

    leg: str
    signals: dict[str, Signal] = field(default_factory=dict)
    stmts: list[Stmt] = field(default_factory=list)

    def add(self, name: str, bound: float, unit: str, doc: str = "", scale: float | None = None) -> Signal:
        if not np.isfinite(bound):
            raise UserError(f"signal {self.leg}.{name}: its bound is not finite")
        bound = max(bound * HEADROOM, 1e-30)
        s = Signal(name, scale if scale is not None else bound / SIGNAL_LIMIT, bound, unit, doc)
        if s.int_bound > INT32_MAX:
            raise UserError(f"signal {self.leg}.{name}: bound {bound:.4g} {unit} does not fit a "
                            f"32-bit word at scale {s.scale:.4g}; the design's gains are too large")
        self.signals[name] = s
        return s

    def lin(self, target: str, terms: list[tuple[float, str]], const: float = 0.0,
            clamp: tuple[int, int] | None = None) -> None:
        """Append ``target = const + sum c_j src_j`` (real coefficients and constant)."""
        t = self.signals[target]
        ks = [(c * self.signals[s].scale / t.scale, s) for c, s in terms if c != 0.0]
        kc = const / t.scale
        kmax = max([abs(k) for k, _ in ks] + [1e-300])
        mag = sum(abs(k) * self.signals[s].int_bound for k, s in ks) + abs(kc)
        shift = 0
        for f in range(0, 62):
            if kmax * 2.0 ** f >= INT32_MAX or mag * 2.0 ** f >= ACC_LIMIT / 2:
                break
            shift = f
        q = [(quantize(k, shift), s) for k, s in ks]
        q = [(k, s) for k, s in q if k != 0]
        acc = sum(abs(k) * self.signals[s].int_bound for k, s in q) + abs(quantize(kc, shift))
        if acc >= ACC_LIMIT:
            raise UserError(f"statement {self.leg}.{target}: accumulator bound {acc:.3g} "
                            "exceeds 2^62")
        self.stmts.append(Stmt(target, q, shift, quantize(kc, shift), clamp, acc_bound=acc))

    def mul(self, target: str, a: str, b: str, coef: float, unit: str, doc: str = "") -> None:
        """Append ``target = coef * a * b`` (coef > 0); the target's scale follows the shift."""
        sa, sb = self.signals[a], self.signals[b]
        prod = sa.int_bound * sb.int_bound
        shift = max(0, math.ceil(math.log2(max(prod, 1))) - 30)
        scale = coef * sa.scale * sb.scale * 2.0 ** shift
        bound = coef * sa.bound * sb.bound
        self.signals[target] = Signal(target, scale, bound * HEADROOM, unit, doc)
        self.stmts.append(Stmt(target, [], shift, kind="mul", operands=(a, b), acc_bound=prod))


def l1_gain(M: np.ndarray, G: np.ndarray, tol: float = 1e-12, max_iter: int = 5_000_000) -> np.ndarray:
    """sum_k |M^k G| (elementwise), until the tail term is below ``tol`` of the sum."""
    P = G.copy()
    total = np.abs(P)
    for _ in range(max_iter):
        P = M @ P
        a = np.abs(P)
        total += a
        if a.max() < tol * total.max():
            return total
    raise UserError("estimator error dynamics converge too slowly for a bound analysis")


def build_program(des, leg_index: int, ref_bounds: np.ndarray, uf_bound_V: float) -> Program:
    """Integer program of one transmission of design ``des`` (hamrgen.design.pipeline.Design).

    ``ref_bounds`` (4,) bounds |x_ref| over every table; ``uf_bound_V`` bounds |u_f|.
    """
    d = des.robot.data
    leg = des.robot.legs[leg_index]
    est, ctl = des.estimators[leg_index], des.controllers[leg_index]
    cals = des.calibration[2 * leg_index:2 * leg_index + 2]
    u0 = des.u0_V
    adc_lsb = d["adc"]["full_scale_V"] / (2 ** d["adc"]["bits"] - 1)
    adc_max = 2 ** d["adc"]["bits"] - 1
    dac_lsb = d["drive"]["dac_full_scale_V"] / (2 ** d["drive"]["dac_bits"] - 1)
    h = des.robot.period_s
    p = Program(leg)
    A = ("s", "l")
    v_hi = adc_max * adc_lsb
    for a in range(2):
        p.add(f"vm_raw{a}", adc_max, "count", "raw ADC V^m", scale=1.0)
        p.add(f"v_raw{a}", adc_max, "count", "raw ADC V", scale=1.0)
    for a, cal in enumerate(cals):
        bvm = v_hi + abs(cal.offset_vm_V)
        bv = v_hi + abs(cal.offset_v_V)
        for nm, b in (("vm", bvm), ("vm_p", bvm), ("v", bv), ("v_p", bv), ("v1", bv), ("v1_p", bv)):
            p.add(f"{nm}{a}", b, "V")
        p.lin(f"vm{a}", [(adc_lsb, f"vm_raw{a}")], const=-cal.offset_vm_V)
        p.lin(f"v{a}", [(adc_lsb, f"v_raw{a}")], const=-cal.offset_v_V)
        k = math.exp(-h / cal.tau1_s)
        p.lin(f"v1{a}", [(k, f"v1_p{a}"), (1 - k, f"v{a}")])
        dmax = max(bv - u0, u0 + bv)
        p.add(f"d{a}", dmax, "V")
        p.lin(f"d{a}", [(1.0, f"v{a}")], const=-u0)
        p.mul(f"dd{a}", f"d{a}", f"d{a}", 1.0, "V^2")
        p.mul(f"cb{a}", f"dd{a}", f"d{a}", 1.0 / u0 ** 2, "V", "u0 ((V - u0)/u0)^3")
        p.signals[f"cb_p{a}"] = Signal(f"cb_p{a}", p.signals[f"cb{a}"].scale, p.signals[f"cb{a}"].bound, "V")
        p.add(f"dv1{a}", 2 * bv, "V")
        p.lin(f"dv1{a}", [(1.0, f"v1{a}"), (-1.0, f"v1_p{a}")])
        p.add(f"dcb{a}", 2 * p.signals[f"cb{a}"].bound, "V")
        p.lin(f"dcb{a}", [(1.0, f"cb{a}"), (-1.0, f"cb_p{a}")])
        p.add(f"ua{a}", bv + u0, "V")
        p.lin(f"ua{a}", [(0.5, f"v{a}"), (0.5, f"v_p{a}")], const=-u0)
    # measurement inputs in the estimator's order
    u_names = ["v0", "v1", "v_p0", "v_p1", "vm_p0", "vm_p1", "dv10", "dv11", "dcb0", "dcb1"]
    u_bound = np.array([p.signals[n].bound for n in u_names])
    y_bound = np.array([p.signals[f"vm{a}"].bound for a in range(2)])
    ua_bound = np.array([p.signals[f"ua{a}"].bound for a in range(2)])
    IKH = np.eye(6) - est.K @ est.H
    M = IKH @ est.A
    G = np.hstack([IKH @ est.B, est.K, -est.K @ est.D])
    w_bound = np.r_[ua_bound, y_bound, u_bound]
    xb = l1_gain(M, G) @ w_bound
    for i in range(6):
        p.add(f"x{i}", xb[i], "m" if i in (0, 2, 4, 5) else "m/s", "estimate")
    xpb = np.abs(est.A) @ xb + np.abs(est.B) @ ua_bound
    for i in range(6):
        p.add(f"xp{i}", xpb[i], p.signals[f"x{i}"].unit, "prediction")
        p.lin(f"xp{i}", [(est.A[i, j], f"x{j}") for j in range(6)]
              + [(est.B[i, a], f"ua{a}") for a in range(2)])
    innb = y_bound + np.abs(est.H) @ xpb + np.abs(est.D) @ u_bound
    for r in range(2):
        p.add(f"inn{r}", innb[r], "V", "innovation")
        p.lin(f"inn{r}", [(1.0, f"vm{r}")] + [(-est.H[r, j], f"xp{j}") for j in range(6)]
              + [(-est.D[r, k], u_names[k]) for k in range(10)])
    # the update overwrites x: compute into xn, then copy (the C and twin do the same)
    for i in range(6):
        p.signals[f"xn{i}"] = Signal(f"xn{i}", p.signals[f"x{i}"].scale, p.signals[f"x{i}"].bound,
                                     p.signals[f"x{i}"].unit)
        p.lin(f"xn{i}", [(1.0, f"xp{i}")] + [(est.K[i, r], f"inn{r}") for r in range(2)])
    # controller
    lo = int(math.ceil(d["drive"]["v_min_V"] / dac_lsb - 1e-9))
    hi = int(math.floor(d["drive"]["v_max_V"] / dac_lsb + 1e-9))
    hi = min(hi, 2 ** d["drive"]["dac_bits"] - 1)
    for i in range(4):
        p.add(f"xr{i}", ref_bounds[i], p.signals[f"x{i}"].unit, "reference table")
        p.add(f"e{i}", ref_bounds[i] + p.signals[f"x{i}"].bound, p.signals[f"x{i}"].unit)
        p.lin(f"e{i}", [(1.0, f"xr{i}"), (-1.0, f"xn{i}")])
    eb = np.array([p.signals[f"e{i}"].bound for i in range(4)])
    for a in range(2):
        p.add(f"uf{a}", uf_bound_V, "V", "feed-forward table")
        cmd_bound = uf_bound_V + np.abs(ctl.L[a]) @ eb
        p.add(f"cmd{a}", cmd_bound, "V", "DAC command", scale=dac_lsb)
        p.lin(f"cmd{a}", [(1.0, f"uf{a}")] + [(ctl.L[a, i], f"e{i}") for i in range(4)],
              clamp=(lo, hi))
    p.dac_limits = (lo, hi)  # type: ignore[attr-defined]
    p.u0_counts = int(math.floor(u0 / dac_lsb + 0.5))  # type: ignore[attr-defined]
    return p
