"""Open-loop sinusoidal drive of a simulated robot (``hamrgen simulate``)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from hamrgen import __version__
from hamrgen.errors import UserError
from hamrgen.model.linearize import frequency_response
from hamrgen.model.params import PARAM_INDEX
from hamrgen.robot.load import Robot
from hamrgen.trajectory import Trajectory

Progress = Callable[[int, int], None]


def drive_amplitudes_V(plant, freq_Hz: float, amplitude_m: float) -> np.ndarray:
    """Per-channel sine amplitude (B, 8) that gives ``amplitude_m`` deflection in the
    linearised plant at ``freq_Hz`` (the rig operator's open-loop setting)."""
    p = plant.params
    p[:, PARAM_INDEX["contact_on"]] = 0.0  # the operator sets the drive up in air
    amp = np.empty(p.shape[0] * 2)
    for i, pi in enumerate(p):
        g = frequency_response(pi, np.array([freq_Hz]))[0]
        amp[2 * i] = amplitude_m / abs(g[0, 0])
        amp[2 * i + 1] = amplitude_m / abs(g[1, 1])
    return amp.reshape(plant.batch, -1)


def open_loop_sine(robot: Robot, freq_Hz: float, amplitude_m: float = 100e-6,
                   seconds: float = 1.0, contact: bool = False, seed: int = 0,
                   lift_phase_deg: float = 90.0, noise: bool = True,
                   progress: Progress | None = None) -> Trajectory:
    """Drive every actuator with ``u_0 + a sin(2 pi f t + phase)`` and record the run.

    The lift actuators lead the swing actuators by ``lift_phase_deg`` so that each leg tip
    traces a loop. ``a`` per actuator comes from the plant's small-signal gain, so the
    nominal deflection amplitude is ``amplitude_m`` (the nonlinear plant will differ).
    """
    from sil.plant import RobotPlant  # the simulator lives in sil/

    nyquist = 0.5 * robot.loop_hz
    if not 0 < freq_Hz < nyquist:
        raise UserError(f"--freq {freq_Hz:g}: must be in (0, {nyquist:g}) Hz (below half the loop rate)")
    if not 0 < amplitude_m <= 250e-6:
        raise UserError(f"--amplitude-um {amplitude_m * 1e6:g}: must be in (0, 250] um "
                        "(hard stops sit near 200 um)")
    if not 0 < seconds <= 3600:
        raise UserError(f"--seconds {seconds:g}: must be in (0, 3600]")
    plant = RobotPlant(robot, contact=contact, seed=seed, noise=noise)
    el = plant.electronics
    amp = drive_amplitudes_V(plant, freq_Hz, amplitude_m)
    u0 = 0.5 * robot.data["drive"]["bias_V"]
    headroom = min(u0 - robot.data["drive"]["v_min_V"], robot.data["drive"]["v_max_V"] - u0)
    if amp.max() > headroom:
        feasible = amplitude_m * headroom / amp.max()
        raise UserError(f"--amplitude-um {amplitude_m * 1e6:g} at {freq_Hz:g} Hz needs "
                        f"{amp.max():.0f} V of drive, more than the {headroom:.0f} V available "
                        f"around u_0; use at most {feasible * 1e6:.0f} um")
    n = max(2, int(round(seconds * robot.loop_hz)))
    t = np.arange(n) / robot.loop_hz
    phase = np.tile([0.0, np.deg2rad(lift_phase_deg)], 4)
    rec = {k: np.empty((n, 8), np.int32) for k in ("dac_counts", "adc_vm_counts", "adc_v_counts")}
    truth = {"q_m": np.empty((n, 8)), "qdot_m_per_s": np.empty((n, 8)),
             "leg_xz_m": np.empty((n, 4, 2)), "foot_m": np.empty((n, 4, 3)),
             "contact_force_N": np.empty((n, 4, 3))}
    sample = plant.reset()
    every = max(1, n // 20)
    for k in range(n):
        v = u0 + amp[0] * np.sin(2 * np.pi * freq_Hz * t[k] + phase)
        dac = el.volts_to_dac(v[None, :])
        tr = plant.truth()
        rec["adc_vm_counts"][k], rec["adc_v_counts"][k] = sample.vm_counts[0], sample.v_counts[0]
        rec["dac_counts"][k] = dac[0]
        for key in truth:
            truth[key][k] = getattr(tr, key)[0]
        sample = plant.step(dac)
        if progress and (k + 1) % every == 0:
            progress(k + 1, n)
    meta = {
        "robot": robot.name, "robot_toml": robot.text, "loop_hz": robot.loop_hz,
        "dac_lsb_V": float(el.dac_lsb_V[0, 0]), "adc_lsb_V": float(el.adc_lsb_V[0, 0]),
        "channels": list(robot.channel_names), "generator": f"hamrgen {__version__}",
        "experiment": {
            "kind": "open_loop_sine", "freq_Hz": freq_Hz, "amplitude_m": amplitude_m,
            "lift_phase_deg": lift_phase_deg, "contact": contact, "seed": seed,
            "noise": noise, "drive_amplitude_V": [float(a) for a in amp[0]],
        },
    }
    return Trajectory(t_s=t, meta=meta, truth=truth, **rec)
