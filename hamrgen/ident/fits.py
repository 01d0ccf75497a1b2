"""How good the identified models are: free-run fits on the validation record and on
sines in air, beside the plant's own linearisation (the best a linear model can be)."""

from __future__ import annotations

import numpy as np

from hamrgen.ident.calibration import readings_V
from hamrgen.ident.identification import Identification
from hamrgen.ident.model import TransmissionModel, fit_percent, process_input
from hamrgen.ident.records import Records, leg_states
from hamrgen.plant.drives import (SETTLE_CYCLES, SINE_AMPLITUDE_M, STRIDE_FREQS_HZ, sine_drive_V,
                                  small_signal_drive_V)
from hamrgen.plant.from_robot import robot_params
from hamrgen.plant.linearize import voltage_input_model
from hamrgen.plant.record import record_drive
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_CHANNELS

STATE_NAMES = ("q_s", "qdot_s", "q_l", "qdot_l")


def identification_report(ident: Identification, records: Records | None, simulate: bool = True,
                          freqs_Hz: tuple[float, ...] = STRIDE_FREQS_HZ) -> dict:
    """Per leg: modes, free-run fit on the validation record and on sines at 10-50 Hz.

    With ``simulate``, the sines run on the simulated robot, and beside each fit of the
    identified model stands the fit of the plant's own linearisation with the same inputs
    (``linearisation_fit_percent``, :func:`hamrgen.plant.linearize.voltage_input_model`,
    which reads the plant's true parameters: a diagnostic, never used by the design):
    where both are low, the linear model class is the limit, not the identification.
    """
    robot = ident.robot
    out: dict = {m.leg: {"modes": [{"freq_Hz": f, "damping": z} for f, z in m.modes()]}
                 for m in ident.models}
    if records is not None:
        for leg, fits in record_fits(ident, records.validation, ident.models).items():
            out[leg]["validation_fit_percent"] = dict(zip(STATE_NAMES, fits.tolist()))
    if simulate:
        models = {"sine_fit_percent": list(ident.models),
                  "linearisation_fit_percent": linearised_models(ident, robot)}
        for f in freqs_Hz:
            for name, per_leg in sine_fits(ident, robot, f, SINE_AMPLITUDE_M, models).items():
                for leg, fits in per_leg.items():
                    out[leg].setdefault(name, {})[f"{f:g}"] = dict(zip(STATE_NAMES, fits.tolist()))
    return out


def linearised_models(ident: Identification, robot: Robot) -> list[TransmissionModel]:
    """The simulated ``robot``'s own V-input linearisation per transmission, as models
    (:func:`hamrgen.plant.linearize.voltage_input_model`; reads the plant's parameters)."""
    p = robot_params(robot)
    h = robot.period_s
    return [TransmissionModel(m.leg, *voltage_input_model(p[i], h), W=np.zeros((4, 4)),
                              u0_V=ident.board.u0_V, h_s=h) for i, m in enumerate(ident.models)]


def sine_fits(ident: Identification, robot: Robot, freq_Hz: float, amplitude_m: float,
              models: dict[str, list[TransmissionModel]], seed: int = 21,
              noise: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """Free-run fit (percent, per state) of each model set on one sine record in air.

    The simulated ``robot`` is driven on both actuators of every leg (lift leading by
    90 deg) with the amplitude that gives ``amplitude_m`` in its linearisation at rest;
    the models run on the record's calibrated actuator voltages from the true initial
    state; the first SETTLE_CYCLES are left out. Returns {name: {leg: fits (4,)}}.
    """
    amp = small_signal_drive_V(robot_params(robot), freq_Hz, amplitude_m).reshape(N_CHANNELS)
    n = int(round((SETTLE_CYCLES + 10) / freq_Hz * robot.loop_hz))
    t = np.arange(n) / robot.loop_hz
    drive = sine_drive_V(ident.board.u0_V, amp, freq_Hz, t)
    tr = record_drive(robot, drive, seed=seed, noise=noise)
    start = int(round(SETTLE_CYCLES / freq_Hz * robot.loop_hz))
    return {name: record_fits(ident, tr, per_leg, start) for name, per_leg in models.items()}


def record_fits(ident: Identification, traj, models: list[TransmissionModel],
                start: int = 0) -> dict[str, np.ndarray]:
    """Free-run fit (percent, per state) of one model per leg on a recorded run with truth:
    each model runs on the run's calibrated actuator voltages from the true initial state,
    scored from tick ``start`` on. Returns {leg: fits (4,)}."""
    _, v = readings_V(traj, ident.adc_offsets_V)
    out = {}
    for i, m in enumerate(models):
        x = leg_states(traj, i)
        xh = m.free_run(process_input(v[:, 2 * i:2 * i + 2]), x[0])
        out[m.leg] = fit_percent(x[start:], xh[start:])
    return out


def sensing_limit(ident: Identification, freqs_Hz: tuple[float, ...],
                  amplitude_m: float = SINE_AMPLITUDE_M) -> dict:
    """How much signal the concomitant sensing has to work with, worst channel.

    The estimator sees a deflection through its increment per tick, which moves V^m by
    ``dq / g1``; at the slowest stride frequency a sine of ``amplitude_m`` gives at most
    ``2 pi f A h / g1`` volts per tick. Against it stand the ADC's LSB and the measurement
    noise of one tick as the estimator weighs it (V^m, and V through the sensor law's
    weights d: ``N^H (1 + d_2^2) + N^D (d_0^2 + d_1^2)``, each at least LSB^2 / 12).
    """
    f = min(freqs_Hz)
    h = ident.robot.period_s
    lsb = ident.board.adc_lsb_V
    rows = []
    for name, c in zip(ident.robot.channel_names, ident.calibration):
        d0, d1, d2 = -c.g3 / c.g1, (c.g1 + c.g2 + c.g3) / c.g1, -c.g2 / c.g1
        noise = float(np.sqrt(c.noise_var_vm_V2 * (1 + d2 ** 2) + c.noise_var_v_V2 * (d0 ** 2 + d1 ** 2)))
        signal = 2 * np.pi * f * amplitude_m * h / c.g1
        rows.append((signal / noise, name, signal, noise))
    snr, name, signal, noise = min(rows)
    return {"name": f"sensing signal / noise per tick ({f:g} Hz, {name})", "value": float(snr),
            "unit": "-", "channel": name, "freq_Hz": f,
            "motional_signal_V_per_tick": float(signal), "measurement_noise_V": noise,
            "adc_lsb_V": lsb, "signal_to_noise": float(snr),
            "text": (f"concomitant sensing at {f:g} Hz ({name}): the motional signal is "
                     f"{signal:.3g} V per tick against {noise:.3g} V of measurement noise per "
                     f"tick (ADC LSB {lsb:.3g} V): signal / noise {snr:.1f}")}
