"""One whole-robot run with the generated firmware in charge: `hamrgen run`.

:func:`run` is a pure function of (plant robot, design, :class:`RunSpec`): the same
inputs give the same trajectory and metrics, so a sweep (the paper's 400 trials) can call
it from any worker. It

1. takes the firmware for the run's gait, frequency and shape: the design's own core when
   the design holds that reference (the firmware `hamrgen build` ships), otherwise a
   core generated for that one reference (its feed-forward optimised here). The design's
   own core is the ``firmware/`` folder beside its design file (``hamrgen build``'s
   build/<robot>/) when that folder's manifest says the current generator made it from this
   design; otherwise generated folders and their host libraries are cached by design and
   generator hash under the hamrgen cache;
2. steps the compiled core against :class:`~hamrgen.plant.whole_robot.WholeRobotPlant`
   over the 8-channel ADC/DAC interface (raw counts in, DAC counts out), the robot
   starting at rest, standing;
3. replays the very ADC counts the firmware read through the Python twin and compares
   every DAC count and telemetry record tick by tick (bit-exact or the run fails);
4. computes the paper's metrics over the last whole strides (:mod:`hamrgen.whole.locomotion`),
   leg-tip E_est (the estimate mapped through the design's kinematics) and E_cont.

Modes: ``closed-loop`` (the firmware tracks the reference); ``open-loop coupled`` /
``open-loop decoupled`` (the paper's sinusoid baselines: the firmware only estimates,
the drive is a sinusoid per actuator at the stride frequency whose RMS about u_0 matches
the closed-loop run of the same spec: the mean over all 8 actuators, or over the 4 swing
and 4 lift actuators apart); ``estimator`` (gait ``sine``: the paper's full-robot estimator
experiment, a sine drive with L = 0, the estimate judged).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.codegen.render import Core, build_core
# the firmware store moved to sil/store.py; its names stay importable from here
from hamrgen.sil.store import build_folder_firmware, firmware
from hamrgen.design.pipeline import Design, add_reference
from hamrgen.design.references import GaitSpec, Kinematics, PHASE_OFFSETS
from hamrgen.errors import UserError
from hamrgen.plant.drives import SINE_AMPLITUDE_M, sine_drive_V, small_signal_drive_V
from hamrgen.plant.factory import make_plant
from hamrgen.plant.tipping import floor_normal, support, tipped_over
from hamrgen.plant.whole_robot import UnstableError, WholeRobotPlant, ledger
from hamrgen.robot.load import Robot
from hamrgen.sil.host import HostCore, parse_telemetry
from hamrgen.whole.locomotion import kinematic_step_length_m, locomotion, window_cycle_metric
from hamrgen.sil.validation import Scales, dac_range
from hamrgen.whole.lockstep import HARD_STOP_S, WholeLockstep
from hamrgen.sil.twin_check import SEGMENT_TICKS, twin_check  # noqa: F401  (re-exported)
from hamrgen.robot.shape import N_CHANNELS, N_LEGS

MODES = ("closed-loop", "open-loop coupled", "open-loop decoupled", "estimator")
#: strides measured (the paper's N-cycle means use 15)
MEASURE_STRIDES = 15
#: time the body is given to settle into the gait before the measurement, at least
SETTLE_S = 0.2
SETTLE_MIN_STRIDES = 3
#: a transmission held past its hard stop longer than this stops the run (issue 13)
HARD_STOP_LIMIT_S = HARD_STOP_S
#: the paper's hardware ranges (200 trials per gait)
PAPER_RANGES = {"trot": {"v_mm_per_s": (43, 278), "sigma": (0.25, 0.91), "epsilon": (0.08, 0.30),
                         "cot": (3.33, 13.14)},
                "pronk": {"v_mm_per_s": (-176, 236), "sigma": (0.01, 0.76),
                          "epsilon": (0.02, 0.24), "cot": (4.21, 64.84)}}

Progress = Callable[[str], None]


class RunError(UserError):
    """A run that cannot be made as asked (exit 2)."""


@dataclass(frozen=True)
class RunSpec:
    """What to run. ``s1``/``s2``/``s3`` None: the design's reference-set shape."""

    gait: str                       # trot, pronk, or sine (the estimator experiment)
    freq_Hz: float
    s1: float | None = None
    s2: float | None = None
    s3: float | None = None
    open_loop: str | None = None    # None, "coupled" or "decoupled"
    seconds: float | None = None    # None: settle + MEASURE_STRIDES strides
    seed: int = 0

    @property
    def mode(self) -> str:
        if self.gait == "sine":
            return "estimator"
        return "closed-loop" if self.open_loop is None else f"open-loop {self.open_loop}"

    def gait_spec(self, des: Design) -> GaitSpec:
        rs = des.reference_set
        return GaitSpec(self.gait, float(self.freq_Hz), rs.s1 if self.s1 is None else self.s1,
                        rs.s2 if self.s2 is None else self.s2, rs.s3 if self.s3 is None else self.s3)

    def settle_strides(self) -> int:
        return max(SETTLE_MIN_STRIDES, int(math.ceil(SETTLE_S * self.freq_Hz)))

    def ticks(self, loop_hz: float) -> int:
        if self.seconds is not None:
            return int(round(self.seconds * loop_hz))
        return int(math.ceil((self.settle_strides() + MEASURE_STRIDES) / self.freq_Hz * loop_hz)) + 1

    def check(self, loop_hz: float) -> "RunSpec":
        if self.gait not in ("trot", "pronk", "sine"):
            raise RunError(f"--gait {self.gait}: choose trot, pronk (or sine, the estimator "
                           "experiment)")
        if not (0 < self.freq_Hz <= 100):
            raise RunError(f"--freq {self.freq_Hz:g}: the stride frequency must be in (0, 100] Hz")
        if self.open_loop not in (None, "coupled", "decoupled"):
            raise RunError(f"--open-loop {self.open_loop}: choose coupled or decoupled")
        if self.gait == "sine" and self.open_loop is not None:
            raise RunError("--open-loop: the sine (estimator) run is open loop already")
        if self.gait == "trot" and self.s3 is not None:
            raise RunError("--s3 is the pronk's leg adduction period; the trot takes --s2")
        if self.gait == "pronk" and self.s2 is not None:
            raise RunError("--s2 is the trot's maximum leg adduction; the pronk takes --s3")
        if self.seed < 0:
            raise RunError(f"--seed {self.seed}: must be >= 0")
        if self.seconds is not None:
            # the run's ticks must hold the settling strides and one whole stride after
            # them, counted as :func:`run` counts them (its first tick is t = 0)
            need_ticks = (self.settle_strides() + 1) * loop_hz / self.freq_Hz + 1
            if self.ticks(loop_hz) < need_ticks:
                least = math.ceil(need_ticks) / loop_hz
                raise RunError(f"--seconds {self.seconds:g}: too short to settle ({self.settle_strides()} "
                               f"strides) and measure one stride at {self.freq_Hz:g} Hz; give at "
                               f"least {least:.4f} s")
        return self


@dataclass(frozen=True)
class RunResult:
    spec: RunSpec
    trajectory: dict = field(repr=False)      # arrays, docs/trajectory-format.md
    metrics: dict                             # RUN.json
    seconds: float                            # wall time
    stream: tuple | None = field(default=None, repr=False, compare=False)  # (core, stream)
                                              # left for a batched twin_check

    @property
    def bit_exact(self) -> bool:
        return self.metrics["bit_exact"]


# -- firmware ---------------------------------------------------------------------------------
def _design_for(des: Design, spec: GaitSpec | None, say: Progress) -> Design:
    """``des`` itself when it holds ``spec`` in its own shape (or no reference is needed),
    else a copy holding only ``spec``'s reference (feed-forward optimised here)."""
    if spec is None:
        return des
    rs = des.reference_set
    same_shape = (spec.s1, spec.s2, spec.s3) == (rs.s1, rs.s2, rs.s3)
    if same_shape and spec.key in des.references:
        return des
    say(f"run: reference and feed-forward {spec.key} (S1 {spec.s1:g}, S2 {spec.s2:g}, "
        f"S3 {spec.s3:g}) for this run's firmware")
    out = dataclasses.replace(des, references={}, feedforward={})
    add_reference(out, spec)
    return out


# -- drives -----------------------------------------------------------------------------------
def _first(x) -> float:
    return float(np.ravel(x)[0])


def _dac_counts(plant: WholeRobotPlant, u_V: np.ndarray) -> np.ndarray:
    e = plant.electronics
    u = np.clip(u_V, _first(e.v_min_V), _first(e.v_max_V))
    return np.clip(np.floor(u / _first(e.dac_lsb_V) + 0.5), 0, _first(e.dac_max)).astype(np.int32)


def estimator_drive(plant: WholeRobotPlant, freq_Hz: float, n: int, u0_V: float) -> np.ndarray:
    """The paper's full-robot estimator experiment: every actuator a sine at ``freq_Hz``
    (lift leading by 90 deg) of the in-air small-signal amplitude of the rig experiments,
    L = 0 (the firmware only estimates). DAC override (n, 8)."""
    t = np.arange(n) * plant.period_s
    amp = small_signal_drive_V(plant.params, freq_Hz, SINE_AMPLITUDE_M).reshape(N_CHANNELS)
    return _dac_counts(plant, sine_drive_V(u0_V, amp, freq_Hz, t))


def matched_sinusoids(closed: dict, gait: str, freq_Hz: float, how: str, n: int, period_s: float,
                      u0_V: float, dac_lsb_V: float, lift_phase_deg: float | None = None
                      ) -> tuple[np.ndarray, dict]:
    """The paper's open-loop baselines from a closed-loop run's drive: sinusoids at the
    stride frequency whose RMS about u_0 equals the closed-loop run's over its
    measurement window, averaged over all 8 actuators (``coupled``) or over swing and
    lift apart (``decoupled``). Each leg keeps the gait's phase offset (leg i runs at stride
    phase f t + offset_i, as the reference tables and the firmware's sequencer read it);
    the lift's phase relative to the swing is the closed-loop drive's (circular mean over
    legs of the fundamentals' phase difference), or ``lift_phase_deg`` when given (the
    timing experiment, docs/sil.md). Returns the drive volts (n, 8) and its record."""
    a, b = closed["window"]
    u = closed["dac_counts"][a:b].astype(float) * dac_lsb_V - u0_V
    t = closed["t_s"][a:b]
    rms = np.sqrt(np.mean(u * u, axis=0))                       # (8,)
    z = np.exp(-2j * np.pi * freq_Hz * t) @ u                    # fundamentals (8,)
    dphi = np.angle(np.sum(z[1::2] / z[0::2] / np.abs(z[1::2] / z[0::2])))
    if lift_phase_deg is not None:
        dphi = math.radians(lift_phase_deg)
    if how == "coupled":
        amp = np.full(N_CHANNELS, rms.mean())
    else:
        amp = np.empty(N_CHANNELS)
        amp[0::2], amp[1::2] = rms[0::2].mean(), rms[1::2].mean()
    amp = amp * math.sqrt(2.0)
    offsets = np.repeat(PHASE_OFFSETS[gait], 2)
    # the swing's own phase at leg offset 0 follows the closed-loop FL swing fundamental
    # (t is absolute time, so the fundamental's angle is the phase of cos(2 pi f t + phi));
    # a leg offset leads: cos(2 pi (f t + offset)) (the sign is moot for trot's 0 / 0.5)
    phi_s = float(np.angle(z[0]))
    ph = np.where(np.arange(N_CHANNELS) % 2 == 0, 0.0, dphi) + phi_s + 2 * np.pi * offsets
    tt = np.arange(n) * period_s
    volts = u0_V + amp * np.cos(2 * np.pi * freq_Hz * tt[:, None] + ph)
    rec = {"rms_V": [round(float(x), 3) for x in rms], "amplitude_V": [round(float(x), 3) for x in amp],
           "lift_phase_vs_swing_deg": round(math.degrees(dphi), 1), "how": how,
           "lift_phase_from": "closed-loop drive" if lift_phase_deg is None else "given"}
    return volts, rec


# -- the run ----------------------------------------------------------------------------------
def hard_stop_hold(q_m: np.ndarray, stops_m: np.ndarray, period_s: float) -> dict | None:
    """The longest time any actuator stays past its hard stop: {channel, start_s, held_s},
    None when none goes past."""
    past = np.abs(q_m) > stops_m
    if not past.any():
        return None
    best = (0, 0, 0)   # ticks held, channel, start tick
    for c in np.flatnonzero(past.any(axis=0)):
        x = np.r_[0, past[:, c].astype(np.int8), 0]
        starts = np.flatnonzero(np.diff(x) == 1)
        ends = np.flatnonzero(np.diff(x) == -1)
        i = int(np.argmax(ends - starts))
        if ends[i] - starts[i] > best[0]:
            best = (int(ends[i] - starts[i]), int(c), int(starts[i]))
    return {"channel": int(best[1]), "start_s": best[2] * period_s, "held_s": best[0] * period_s,
            "ticks_past": int(past.sum())}


def _leg_tip_estimate(des: Design, q_hat_m: np.ndarray) -> np.ndarray:
    """(T, N_CHANNELS) estimated deflections -> (T, N_LEGS, 2) leg tip through the design's
    kinematics."""
    out = np.empty((len(q_hat_m), N_LEGS, 2))
    for i, leg in enumerate(des.robot.legs):
        out[:, i] = Kinematics(des.robot, leg).forward_many(q_hat_m[:, 2 * i:2 * i + 2])
    return out


def run(des: Design, spec: RunSpec, robot: Robot | None = None, closed: dict | None = None,
        fw: tuple[Core, Path] | None = None, cache: Path | None = None,
        allow_hard_stop: bool = False, check_twin: bool = True,
        progress: Progress | None = None, design_file: Path | None = None,
        lift_phase_deg: float | None = None) -> RunResult:
    """One whole-robot run of ``spec`` with ``des``'s firmware on ``robot`` (default: the
    design's robot; another description is a robot the design was not made for).
    ``closed``: for an open-loop baseline, the trajectory of the closed-loop run to match
    (default: made here, same spec and seed). ``fw``: the design's own compiled core
    (core, host library), used whenever the run needs no other reference; without it,
    ``design_file`` (the file ``des`` was read from) offers the firmware folder beside it
    (:func:`build_folder_firmware`) before the cache.
    ``allow_hard_stop``: record an actuator held on its hard stop (``metrics["hard_stop"]``)
    instead of stopping the run with UnstableError. ``check_twin`` False leaves the twin
    check to the caller (``result.stream`` for :func:`twin_check`, batched over runs).
    ``lift_phase_deg``: open loop only, the sinusoids' lift phase against the swing
    (default: the closed-loop drive's; :func:`matched_sinusoids`)."""
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    robot = robot or des.robot
    spec = spec.check(robot.loop_hz)
    if lift_phase_deg is not None and spec.open_loop is None:
        raise RunError("lift_phase_deg: only an open-loop (coupled or decoupled) run takes a "
                       "lift phase; set RunSpec.open_loop or drop it")
    if "body" not in robot.data:
        raise RunError(f"robot {robot.name}: no [body] table; the whole-robot run needs the body "
                       "and legs (docs/robot-format.md, [body])")
    gspec = spec.gait_spec(des) if spec.gait != "sine" else None
    if gspec is not None:
        gspec = gspec.validated()
    fw_des = _design_for(des, gspec, say)
    if fw is not None and fw_des is des:
        core, lib = fw
    else:
        core = build_core(fw_des)   # once, for the build folder's check and the cache
        found = (build_folder_firmware(design_file, des, say, core)
                 if fw_des is des and design_file is not None else None)
        core, lib = found or firmware(fw_des, cache, say, core)
    n = spec.ticks(robot.loop_hz)
    plant = make_plant(robot, "whole", seed=spec.seed)
    energy0 = plant.energy()
    host = HostCore(lib, 1)
    command = None
    override = None
    extra: dict = {}
    if spec.mode == "estimator":
        override = estimator_drive(plant, spec.freq_Hz, n, des.u0_V)
    else:
        keys = [r["key"] for r in core.refs]
        ref = keys.index(gspec.key)
        if spec.open_loop is None:
            command = (ref, True)
        else:
            if closed is None:
                say(f"run: the closed-loop run the {spec.open_loop} sinusoids are matched to")
                own = (core, lib) if fw_des is des else fw   # the firmware just found
                closed = run(des, dataclasses.replace(spec, open_loop=None), robot, fw=own,
                             cache=cache, allow_hard_stop=allow_hard_stop, progress=say).trajectory
            volts, extra["matched"] = matched_sinusoids(
                closed, spec.gait, spec.freq_Hz, spec.open_loop, n, plant.period_s, des.u0_V,
                _first(plant.electronics.dac_lsb_V), lift_phase_deg)
            override = _dac_counts(plant, volts)
    if command is not None:
        host.command(*command)
    say(f"run: {spec.mode} {spec.gait} {spec.freq_Hz:g} Hz, {n} ticks ({n * plant.period_s:.2f} s) "
        "of the whole robot with the firmware in the loop")
    # the loop stops at a hard-stop hold as it happens; recorded instead, it runs through
    try:
        seg = WholeLockstep(plant, host, hard_stop_s=None if allow_hard_stop else HARD_STOP_LIMIT_S
                            ).run(n, dac_override=override)
    except UnstableError as exc:
        if "hard stop" not in str(exc):
            raise
        raise UnstableError(f"{exc}; --allow-hard-stop records the hold in RUN.json instead of "
                            "stopping") from None
    stop = hard_stop_hold(seg.q_m, plant.hard_stop_m, plant.period_s)
    # the lifts' own longest hold (a swing's can be the run's longest and hide it)
    lift_stop = hard_stop_hold(seg.q_m[:, 1::2], np.asarray(plant.hard_stop_m)[1::2], plant.period_s)
    energy = {k: float(f"{v:.6g}") for k, v in ledger(energy0, plant.energy()).items()}
    stream = (seg.vm_counts, seg.v_counts, seg.fw_dac, seg.telemetry, command)
    if check_twin:
        say("run: twin check of every tick")
        mismatched, first = twin_check(core, [stream], lib)[0]
    else:
        mismatched, first = None, None
    tel = parse_telemetry(seg.telemetry)
    scales = Scales.of(core)
    q_hat = scales.q_hat(tel["x_hat"])
    q_ref = scales.q_ref(tel["x_ref"])
    t_s = np.arange(n) * plant.period_s
    traj = {
        "t_s": t_s, "body_pos_m": seg.body_pos_m, "body_quat": seg.body_quat,
        "body_vel_m_per_s": seg.body_vel_m_per_s, "body_omega_rad_per_s": seg.body_omega_rad_per_s,
        "feet_world_m": seg.feet_world_m, "feet_vel_world_m_per_s": seg.feet_vel_world_m_per_s,
        "contact_force_world_N": seg.contact_force_world_N, "in_contact": seg.in_contact,
        "q_m": seg.q_m, "q_hat_m": q_hat, "q_ref_m": q_ref, "leg_xz_m": seg.leg_xz_m,
        "leg_xz_hat_m": _leg_tip_estimate(des, q_hat), "vm_counts": seg.vm_counts,
        "v_counts": seg.v_counts, "dac_counts": seg.dac, "fw_dac_counts": seg.fw_dac,
        "i_m_A": seg.i_m_A, "vm_V": seg.vm_V, "qpos": seg.qpos,
        "mjcf": plant.xml, "gait": spec.gait, "freq_Hz": float(spec.freq_Hz), "mode": spec.mode,
    }
    settle = spec.settle_strides()
    period_ticks = robot.loop_hz / spec.freq_Hz
    strides = int(math.floor((n - 1) / period_ticks)) - settle
    a = int(round(settle * period_ticks))
    b = min(n, int(round((settle + strides) * period_ticks)) + 1)
    traj["window"] = np.array([a, b])
    lo, hi = dac_range(core)
    metrics = _metrics(des, robot, spec, gspec, traj, plant, (a, b), strides)
    metrics.update({
        "bit_exact": None if mismatched is None else mismatched == 0,
        "mismatched_ticks": mismatched, "first_mismatch": first,
        "dac_in_range": bool(np.all((seg.fw_dac >= lo) & (seg.fw_dac <= hi))),
        # ticks where the innovation gate held any transmission (as the SIL counts them)
        "gated_ticks": int((tel["gate_open"] == 0).any(axis=1).sum()),
        "ticks": int(n), "hard_stop": None if stop is None else {
            **stop, "channel": f"{robot.legs[stop['channel'] // 2]}."
                               f"{('swing', 'lift')[stop['channel'] % 2]}",
            "over_limit": stop["held_s"] > HARD_STOP_LIMIT_S + 1e-12},
        "hard_stop_lift_s": 0.0 if lift_stop is None else float(lift_stop["held_s"]),
        "energy_ledger": energy,
        "firmware": {"design_sha256": core.design_hash, "references": len(core.refs),
                     "integral_action": bool(fw_des.controllers[0].integral),
                     "integrated": [("swing", "lift")[a] for a in fw_des.controllers[0].integrated],
                     "own_reference": fw_des is not des, "path": str(lib.parent)},
        **extra})
    return RunResult(spec, traj, metrics, time.perf_counter() - t_start,
                     None if check_twin else (core, stream))


def by_actuator(e: np.ndarray) -> dict:
    """The paper's statistic of a per-channel metric (8,), ordered leg by leg (swing, lift):
    its mean over the four transmissions, swing and lift apart (the paper's Fig. 7 plots
    this mean, with the spread, per actuator kind). The judged figure stays the worst
    channel (``E_cont_max``): a mean hides the one leg that carries the load."""
    e = np.asarray(e, float).reshape(-1, 2)
    return {"swing": round(float(e[:, 0].mean()), 2), "lift": round(float(e[:, 1].mean()), 2)}


def _metrics(des, robot, spec: RunSpec, gspec, traj, plant, window, strides) -> dict:
    a, b = window
    t_s, f = traj["t_s"], spec.freq_Hz
    first_s = float(t_s[a])
    cycles = min(strides, MEASURE_STRIDES) if spec.seconds is None else strides
    body = robot.data["body"]
    mass = float(plant.model.body_mass.sum())
    step = kinematic_step_length_m(robot)
    loco = locomotion(t_s, traj["body_pos_m"], traj["body_quat"], traj["feet_vel_world_m_per_s"],
                      traj["i_m_A"], traj["vm_V"], spec.gait, f, step, mass,
                      float(body["chassis_size_m"][0]), window)
    legs = robot.legs
    tip = traj["leg_xz_m"].reshape(len(t_s), 2 * N_LEGS)
    tip_hat = traj["leg_xz_hat_m"].reshape(len(t_s), 2 * N_LEGS)
    e_tip = window_cycle_metric(tip_hat, tip, tip, t_s, f, first_s, cycles)
    e_q = window_cycle_metric(traj["q_hat_m"], traj["q_m"], traj["q_m"], t_s, f, first_s, cycles)
    per = lambda v, names: {f"{leg}.{c}": round(float(v[2 * i + j]), 2)  # noqa: E731
                            for i, leg in enumerate(legs) for j, c in enumerate(names)}
    out = {
        "spec": dataclasses.asdict(spec), "mode": spec.mode,
        "shape": None if gspec is None else {"s1": gspec.s1, "s2": gspec.s2, "s3": gspec.s3},
        "robot": robot.name, "design_robot": des.robot.name,
        "window_s": [round(first_s, 4), round(float(t_s[b - 1]), 4)], "strides_measured": cycles,
        "mass_kg": mass, "locomotion": loco.document(),
        "E_est_leg_tip": per(e_tip, ("x", "z")), "E_est_leg_tip_max": round(float(e_tip.max()), 2),
        "E_est": per(e_q, ("swing", "lift")), "E_est_max": round(float(e_q.max()), 2),
        # a robot on its chassis measures nothing of its gait: the first tip-over, or None
        "tipped_over": tipped_over(support(robot), t_s, traj["body_quat"], floor_normal(robot)),
    }
    if spec.mode == "closed-loop":
        e_c = window_cycle_metric(traj["q_hat_m"], traj["q_ref_m"], traj["q_ref_m"], t_s, f, first_s, cycles)
        e_t = window_cycle_metric(traj["q_m"], traj["q_ref_m"], traj["q_ref_m"], t_s, f, first_s, cycles)
        out.update({"E_cont": per(e_c, ("swing", "lift")), "E_cont_max": round(float(e_c.max()), 2),
                    "E_cont_by_actuator": by_actuator(e_c),
                    "E_track": per(e_t, ("swing", "lift")), "E_track_max": round(float(e_t.max()), 2)})
    if spec.gait in PAPER_RANGES:
        out["paper_ranges"] = PAPER_RANGES[spec.gait]
    return out


__all__ = ["RunSpec", "RunResult", "RunError", "run", "firmware", "build_folder_firmware",
           "matched_sinusoids", "hard_stop_hold", "by_actuator",
           "twin_check",
           "estimator_drive", "MODES", "PAPER_RANGES"]
