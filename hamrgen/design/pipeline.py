"""The offline design pipeline: records -> calibration -> models -> gains -> references -> FF.

Everything the on-board loop needs is computed here from recorded runs (simulated rig
sessions of the robot, or a lab's recordings) and the board's electronics specification
(bias, limits, DAC/ADC scales, loop rate, nominal shunt). The plant's physical parameters
are never read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from hamrgen.design.calibration import ChannelCalibration, calibrate, readings_V
from hamrgen.design.controller import Controller, design_controller
from hamrgen.design.estimator import Estimator, design_estimator
from hamrgen.design.feedforward import (Feedforward, FeedforwardModel,
                                        identify_feedforward_model, periodic_feedforward)
from hamrgen.design.references import GaitSpec, Reference, build_reference
from hamrgen.floatloop import LoopMatrices
from hamrgen.ident.excitation import identification_drive, record_drive
from hamrgen.ident.model import TransmissionModel, identify, process_input
from hamrgen.robot.load import Robot
from hamrgen.trajectory import Trajectory

STRIDE_FREQS_HZ = (10.0, 20.0, 30.0, 40.0, 50.0)


@dataclass(frozen=True)
class DesignOptions:
    """Tunable design choices (defaults: the embedded robot's validated design)."""

    k_p: float = 1e11          # LQR weight on position error, 1/m^2
    k_d: float = 1e3           # LQR weight on velocity error, (s/m)^2
    k_u: float = 1.0           # LQR weight on drive, 1/V^2
    process_noise_scale: float = 1e8  # see docs/design.md: trades drift in air against contact
    innovation_gate_V: float = 30.0   # innovations beyond this skip the update (docs/design.md)
    recovery_process_noise_scale: float = 1.0  # gain after a gated tick: trusts the model
    recovery_s: float = 0.2           # how long after the last gated tick it is used
    ident_seconds: float = 4.0
    seed: int = 1
    gaits: tuple[str, ...] = ("trot", "pronk")
    freqs_Hz: tuple[float, ...] = STRIDE_FREQS_HZ
    s1: float = 60.0
    s2: float = -25.0
    s3: float = 50.0


@dataclass
class Records:
    rest: Trajectory
    ident: Trajectory
    validation: Trajectory


@dataclass
class Design:
    robot: Robot
    options: DesignOptions
    calibration: list[ChannelCalibration]
    models: list[TransmissionModel]
    estimators: list[Estimator]
    controllers: list[Controller]
    ff_models: list[FeedforwardModel]
    references: dict[str, Reference] = field(default_factory=dict)
    feedforward: dict[str, list[Feedforward]] = field(default_factory=dict)

    @property
    def u0_V(self) -> float:
        return 0.5 * self.robot.data["drive"]["bias_V"]

    @cached_property
    def recovery_gains(self) -> np.ndarray:
        """Kalman gains (4, 6, 2) of the recovery filter: the same models and calibration
        with process-noise scale ``recovery_process_noise_scale`` (the DARE again, so
        nothing extra is stored). Used for ``recovery_s`` after the innovation gate closed:
        its error dynamics settle in milliseconds, where the nominal filter's slowest
        error mode takes ~20 s (docs/design.md, section 4). Computed once per design
        (a new options set makes a new Design through ``redesign``)."""
        cal = self.calibration
        return np.stack([design_estimator(m, cal[2 * i], cal[2 * i + 1],
                                          self.options.recovery_process_noise_scale).K
                         for i, m in enumerate(self.models)])

    @property
    def adc_offsets_V(self) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated ADC offsets (V^m, V), each (8,) in channel order."""
        return (np.array([c.offset_vm_V for c in self.calibration]),
                np.array([c.offset_v_V for c in self.calibration]))

    @property
    def recovery_ticks(self) -> int:
        return int(round(self.options.recovery_s * self.robot.loop_hz))

    def loop_matrices(self) -> LoopMatrices:
        d = self.robot.data
        return LoopMatrices.build(
            self.estimators, self.controllers,
            [c.offset_vm_V for c in self.calibration], [c.offset_v_V for c in self.calibration],
            adc_lsb_V=d["adc"]["full_scale_V"] / (2 ** d["adc"]["bits"] - 1),
            dac_lsb_V=d["drive"]["dac_full_scale_V"] / (2 ** d["drive"]["dac_bits"] - 1),
            dac_max=2 ** d["drive"]["dac_bits"] - 1,
            diel_a=[np.exp(-self.robot.period_s / c.tau1_s) for c in self.calibration],
            gate_V=self.options.innovation_gate_V, K_recovery=self.recovery_gains,
            recovery_ticks=self.recovery_ticks)


def simulated_records(robot: Robot, options: DesignOptions) -> Records:
    """Rig sessions on the simulated robot: rest, identification and validation multisines."""
    u0 = 0.5 * robot.data["drive"]["bias_V"]
    n_rest = int(round(0.5 * robot.loop_hz))
    rest = record_drive(robot, np.full((n_rest, 8), u0), seed=options.seed + 100,
                        experiment={"kind": "rest"})
    ident = record_drive(robot, identification_drive(robot, options.ident_seconds, options.seed),
                         seed=options.seed, experiment={"kind": "multisine-identification"})
    val = record_drive(robot, identification_drive(robot, options.ident_seconds / 2, options.seed + 1),
                       seed=options.seed + 1, experiment={"kind": "multisine-validation"})
    return Records(rest, ident, val)


def leg_states(traj: Trajectory, leg_index: int) -> np.ndarray:
    """Truth [q_s, qdot_s, q_l, qdot_l] (T, 4) of one leg."""
    q, qd = traj.truth["q_m"], traj.truth["qdot_m_per_s"]
    i = 2 * leg_index
    return np.c_[q[:, i], qd[:, i], q[:, i + 1], qd[:, i + 1]]


def shunt_ohm(robot: Robot) -> np.ndarray:
    """Nominal shunt resistors of the board (a component value, not a plant parameter)."""
    return np.array([robot.get(f"legs.{c}.shunt_ohm") for c in robot.channel_names])


Progress = Callable[[str], None]


def design(robot: Robot, options: DesignOptions = DesignOptions(), records: Records | None = None,
           progress: Progress | None = None) -> Design:
    """Run the whole offline design (see the module docstring)."""
    say = progress or (lambda s: None)
    d = robot.data
    u0 = 0.5 * d["drive"]["bias_V"]
    h = robot.period_s
    if records is None:
        say("recording rest, identification and validation runs")
        records = simulated_records(robot, options)
    say("calibrating sensors")
    cal = calibrate(records.rest, records.ident, shunt_ohm(robot), u0)
    offsets = (np.array([c.offset_vm_V for c in cal]), np.array([c.offset_v_V for c in cal]))
    _, v_samples = readings_V(records.ident, offsets)
    v = process_input(v_samples)
    cmd = records.ident.dac_counts * float(records.ident.meta["dac_lsb_V"])
    models, ffms = [], []
    for i, leg in enumerate(robot.legs):
        say(f"identifying transmission {leg}")
        x = leg_states(records.ident, i)
        m = identify(leg, v[:, 2 * i:2 * i + 2], x, u0, h)
        # W^p: covariance of the one-step residual in physical coordinates
        w = x[1:] - x[:-1] @ m.A.T - (v[:-1, 2 * i:2 * i + 2] - u0) @ m.B.T
        m = TransmissionModel(leg, m.A, m.B, np.cov(w.T), u0, h)
        models.append(m)
        ffms.append(identify_feedforward_model(m, x, v_samples[:, 2 * i:2 * i + 2],
                                               cmd[:, 2 * i:2 * i + 2]))
    return redesign(Design(robot, options, cal, models, [], [], ffms), options, progress)


def redesign(des: Design, options: DesignOptions, progress: Progress | None = None) -> Design:
    """Gains, references and feed-forward for ``options`` on ``des``'s calibration and
    identified models (no new records: a changed gain does not re-identify)."""
    from dataclasses import replace

    say = progress or (lambda s: None)
    d = des.robot.data["drive"]
    cal = des.calibration
    ests = [design_estimator(m, cal[2 * i], cal[2 * i + 1], options.process_noise_scale)
            for i, m in enumerate(des.models)]
    ctls = [design_controller(m, options.k_p, options.k_d, options.k_u, d["v_min_V"], d["v_max_V"])
            for m in des.models]
    out = replace(des, options=options, estimators=ests, controllers=ctls,
                  references={}, feedforward={})
    for gait in options.gaits:
        for f in options.freqs_Hz:
            spec = GaitSpec(gait, f, options.s1, options.s2, options.s3)
            say(f"reference and feed-forward {spec.key}")
            add_reference(out, spec)
    return out


def add_reference(des: Design, spec: GaitSpec) -> None:
    """Build a reference and its per-leg feed-forward into ``des``."""
    robot = des.robot
    ref = build_reference(robot, spec)
    n = int(round(robot.loop_hz / spec.freq_Hz))
    ph = np.arange(n) / n
    ffs = []
    for i, ffm in enumerate(des.ff_models):
        # reference sampled at the stride's ticks, in the leg's own phase
        x_leg = np.stack([np.interp(ph, np.arange(257) / 256, np.r_[ref.x_ref[i, :, j], ref.x_ref[i, 0, j]])
                          for j in range(4)], axis=1)
        ffs.append(periodic_feedforward(ffm, x_leg, robot.data["drive"]["v_min_V"],
                                        robot.data["drive"]["v_max_V"]))
    des.references[spec.key] = ref
    des.feedforward[spec.key] = ffs


def records_from_files(paths: list[str], robot: Robot) -> Records:
    """Records from a lab's trajectory files (``docs/trajectory-format.md``).

    A file whose DAC commands never change is the rest record (offsets and noise); the
    others need ground truth ``q_m`` and ``qdot_m_per_s``: the first is the identification
    record, the second (if any) the validation record. With a single excited record, its
    last 30 % is held out for validation.
    """
    from hamrgen import trajectory
    from hamrgen.errors import UserError
    from hamrgen.ident.model import MIN_TICKS

    rest, excited = None, []
    for p in paths:
        t = trajectory.load(p)
        if np.ptp(t.dac_counts, axis=0).max() == 0:
            if rest is not None:
                raise UserError(f"{p}: a second rest record (constant drive); give one")
            rest = t
        else:
            t = trajectory.load(p, require_truth=("q_m", "qdot_m_per_s"))
            if t.n_ticks < MIN_TICKS:
                raise UserError(f"{p}: {t.n_ticks} ticks is too short for identification; "
                                f"record at least {MIN_TICKS} ticks")
            excited.append(t)
    if rest is None:
        raise UserError("--data: no rest record (a run with the drive held at u_0) among "
                        f"{', '.join(paths)}; it is needed for offsets and noise")
    if not excited:
        raise UserError("--data: no excited record with ground truth among "
                        f"{', '.join(paths)}")
    d = robot.data
    lsb = {"adc_lsb_V": d["adc"]["full_scale_V"] / (2 ** d["adc"]["bits"] - 1),
           "dac_lsb_V": d["drive"]["dac_full_scale_V"] / (2 ** d["drive"]["dac_bits"] - 1)}
    for p, t in zip(paths, [rest, *excited]):
        if abs(t.loop_hz - robot.loop_hz) > 1e-9 * robot.loop_hz:
            raise UserError(f"--data: a record runs at {t.loop_hz:g} Hz but robot '{robot.name}' "
                            f"ticks at {robot.loop_hz:g} Hz; record at the robot's loop rate")
        for key, value in lsb.items():
            got = t.meta.setdefault(key, value)  # absent: the board's spec
            if abs(got - value) > 1e-9 * value:
                raise UserError(f"--data: meta.{key} = {got:g} V differs from the robot "
                                f"description's {value:g} V; check the robot file")
    if len(excited) == 1:
        t = excited[0]
        cut = int(0.7 * t.n_ticks)
        part = lambda a, b: Trajectory(  # noqa: E731
            t_s=t.t_s[a:b] - t.t_s[a], dac_counts=t.dac_counts[a:b],
            adc_vm_counts=t.adc_vm_counts[a:b], adc_v_counts=t.adc_v_counts[a:b], meta=t.meta,
            truth={k: v[a:b] for k, v in t.truth.items()})
        return Records(rest, part(0, cut), part(cut, t.n_ticks))
    return Records(rest, excited[0], excited[1])
