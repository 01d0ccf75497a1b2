"""Floating-base natural frequencies of the whole robot standing on its floor.

The robot is let settle standing at u_0 (``WholeRobotPlant``, all four transmissions and the
MuJoCo body coupled as in a run), then the coupled one-substep map is linearised by central
finite differences about that state: chassis pose (tangent space of the free joint) and
twist, the four transmissions' states and the carried leg accelerations. MuJoCo's own
``mjd_transitionFD`` would linearise the rigid-body model alone; the legs' compliance lives
in the transmissions, so the map of the coupled substep is the one to differentiate.

The eigenvalues ``lambda`` of the map give ``s = log(lambda) / h``; heave, roll and pitch are
the lowest oscillatory modes whose chassis motion is mostly z, about x and about y.
The paper calls 15-35 Hz the "body dynamics" regime, where open-loop trotting does poorly.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hamrgen.plant.params import N_STATES, STATE_INDEX
from hamrgen.plant.factory import make_plant
from hamrgen.plant.whole_robot import u0_volts
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_LEGS

#: the paper's "body dynamics" band of stride frequencies
BODY_DYNAMICS_BAND_HZ = (15.0, 35.0)
SETTLE_S = 0.4
#: a mode is named heave, roll or pitch after the one of z, roll, pitch that leads its
#: vertical/rotational chassis motion (rotations counted at the body's end), if that motion
#: is at least this share of all its chassis motion; the lowest such mode gets the name
MIN_SHARE = 0.05
MAX_ZETA = 0.9


@dataclass(frozen=True)
class BodyMode:
    name: str            # heave, roll, pitch
    freq_Hz: float       # undamped natural frequency |s| / 2 pi
    damping: float       # -Re(s) / |s|

    @property
    def in_body_band(self) -> bool:
        lo, hi = BODY_DYNAMICS_BAND_HZ
        return lo <= self.freq_Hz <= hi


@dataclass(frozen=True)
class BodyModes:
    """Floating-base modes about standing, with the standing state they linearise."""

    modes: tuple[BodyMode, ...]
    standing_height_m: float     # chassis origin above the floor
    sag_m: float                 # sink under the robot's weight from feet-touching height

    def by_name(self, name: str) -> BodyMode:
        return next(m for m in self.modes if m.name == name)

    def summary(self) -> str:
        lo, hi = BODY_DYNAMICS_BAND_HZ
        parts = [f"{m.name} {m.freq_Hz:.1f} Hz (zeta {m.damping:.2f})" for m in self.modes]
        inside = [m.name for m in self.modes if m.in_body_band]
        where = (f"{', '.join(inside)} inside" if inside else "none inside") + \
            f" the paper's {lo:g}-{hi:g} Hz body-dynamics regime"
        return f"{'; '.join(parts)}; {where}"


def _eps(n_chassis: int) -> np.ndarray:
    """Finite-difference step per coordinate of the reduced state."""
    tx = np.full(N_STATES, 1e-4)                 # volts
    tx[[STATE_INDEX["q_swing_m"], STATE_INDEX["q_lift_m"]]] = 1e-8
    tx[[STATE_INDEX["qdot_swing_m_per_s"], STATE_INDEX["qdot_lift_m_per_s"]]] = 1e-5
    chassis = np.array([1e-7, 1e-7, 1e-7, 1e-5, 1e-5, 1e-5])[:n_chassis]
    # then the friction's bristles (N_LEGS x 3, m) and the chassis' previous velocity (6)
    return np.concatenate([chassis, chassis * 100.0, np.tile(tx, N_LEGS), np.full(3 * N_LEGS, 1e-8),
                           chassis * 100.0])


#: floating_base_modes by description: every design of one robot (each tuning candidate, the
#: learned term's gain and cut, the derived velocity weight) asks for the same modes
_MODES: dict[str, BodyModes] = {}


def floating_base_modes(robot: Robot) -> BodyModes:
    """Heave, roll and pitch of ``robot`` standing at u_0 (a deterministic computation,
    made once per description: about 0.4 s)."""
    key = json.dumps(robot.data, sort_keys=True, default=str)
    if key not in _MODES:
        _MODES[key] = _floating_base_modes(robot)
    return _MODES[key]


def _floating_base_modes(robot: Robot) -> BodyModes:
    pl = make_plant(robot, "whole", noise=False)
    m = pl.model
    u = u0_volts(pl)
    z_touch = float(pl.data.qpos[2])
    for _ in range(int(round(SETTLE_S / pl.period_s))):
        pl.step_volts(u)
    s0 = pl.get_state()
    nq, nv = m.nq, m.nv
    k0 = nq + nv
    n_red = 12 + N_LEGS * N_STATES + 3 * N_LEGS + 6

    def to_full(d: np.ndarray) -> np.ndarray:
        s = s0.copy()
        qpos = s0[:nq].copy()
        dq = np.zeros(nv)
        dq[:6] = d[:6]
        mujoco.mj_integratePos(m, qpos, dq, 1.0)
        s[:7] = qpos[:7]
        s[nq:nq + 6] += d[6:12]
        s[k0:] += d[12:]
        return s

    def to_red(s: np.ndarray, ref: np.ndarray) -> np.ndarray:
        dq = np.zeros(nv)
        mujoco.mj_differentiatePos(m, dq, 1.0, ref[:nq], s[:nq])
        return np.concatenate([dq[:6], s[nq:nq + 6] - ref[nq:nq + 6], s[k0:] - ref[k0:]])

    def phi(s: np.ndarray) -> np.ndarray:
        pl.set_state(s)
        pl.substep(u)
        return pl.get_state()

    ref = phi(s0)
    eps = _eps(6)
    jac = np.empty((n_red, n_red))
    for i in range(n_red):
        d = np.zeros(n_red)
        d[i] = eps[i]
        jac[:, i] = (to_red(phi(to_full(d)), ref) - to_red(phi(to_full(-d)), ref)) / (2 * eps[i])
    lam, vec = np.linalg.eig(jac)
    s = np.log(lam.astype(complex)) / pl.h_s
    half_len = 0.5 * robot.data["body"]["chassis_size_m"][0]
    # chassis displacement of each mode, scaled to metres at the body's end
    disp = np.abs(vec[[2, 3, 4], :]) * np.array([[1.0], [half_len], [half_len]])
    total = np.abs(vec[:3, :]).sum(axis=0) + np.abs(vec[3:6, :]).sum(axis=0) * half_len
    freq = np.abs(s) / (2 * math.pi)
    zeta = -s.real / np.maximum(np.abs(s), 1e-300)
    # oscillatory modes only: with the regularised (viscous) friction the feet creep, and
    # the creep modes are real (overdamped)
    ok = (s.imag > 0) & (freq > 1.0) & (freq < 1000.0) & (zeta < MAX_ZETA)
    modes = []
    vert = disp.sum(axis=0)                 # z, roll, pitch motion of each mode
    for row, name in enumerate(("heave", "roll", "pitch")):
        lead = disp[row] / np.maximum(vert, 1e-300)
        share = vert / np.maximum(total, 1e-300)
        cand = np.flatnonzero(ok & (lead >= 0.5) & (share >= MIN_SHARE))
        j = int(cand[np.argmin(freq[cand])]) if cand.size else int(np.argmax(np.where(ok, lead, 0)))
        modes.append(BodyMode(name, float(freq[j]), float(zeta[j])))
    pl.set_state(s0)
    return BodyModes(tuple(modes), float(s0[2]), z_touch - float(s0[2]))
