"""Leg reference trajectories: the paper's parametric trot and pronk (Table 1) and sines.

Shapes are defined in leg space (fore-aft l^x, vertical l^z, normalised to +-1) as
piecewise-linear "desired" trajectories over one stride (phase 0..1):

* swing (both gaits): from front (+1) to back (-1) at constant speed during the leg
  retraction period S1 (% of T), then back to the front during the rest of the stride.
* trot lift: touch-down at the start of retraction (0), maximum leg adduction S2 (% of A_L,
  negative = below the neutral height) at mid-retraction, lift-off (0) at its end, and the
  apex (+1) half-way through protraction.
* pronk lift: the leg is adducted (-1) for the leg adduction period S3 (% of T) starting at
  the beginning of retraction, then abducted (+1) for the rest, with linear transitions of
  10 % T centred on the switch points.

A periodic least-squares cubic spline (12 uniform knots per stride) smooths the
piecewise-linear shape (paper Fig. 5). The leg-space scale is the leg-tip travel produced by
+A_S, -A_S, +A_L and -A_L in the transmission kinematics (each half-axis scaled alone); the smooth leg-space path is then mapped to
actuator space by inverting the kinematics (Newton, per sample), so the actuator references
reach about A_S and A_L. Trot runs diagonal pairs (FL, RR) and (FR, RL) half a stride
apart; pronk runs all legs in phase.

The transmission kinematics are design geometry (the angle polynomials and foot offset of
the robot description), which the paper also uses to map estimates to leg positions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import make_lsq_spline

from hamrgen.errors import DesignError
from hamrgen.plant.from_robot import transmission_params
from hamrgen.plant.transmission import expressions
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_LEGS

GAITS = ("trot", "pronk", "sine")
#: Table 1 amplitudes (m)
TABLE1_AMPLITUDE_M = {"trot": 175e-6, "pronk": 150e-6, "sine": 150e-6}
PHASE_OFFSETS = {"trot": (0.0, 0.5, 0.5, 0.0), "pronk": (0.0, 0.0, 0.0, 0.0),
                 "sine": (0.0, 0.0, 0.0, 0.0)}  # FL, FR, RL, RR
TABLE_POINTS = 256


@dataclass(frozen=True)
class GaitSpec:
    """One reference: gait, stride frequency and shape parameters (percent as in Table 1)."""

    gait: str
    freq_Hz: float
    s1: float = 60.0   # leg retraction period, % T
    s2: float = -25.0  # trot: maximum leg adduction, % A_L
    s3: float = 50.0   # pronk: leg adduction period, % T
    amplitude_swing_m: float | None = None
    amplitude_lift_m: float | None = None

    def validated(self) -> "GaitSpec":
        if self.gait not in GAITS:
            raise DesignError(f"gait {self.gait!r}: choose one of {', '.join(GAITS)}")
        if not 0 < self.freq_Hz <= 200:
            raise DesignError(f"stride frequency {self.freq_Hz:g} Hz: must be in (0, 200]")
        if not 10 <= self.s1 <= 90:
            raise DesignError(f"s1 = {self.s1:g}: leg retraction period must be in [10, 90] % T")
        if not -100 <= self.s2 <= 100:
            raise DesignError(f"s2 = {self.s2:g}: maximum leg adduction must be in [-100, 100] % A_L")
        if not 15 <= self.s3 <= 85:
            raise DesignError(f"s3 = {self.s3:g}: leg adduction period must be in [15, 85] % T")
        return self

    @property
    def amplitudes_m(self) -> tuple[float, float]:
        a = TABLE1_AMPLITUDE_M[self.gait]
        return (self.amplitude_swing_m or a, self.amplitude_lift_m or a)

    @property
    def key(self) -> str:
        """Stable name, e.g. ``trot-20Hz``, used in design files and reports."""
        return reference_key(self.gait, self.freq_Hz)


def reference_key(gait: str, freq_Hz: float) -> str:
    """The reference's stable name, e.g. ``trot-20Hz`` (:attr:`GaitSpec.key`)."""
    return f"{gait}-{freq_Hz:g}Hz"


def parse_reference_key(text: str) -> tuple[str, float]:
    """(gait, stride frequency in Hz) of a reference named ``trot-20Hz``, ``trot-20`` or
    ``trot:20`` (the forms scripts and benchmarks take)."""
    t = text.strip()
    for sep in ("-", ":"):
        gait, _, freq = t.partition(sep)
        if gait in GAITS and freq:
            try:
                f = float(freq[:-2] if freq.endswith("Hz") else freq)
            except ValueError:
                break
            if np.isfinite(f) and f > 0:
                return gait, f
            break
    raise DesignError(f"reference {text!r}: write a gait ({', '.join(GAITS)}) and a stride "
                      "frequency in Hz, e.g. pronk-10Hz, pronk-10 or pronk:10")


def leg_shape(spec: GaitSpec, phase: np.ndarray) -> np.ndarray:
    """Piecewise-linear desired (l^x, l^z), normalised, at ``phase`` in [0, 1); (n, 2)."""
    p = np.mod(phase, 1.0)
    if spec.gait == "sine":
        return np.c_[np.cos(2 * np.pi * p), np.sin(2 * np.pi * p)]
    s1 = spec.s1 / 100
    swing = np.interp(p, [0.0, s1, 1.0], [1.0, -1.0, 1.0])
    if spec.gait == "trot":
        lift = np.interp(p, [0.0, s1 / 2, s1, (1 + s1) / 2, 1.0],
                         [0.0, spec.s2 / 100, 0.0, 1.0, 0.0])
    else:
        s3, ramp = spec.s3 / 100, 0.05
        lift = np.interp(p, [0.0, ramp, s3 - ramp, s3 + ramp, 1 - ramp, 1.0],
                         [0.0, -1.0, -1.0, 1.0, 1.0, 0.0])
    return np.c_[swing, lift]


def smooth_shape(spec: GaitSpec, phase: np.ndarray, knots_per_stride: int = 12) -> np.ndarray:
    """Periodic least-squares cubic spline of :func:`leg_shape`, evaluated at ``phase``."""
    if spec.gait == "sine":
        return leg_shape(spec, phase)
    dense = np.linspace(-1.0, 2.0, 3 * 400, endpoint=False)
    y = leg_shape(spec, dense)
    k = 3
    inner = np.arange(-1.0, 2.0 + 1e-9, 1.0 / knots_per_stride)
    t = np.r_[[inner[0]] * k, inner, [inner[-1]] * k]
    spl = make_lsq_spline(dense, y, t, k=k)
    return spl(np.mod(phase, 1.0))


class Kinematics:
    """Leg-tip map (l^x, l^z) of one leg and its inverse, from the design geometry."""

    def __init__(self, robot: Robot, leg: str):
        e = expressions()
        q = ca.SX.sym("q", 2)
        x = ca.vertcat(q[0], 0, q[1], 0, ca.SX.zeros(6))
        xz = ca.substitute(e.leg_xz_m, e.x, x)
        p = transmission_params(robot, leg)
        # keep only geometry: the leg-tip map depends on no other parameter
        xz = ca.substitute(xz, e.p, ca.DM(p))
        self._f = ca.Function("xz", [q], [xz])
        self._j = ca.Function("J", [q], [ca.jacobian(xz, q)])

    def forward(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(self._f(np.asarray(q, float))).ravel()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(2, 2): d(l^x, l^z) / d(q_swing, q_lift) at deflections ``q``."""
        return np.asarray(self._j(np.asarray(q, float)))

    def forward_many(self, q: np.ndarray) -> np.ndarray:
        """(n, 2) deflections -> (n, 2) leg tips, one vectorised evaluation."""
        q = np.asarray(q, float)
        return np.asarray(self._f.map(len(q))(q.T)).T

    def inverse(self, target: np.ndarray, q0: np.ndarray | None = None) -> np.ndarray:
        q = np.zeros(2) if q0 is None else np.asarray(q0, float).copy()
        for _ in range(100):
            r = self.forward(q) - target
            step = np.linalg.solve(self.jacobian(q), r)
            # damped Newton: at most 20 um per iteration keeps it on the physical branch
            step *= min(1.0, 20e-6 / max(np.max(np.abs(step)), 1e-30))
            q -= step
            if np.max(np.abs(step)) < 1e-13:
                return q
        raise DesignError(f"leg-tip target (l^x, l^z) = ({target[0] * 1e3:.3f}, "
                        f"{target[1] * 1e3:.3f}) mm is outside the transmission's reach; "
                        "lower the amplitudes")


@dataclass(frozen=True)
class Reference:
    """One gait's actuator-space reference for every leg, tabulated over one stride.

    ``x_ref`` (4 legs, TABLE_POINTS, 4) holds [q_s, qdot_s, q_l, qdot_l] at phase
    j / TABLE_POINTS of each leg's own stride (apply the leg's phase offset when reading);
    ``leg_xz_m`` (4, TABLE_POINTS, 2) is the leg-space path it realises.
    """

    spec: GaitSpec
    x_ref: np.ndarray
    leg_xz_m: np.ndarray
    phase_offsets: tuple[float, ...]

    def stride_ticks(self, leg: int, n: int) -> np.ndarray:
        """Leg ``leg``'s reference state sampled at the ``n`` ticks of one stride, in the
        leg's own phase (the feed-forward's grid), shape (n, 4), by linear interpolation."""
        ph = np.arange(n) / n
        grid = np.arange(TABLE_POINTS + 1) / TABLE_POINTS
        return np.stack([np.interp(ph, grid, np.r_[self.x_ref[leg, :, j], self.x_ref[leg, 0, j]])
                         for j in range(4)], axis=1)

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """Reference state at times ``t_s`` (n,), shape (n, N_LEGS, 4), by linear interpolation."""
        n = TABLE_POINTS
        out = np.empty((len(t_s), N_LEGS, 4))
        for leg in range(N_LEGS):
            ph = np.mod(self.spec.freq_Hz * np.asarray(t_s) + self.phase_offsets[leg], 1.0) * n
            i0 = np.floor(ph).astype(int) % n
            w = (ph - np.floor(ph))[:, None]
            out[:, leg] = (1 - w) * self.x_ref[leg, i0] + w * self.x_ref[leg, (i0 + 1) % n]
        return out


def build_reference(robot: Robot, spec: GaitSpec, stop_margin: float = 0.95) -> Reference:
    """Actuator-space reference of ``spec`` for every leg of ``robot`` (see module docstring)."""
    spec = spec.validated()
    a_s, a_l = spec.amplitudes_m
    phase = np.arange(TABLE_POINTS) / TABLE_POINTS
    shape = smooth_shape(spec, phase)
    xs, xzs = [], []
    for leg in robot.legs:
        kin = Kinematics(robot, leg)
        # Scale each half-axis by the leg-tip travel of +-A. +1 is the front (largest l^x)
        # and the top (largest l^z), whichever actuator sign produces it.
        fx = [kin.forward([a_s, 0])[0], kin.forward([-a_s, 0])[0]]
        fz = [kin.forward([0, a_l])[1], kin.forward([0, -a_l])[1]]
        sx, sz = shape[:, 0], shape[:, 1]
        target = np.c_[np.where(sx > 0, sx * max(fx), -sx * min(fx)),
                       np.where(sz > 0, sz * max(fz), -sz * min(fz))]
        q = np.empty((TABLE_POINTS, 2))
        qk = np.zeros(2)
        for j in range(TABLE_POINTS):
            qk = kin.inverse(target[j], qk)
            q[j] = qk
        stop = min(robot.data["legs"][leg][a]["hard_stop_m"] for a in ("swing", "lift"))
        if np.abs(q).max() > stop_margin * stop:
            raise DesignError(f"reference {spec.key} for leg {leg} reaches "
                            f"{np.abs(q).max() * 1e6:.0f} um, outside the actuator range "
                            f"(+-{stop_margin * stop * 1e6:.0f} um, {stop_margin:.0%} of the hard "
                            f"stop); lower the amplitude or "
                            f"{'S2' if spec.gait == 'trot' else 'S3'}")
        # periodic central differences give the velocity reference
        dphase = 1.0 / TABLE_POINTS
        qd = (np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0)) / (2 * dphase) * spec.freq_Hz
        xs.append(np.c_[q[:, 0], qd[:, 0], q[:, 1], qd[:, 1]])
        xzs.append(target)
    return Reference(spec, np.stack(xs), np.stack(xzs), PHASE_OFFSETS[spec.gait])
