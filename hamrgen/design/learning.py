"""A stride-phase learning feed-forward (repetitive control) for the running robot
(docs/design.md, "A stride-phase learning feed-forward").

The paper's law u = u_f + L (x_r - x_hat) has no term for the load the leg carries in
stance and takes at the landing: a periodic disturbance at the stride frequency and its
harmonics. The learned term adds, per learned actuator, a drive correction held as the
first H harmonics of the stride, indexed by the leg's reference phase:

    du(phi) = sum_{k} W_k b_k(phi),   b = [1, cos phi, sin phi, cos 2 phi, ...]

and learned from the firmware's own signals once per stride of each leg (on its first
learning tick after its phase wraps), from the stride's Fourier sums of the learning
error e - c du (e = q_r - q_hat, the position error of the estimate; a tick after one on
a drive rail teaches only the leak, and an untrusted one nothing):

    W_h <- W_h + G_h E_h,    G_h = (2 for h > 0) gamma exp(j theta_h) / N

* the Q-filter is ideal: harmonics above ``cut_Hz`` are not represented (H = floor(cut / f));
* theta_h = -arg T(h w): the lead that undoes the identified closed loop's phase at each
  harmonic (T: from the learned command to the position, the identified model with the
  design's LQR and voltage lag, hamrgen.design.learning.closed_loop_T);
* gamma = g / |T(0)| with g = 1 / (SEPARATION tau_body f): one stride removes the
  fraction g of a low harmonic's error, so the table moves SEPARATION times slower than
  the body's slowest mode (tau_body = 1 / (zeta w) of the description's floating-base
  modes) and the gait settles onto each new orbit before the table moves on;
* c = RESIDUAL / (1 - RESIDUAL) |T(0)|: learning from e - c du leaves RESIDUAL of the
  periodic error at DC and keeps the table bounded (the repetitive controller's leak).

Convergence, per harmonic and actuator (the stride long against the loop's time
constants): |1 - gamma exp(j theta_h) (T_h + c)| < 1, checked on the identified loop in
air and with contact as an added stiffness of up to 3x the actuator's own and damping
ratio up to 0.5 (CONTACT_FAMILY). A harmonic that fails any of them is not learned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

from hamrgen.errors import DesignError
from hamrgen.plant.body_modes import floating_base_modes

#: the learning's time constant against the body's slowest mode
SEPARATION = 5.0
#: the periodic error left at DC (the leak), fraction
RESIDUAL = 0.05
#: contact as an added stiffness r x the actuator's own and damping ratio zeta
CONTACT_FAMILY = tuple((r, z) for r in (0.5, 1.0, 3.0) for z in (0.0, 0.2, 0.5))
#: which actuators learn: "lift" (the transmissions that carry the body's weight) or "both"
LEARNED = {"lift": (1,), "both": (0, 1)}
#: the learning's work (stride sums, weights and the learned drive) runs on one tick in
#: this many for each leg, the legs staggered: on no tick does more than one leg do it. It
#: runs after the tick (the firmware's learning routine, once per tick for at most one
#: leg, outside the transmissions' code), so the drive it computes is held from the next
#: tick for DECIMATION ticks (that zero-order hold is part of the loop the lead and the
#: check see), and the stride sums are taken over every DECIMATION-th tick (312 Hz at
#: 2.5 kHz: above twice the learned harmonics). It keeps the per-tick cost within a
#: quarter of the core's (PIL, docs/design.md).
DECIMATION = 8


def _cont(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, B, np.eye(m)
    Lg = sl.logm(M).real / h
    return Lg[:n, :n], Lg[:n, n:]


def _disc(Ac: np.ndarray, Bc: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = Bc.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = Ac, Bc
    E = sl.expm(M * h)
    return E[:n, :n], E[:n, n:]


def checked_loops(A: np.ndarray, B: np.ndarray, h: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The identified in-air model and the contact family's models of one transmission."""
    Ac, Bc = _cont(A, B, h)
    return [(A, B)] + [contact_model(Ac, Bc, h, r, z) for r, z in CONTACT_FAMILY]


def contact_model(Ac0: np.ndarray, Bc: np.ndarray, h: float, r: float, zeta: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The identified in-air model (continuous: Ac0, Bc) with contact on both actuators:
    an added stiffness r k_a and damping 2 zeta w_a (ratios of the identified mode's own,
    w_a^2 = -Ac[2a+1, 2a])."""
    Ac = Ac0.copy()
    for a in range(2):
        i = 2 * a + 1
        w2 = -Ac[i, 2 * a]
        Ac[i, 2 * a] -= r * w2
        Ac[i, 2 * a + 1] -= 2 * zeta * math.sqrt(max(w2, 0.0))
    return _disc(Ac, Bc, h)


def closed_loop_T(A: np.ndarray, B: np.ndarray, L: np.ndarray, lag_a: np.ndarray,
                  lag_b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(len(w), 2, 2): the loop from a drive added to the command to the positions at w
    rad/tick: x+ = A x + B (v + v+)/2 (the model's input is the tick's mean voltage), the
    identified lag v+ = a v + b c, c = du - L x (x_hat = x assumed)."""
    n = A.shape[0]
    la, lb = np.diag(lag_a), np.diag(lag_b)
    m = n + 2
    Lx = np.zeros((2, m))
    Lx[:, :4] = L
    Acl = np.zeros((m, m))
    Bcl = np.zeros((m, 2))
    Acl[n:] = -lb @ Lx
    Acl[n:, n:] += la
    Bcl[n:] = lb
    Acl[:n] = -0.5 * B @ lb @ Lx
    Acl[:n, :n] += A
    Acl[:n, n:] += 0.5 * B @ (np.eye(2) + la)
    Bcl[:n] = 0.5 * B @ lb
    C = np.zeros((2, m))
    C[0, 0] = C[1, 2] = 1.0
    z = np.exp(1j * np.atleast_1d(np.asarray(w, float)))
    return np.array([C @ np.linalg.solve(zz * np.eye(m) - Acl, Bcl) for zz in z])


def body_time_constant_s(robot) -> float:
    """The slowest floating-base mode's time constant 1 / (zeta w) of the description's body
    on its floor (hamrgen.plant.body_modes)."""
    modes = floating_base_modes(robot).modes
    return max(1.0 / (max(m.damping, 1e-3) * 2 * math.pi * m.freq_Hz) for m in modes)


@dataclass(frozen=True)
class LearningPlan:
    """The learned term of one reference (every leg)."""

    harmonics: int                 # H: harmonics learned (after the convergence check)
    ticks_per_stride: float        # N
    gain: np.ndarray               # (legs, 2, H + 1) complex G_h per actuator (0 where not learned)
    rho: float                     # worst |1 - gamma e^{j theta} (T + c)| over the checked loops
    learned: bool = True           # False: the reference's body flies; nothing is learned


def drive_hold(w: np.ndarray) -> np.ndarray:
    """The learned drive's zero-order hold at ``w`` rad/tick: computed at the end of the
    leg's learning tick, it drives the DECIMATION ticks after it."""
    return np.mean([np.exp(-1j * w * d) for d in range(1, DECIMATION + 1)], axis=0)


def learning_g(freq_Hz: float, tau_body_s: float) -> float:
    return min(0.5, 1.0 / (SEPARATION * tau_body_s * freq_Hz))


def plan_reference(des, freq_Hz: float, cut_Hz: float, actuators: tuple[int, ...],
                   tau_body_s: float, loops: list, supported: bool = True) -> LearningPlan:
    """Harmonics, gains and the convergence figure of the learned term at ``freq_Hz``.
    ``supported`` False (the reference's body flies part of the stride): no term, zero
    gains (the checked loops, one leg's in air or in contact, do not hold the flight's
    stride-to-stride coupling: the takeoff the learned drive changes sets the next
    landing; docs/design.md)."""
    h = des.robot.period_s
    N = des.robot.loop_hz / freq_Hz
    if DECIMATION >= N:
        raise DesignError(f"a {freq_Hz:g} Hz stride is not longer than {DECIMATION} ticks: "
                          "the learning tick cannot see its wraps; lower the reference's "
                          "frequency or design with learning off")
    legs = len(des.models)
    if not supported:
        return LearningPlan(0, N, np.zeros((legs, 2, 1), complex), 0.0, learned=False)
    H = max(0, int(math.floor(cut_Hz / freq_Hz + 1e-9)))
    g = learning_g(freq_Hz, tau_body_s)
    w = 2 * math.pi * freq_Hz * np.arange(H + 1) * h
    gain = np.zeros((legs, 2, H + 1), complex)
    ok = np.ones(H + 1, bool)
    rhos = np.zeros((legs, 2, H + 1))
    for leg in range(legs):
        L = des.controllers[leg].L
        ffm = des.ff_models[leg]
        hold = drive_hold(w)
        Ts = [closed_loop_T(A, B, L, ffm.lag_a, ffm.lag_b, w) * hold[:, None, None]
              for A, B in loops[leg]]
        for a in actuators:
            t_air = Ts[0][:, a, a]
            t0 = abs(t_air[0])
            gamma = g / t0
            c = leak_m_per_V(t0)
            lead = np.exp(-1j * np.angle(t_air))
            rho = np.max([np.abs(1 - gamma * lead * (T[:, a, a] + c)) for T in Ts], axis=0)
            rhos[leg, a] = rho
            ok &= rho < 1.0
            # the stride's sums hold N / DECIMATION samples
            gain[leg, a] = (gamma * lead * np.where(np.arange(H + 1) > 0, 2.0, 1.0)
                            * DECIMATION / N)
    # a harmonic that does not converge on every loop is not learned; the ideal Q-filter
    # then ends below it
    keep = int(np.argmin(ok)) if not ok.all() else H + 1
    H = max(0, keep - 1)
    return LearningPlan(H, N, gain[:, :, :H + 1],
                        float(rhos[:, list(actuators), :H + 1].max()) if keep else 1.0)


def leak_m_per_V(t0_m_per_V: float) -> float:
    """c of the learning error e - c du: RESIDUAL of the periodic error left at DC."""
    return RESIDUAL / (1.0 - RESIDUAL) * t0_m_per_V


def dc_gain_m_per_V(des, leg: int) -> np.ndarray:
    """(2,): |T_aa(0)| of each actuator's closed loop."""
    ffm = des.ff_models[leg]
    T = closed_loop_T(des.models[leg].A, des.models[leg].B, des.controllers[leg].L,
                      ffm.lag_a, ffm.lag_b, np.zeros(1))[0]
    return np.abs(np.diag(T))
