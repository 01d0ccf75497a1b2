"""Open-loop drives of transmissions (voltage level) and the experimental protocol's constants."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from hamrgen.plant.linearize import frequency_response
from hamrgen.plant.params import PARAM_INDEX, STATE_INDEX
from hamrgen.plant.rig import TransmissionPlant
from hamrgen.robot.shape import N_LEGS

#: The paper's experimental protocol: stride frequencies, the sine amplitude of the
#: estimator experiments, and the cycles left to settle and then measured.
STRIDE_FREQS_HZ = (10.0, 20.0, 30.0, 40.0, 50.0)
SINE_AMPLITUDE_M = 150e-6
SETTLE_CYCLES = 5
MEASURE_CYCLES = 15


def fundamental(signal: np.ndarray, t_s: np.ndarray, freq_Hz: float) -> np.ndarray:
    """Complex amplitude of the ``freq_Hz`` component of ``signal`` (time on axis 0) over
    a window holding whole periods."""
    ph = np.exp(-2j * np.pi * freq_Hz * t_s)
    return 2.0 * np.tensordot(ph, signal, axes=(0, 0)) / len(t_s)


def sine_drive_V(u0_V: float, amp_V: np.ndarray, freq_Hz: float, t_s: np.ndarray,
                 lift_phase_deg: float = 90.0) -> np.ndarray:
    """The operator's sine drive ``u_0 + a sin(2 pi f t + phase)`` (T, 8): every actuator at
    ``freq_Hz``, the lift actuators leading the swing actuators by ``lift_phase_deg`` so
    that each leg tip traces a loop. ``amp_V`` (8,) or broadcastable to (T, 8)."""
    phase = np.tile([0.0, np.deg2rad(lift_phase_deg)], N_LEGS)
    return u0_V + amp_V * np.sin(2 * np.pi * freq_Hz * np.asarray(t_s)[:, None] + phase)


def small_signal_drive_V(params: np.ndarray, freq_Hz: float, amplitude_m: float) -> np.ndarray:
    """Per-transmission sine amplitudes (N, 2) giving ``amplitude_m`` in the in-air
    linearisation at rest."""
    out = np.empty((params.shape[0], 2))
    for i, p in enumerate(params):
        p = p.copy()
        p[PARAM_INDEX["contact_on"]] = 0.0
        g = frequency_response(p, np.array([freq_Hz]))[0]
        out[i] = amplitude_m / abs(g[0, 0]), amplitude_m / abs(g[1, 1])
    return out


def sine_gains(params: np.ndarray, period_s: float, substeps: int, freq_Hz: float,
               v_amp_V: np.ndarray, lift_phase_deg: float = 90.0, settle_cycles: int = 6,
               cycles: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state first-harmonic gain of each actuator under simultaneous sine drive.

    Both actuators of each transmission are driven at once, ``u_0 + a sin(wt + phase)``.
    Returns (gain_m_per_V (N, 2), amplitude_m (N, 2)) of the deflection's fundamental,
    measured over ``cycles`` whole periods after ``settle_cycles``.
    """
    plant = TransmissionPlant(params, period_s, substeps)
    u0 = 0.5 * plant.params[:, [PARAM_INDEX["bias_V"]] * 2]
    phase = np.array([0.0, np.deg2rad(lift_phase_deg)])
    n_settle = int(round(settle_cycles / freq_Hz / period_s))
    n_meas = int(round(cycles / freq_Hz / period_s))
    t = np.arange(n_settle + n_meas) * period_s
    q = np.empty((n_meas, plant.n, 2))
    for k, tk in enumerate(t):
        x = plant.step(u0 + v_amp_V * np.sin(2 * np.pi * freq_Hz * tk + phase))
        if k >= n_settle:
            q[k - n_settle] = x[:, [0, 2]]
    # x after step k is the state at t_{k+1}
    amp = np.abs(fundamental(q, t[n_settle:] + period_s, freq_Hz))
    return amp / v_amp_V, amp


def voltage_frequency_response(params: np.ndarray, period_s: float, substeps: int,
                               periods_ticks: Sequence[int], amp_V: float = 3.0,
                               settle_cycles: int = 6, cycles: int = 4) -> np.ndarray:
    """Measured response of the nonlinear plant from actuator voltage V to deflection q.

    For every transmission (N rows of ``params``) and every input j, drives j with
    ``u_0 + amp_V sin`` at ``f = 1 / (P h)`` for each P in ``periods_ticks`` (the other
    amplifier held at u_0) and divides the fundamentals: H[n, f, i, j] = Q_i / V_j, V_j the
    voltage across actuator j (what the identified model takes as input). Shape (N, F, 2, 2).
    """
    n_tx = params.shape[0]
    periods = np.asarray(periods_ticks, int)
    rows = [(t, fi, j) for t in range(n_tx) for fi in range(len(periods)) for j in range(2)]
    p = np.stack([params[t] for t, _, _ in rows])
    plant = TransmissionPlant(p, period_s, substeps)
    u0 = 0.5 * p[:, PARAM_INDEX["bias_V"]]
    n_per = np.array([periods[fi] for _, fi, _ in rows])
    jj = np.array([j for _, _, j in rows])
    total = int(periods.max() * (settle_cycles + cycles))
    k_all = np.arange(total)
    q = np.zeros((total, len(rows), 2))
    v = np.zeros((total, len(rows)))
    for k in k_all:
        drive = np.repeat(u0[:, None], 2, axis=1)
        drive[np.arange(len(rows)), jj] += amp_V * np.sin(2 * np.pi * k / n_per)
        x = plant.step(drive)
        q[k] = x[:, [STATE_INDEX["q_swing_m"], STATE_INDEX["q_lift_m"]]]
        v[k] = x[np.arange(len(rows)), np.where(jj == 0, STATE_INDEX["v_swing_V"], STATE_INDEX["v_lift_V"])]
    out = np.empty((n_tx, len(periods), 2, 2), complex)
    for r, (t, fi, j) in enumerate(rows):
        m = periods[fi] * cycles
        sel = slice(total - m, total)
        f = 1.0 / (periods[fi] * period_s)
        tt = (k_all[sel] + 1) * period_s   # x after step k is the state at t_{k+1}
        qf = fundamental(q[sel, r], tt, f)
        vf = fundamental(v[sel, r], tt, f)
        out[t, fi, :, j] = qf / vf
    return out
