"""Equilibria and linearisations of the plant, derived from the one symbolic model.

Used by checks (resonances), by the open-loop drive design of ``hamrgen simulate`` and,
later, by the trajectory optimisation. These read the plant's true parameters: they
describe the simulation, never the estimator's knowledge.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from scipy.linalg import expm

from hamrgen.plant.params import N_STATES, PARAM_INDEX, STATE_INDEX
from hamrgen.plant.transmission import continuous_dynamics, expressions


@lru_cache(maxsize=1)
def _functions() -> tuple[ca.Function, ca.Function, ca.Function]:
    e = expressions()
    f = continuous_dynamics()
    a = ca.Function("A", [e.x, e.v_cmd, e.p], [ca.jacobian(e.xdot, e.x)])
    b = ca.Function("B", [e.x, e.v_cmd, e.p], [ca.jacobian(e.xdot, e.v_cmd)])
    return f, a, b


def rest_command_V(p: np.ndarray) -> np.ndarray:
    """u_0 = V_b / 2 on both actuators (simultaneous drive at rest)."""
    return np.full(2, 0.5 * p[PARAM_INDEX["bias_V"]])


def equilibrium(p: np.ndarray, v_cmd: np.ndarray | None = None, tol: float = 1e-12) -> np.ndarray:
    """Steady state of one transmission under a constant command (default u_0), by Newton.

    Starts from zero deflection with every voltage at the command, which is within a few
    millivolts and nanometres of the answer for any command inside the drive range.
    """
    f, a, _ = _functions()
    v = rest_command_V(p) if v_cmd is None else np.asarray(v_cmd, float)
    x = np.zeros(N_STATES)
    x[[4, 5, 6]] = v[0]
    x[[7, 8, 9]] = v[1]
    for _ in range(50):
        r = np.asarray(f(x, v, p)).ravel()
        step = np.linalg.solve(np.asarray(a(x, v, p)), r)
        x = x - step
        if np.max(np.abs(step[[0, 2]])) < tol and np.max(np.abs(step)) < 1e3 * tol:
            return x
    raise RuntimeError("plant equilibrium did not converge")


def linearize(p: np.ndarray, x0: np.ndarray | None = None,
              v0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time Jacobians (A, B) of the plant at (x0, v0), default the rest point."""
    _, a, b = _functions()
    v = rest_command_V(p) if v0 is None else np.asarray(v0, float)
    x = equilibrium(p, v) if x0 is None else np.asarray(x0, float)
    return np.asarray(a(x, v, p)), np.asarray(b(x, v, p))


@dataclass(frozen=True)
class Mode:
    """One lightly damped mode of the linearised plant."""

    freq_Hz: float      # undamped natural frequency |lambda| / (2 pi)
    damping: float      # damping ratio -Re(lambda) / |lambda|
    swing_share: float  # fraction of the mode shape's deflection on the swing actuator


def resonances(p: np.ndarray) -> list[Mode]:
    """Mechanical modes (complex pairs) of the plant linearised at rest, by frequency.

    The linearisation includes the sensing circuit, so the frequencies carry the shunt's
    electrical stiffening and damping, as a measurement on the rig would.
    """
    A, _ = linearize(p)
    lam, vec = np.linalg.eig(A)
    modes = []
    for i in np.flatnonzero(lam.imag > 0):
        w = abs(lam[i])
        qs, ql = abs(vec[0, i]), abs(vec[2, i])
        modes.append(Mode(w / (2 * np.pi), -lam[i].real / w, qs / (qs + ql)))
    return sorted(modes, key=lambda m: m.freq_Hz)


def frequency_response(p: np.ndarray, freqs_Hz: np.ndarray) -> np.ndarray:
    """Small-signal response from commanded voltage to deflection at rest.

    Returns complex G with shape (len(freqs), 2 outputs [q_s, q_l], 2 inputs), m/V.
    """
    A, B = linearize(p)
    C = np.zeros((2, N_STATES))
    C[0, 0] = C[1, 2] = 1.0
    out = np.empty((len(freqs_Hz), 2, 2), complex)
    eye = np.eye(N_STATES)
    for k, f in enumerate(freqs_Hz):
        out[k] = C @ np.linalg.solve(2j * np.pi * f * eye - A, B)
    return out


def voltage_input_model(p: np.ndarray, h_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The mechanics linearised at rest with the actuator voltages as inputs, discretised.

    Returns (A (4, 4), B (4, 2)) in the identified model's coordinates and convention:
    states [q_s, qdot_s, q_l, qdot_l], inputs V_s, V_l in deviation from u_0, held over a
    tick at the tick's mean (the process input of ``hamrgen.ident.model``). This is the
    best a 4-state linear model with these inputs can be near rest; the identification
    report compares the identified model with it to tell identification error from what
    the linear model class cannot represent. It reads the plant's true parameters.
    """
    A, _ = linearize(p)
    mech = [STATE_INDEX[n] for n in ("q_swing_m", "qdot_swing_m_per_s", "q_lift_m",
                                     "qdot_lift_m_per_s")]
    volts = [STATE_INDEX["v_swing_V"], STATE_INDEX["v_lift_V"]]
    # Force depends on the actuator voltage only; the circuit states enter through V.
    m = np.zeros((6, 6))
    m[:4, :4] = A[np.ix_(mech, mech)] * h_s
    m[:4, 4:] = A[np.ix_(mech, volts)] * h_s
    e = expm(m)
    return e[:4, :4], e[:4, 4:]
