"""The paper's validation experiments, closed through the firmware interface.

* Estimator validation: feedback off (L = 0), sinusoidal drive of every actuator at the
  stride frequency (lift leading by 90 deg), in air and with ground contact.
* Controller validation: trot and pronk references with feed-forward and LQR feedback, in
  air and with contact.

Metrics (paper, Sec. Experimental Design): over N = 15 cycles after a settling time,
E_est = mean over cycles of RMS(q_hat - q) / peak-to-peak(q); E_cont = mean over cycles of
RMS(q_hat - q_ref) / peak-to-peak(q_ref); and, which the paper could not measure, the true
tracking error E_track = mean over cycles of RMS(q - q_ref) / peak-to-peak(q_ref). All in
percent, per actuator channel; reported per (swing, lift) as the worst leg.

The loop object is any callable ``step(vm_counts, v_counts, x_ref, u_f, feedback) -> dac``
with a ``x_hat`` attribute, so the fixed-point firmware can run the same experiments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hamrgen.codegen.floatloop import FloatLoop, PhaseLearning
from hamrgen.design.pipeline import Design
from hamrgen.design.references import reference_key
from hamrgen.plant.drives import (MEASURE_CYCLES, SETTLE_CYCLES, SINE_AMPLITUDE_M, sine_drive_V,
                                  small_signal_drive_V)
from hamrgen.plant.factory import make_plant
from hamrgen.robot.shape import N_CHANNELS, N_LEGS
from hamrgen.sil.float_lockstep import NaNCommand, NativeRun, run_native

#: Controller validation with contact: the surface sits this fraction of each leg tip's
#: vertical reference stroke above its lowest point (the feet are on the ground for the
#: bottom of every stride, as when the robot runs on a surface).
STANCE_DEPTH_FRACTION = 0.10
#: Acceptance bounds of the validation metrics (the paper's hardware figures), percent.
BOUNDS = {"E_est": {"air": {"swing": 10.0, "lift": 10.0}, "contact": {"swing": 10.0, "lift": 16.0}},
          "E_cont": {"air": {"swing": 15.0, "lift": 15.0}, "contact": {"swing": 16.0, "lift": 16.0}}}
#: Bounds of a long run (issue 23), percent and percentage points: over its last 15
#: strides actuator E_est <= E_est (leg tip <= E_est_leg_tip on the whole robot), and at most
#: drift_pp above its first window. The whole robot's long run is judged on them, and the
#: tuning search's drift window (hamrgen.tuning) too.
LONG_RUN_BOUNDS = {"E_est": 8.0, "E_est_leg_tip": 10.0, "drift_pp": 2.0}


@dataclass
class Run:
    """Per-tick records of one experiment, channel order FL.swing, FL.lift, ..."""

    t_s: np.ndarray
    q: np.ndarray       # truth (T, 8)
    q_hat: np.ndarray   # estimate (T, 8)
    q_ref: np.ndarray | None
    dac: np.ndarray
    freq_Hz: float


def cycle_metric(a: np.ndarray, b: np.ndarray, norm: np.ndarray, t_s: np.ndarray,
                 freq_Hz: float, settle_cycles: int = SETTLE_CYCLES) -> np.ndarray:
    """Mean over MEASURE_CYCLES after ``settle_cycles`` of per-cycle RMS(a - b) / ptp(norm),
    percent, per channel."""
    out = []
    for c in range(settle_cycles, settle_cycles + MEASURE_CYCLES):
        sel = (t_s >= c / freq_Hz) & (t_s < (c + 1) / freq_Hz)
        e = np.sqrt(np.mean((a[sel] - b[sel]) ** 2, axis=0))
        out.append(e / np.ptp(norm[sel], axis=0))
    return 100 * np.mean(out, axis=0)


def integral_on(contact: bool) -> bool:
    """Integral action as the rig's firmware sets it (``<prefix>_ctrl_integral``): off
    against the rig's surface, a floor that does not give way (integrating the leg's
    stance error there only presses it harder into the floor: docs/design.md, "Integral
    action on the robot, not on the rig"); on in the air, as on the robot, whose body
    rises."""
    return not contact


def run_experiment(design: Design, freq_Hz: float, contact: bool, gait: str | None,
                   seed: int = 11, loop=None, feedback: bool = True) -> Run:
    """Estimator validation (``gait=None``) or controller validation (trot/pronk;
    ``feedback=False``: the feed-forward alone)."""
    return run_experiments(design, freq_Hz, [(contact, gait)], seed, loop, feedback)[0]


def run_experiments(design: Design, freq_Hz: float, conditions: list[tuple[bool, str | None]],
                    seed: int = 11, loop=None, feedback: bool = True,
                    settle_cycles: int = SETTLE_CYCLES,
                    plant_overrides: dict[str, float] | None = None,
                    estimator_ground_m: float = 0.0, native: bool = True) -> list[Run]:
    """Several experiments at one stride frequency, batched in one loop: ``conditions``
    are (contact, gait) pairs, gait None for estimator validation (the operator's
    open-loop sine, as in `hamrgen simulate`, with the estimator judged). The runs last
    ``settle_cycles`` + MEASURE_CYCLES strides (a longer settling: the estimate after
    seconds, benchmarks/long_runs.py). ``plant_overrides``: true plant parameters changed
    after the design was made (:meth:`RobotPlant.set_param`): the robot drifted.
    ``estimator_ground_m``: the surface of the estimator trials with contact relative to
    the leg tips' rest height (0: the paper's single-leg setup; above: the foot meets it
    with the leg retracted). ``native``: plant and loop stepped in C when the loop can be
    (:mod:`hamrgen.sil.float_lockstep`, the same runs bit for bit); False: tick by tick in
    Python."""
    robot = design.robot
    h = robot.period_s
    n = int(np.ceil((settle_cycles + MEASURE_CYCLES) / freq_Hz / h)) + 1
    B = len(conditions)
    t = np.arange(n) * h
    plant = make_plant([robot] * B, "rig", contact=[c for c, _ in conditions], seed=seed)
    for name, value in (plant_overrides or {}).items():
        plant.set_param(name, value)
    loop = loop or FloatLoop.of(design, B)
    loop.reset()
    x_ref = np.zeros((n, B, N_LEGS, 4))
    u_f = np.zeros((n, B, N_LEGS, 2))
    fb = np.zeros(B, bool)
    ground = np.zeros((B, N_LEGS))
    # anchor thresholds: the reference's, or the idle ones (the core disabled, the operator
    # drives the sine)
    anchor = np.zeros((B, N_LEGS))
    # the stop guard on a design that selects it per reference: the reference's choice
    guard_on = np.array([gait is not None and design.stop_guard_on(reference_key(gait, freq_Hz))
                         for _, gait in conditions])
    for b, (contact, gait) in enumerate(conditions):
        if design.anchoring:
            anchor[b] = (design.anchor_idle_m if gait is None else
                         design.anchor_threshold_m(f"{gait}-{freq_Hz:g}Hz"))
        if gait is None:
            ground[b] = estimator_ground_m
            amp = small_signal_drive_V(plant.params[N_LEGS * b:N_LEGS * (b + 1)], freq_Hz,
                                       SINE_AMPLITUDE_M).reshape(N_CHANNELS)
            u_f[:, b] = sine_drive_V(design.u0_V, amp, freq_Hz, t).reshape(n, N_LEGS, 2)
            continue
        key = f"{gait}-{freq_Hz:g}Hz"
        if key not in design.references:
            raise KeyError(f"design has no reference {key}")
        ref, ffs = design.references[key], design.feedforward[key]
        x_ref[:, b] = ref.at(t)
        u_f[:, b] = np.stack([ffs[i].at_phase(freq_Hz * t + ref.phase_offsets[i])
                              for i in range(N_LEGS)], axis=1)
        fb[b] = feedback
        if contact:
            ground[b] = stance_ground_offset_m(ref)
    plant.set_contact([c for c, _ in conditions], ground)
    s = plant.reset()
    q = np.empty((n, B, N_CHANNELS))
    q_hat = np.empty((n, B, N_CHANNELS))
    dac = np.empty((n, B, N_CHANNELS), np.int32)
    fb_arg = bool(fb[0]) if np.all(fb == fb[0]) else fb
    run = np.array([integral_on(c) for c, _ in conditions])
    # the learned term (a design that learns): on the controller trials with feedback
    learning = (PhaseLearning(design, [f"{g}-{freq_Hz:g}Hz" if g is not None and feedback else None
                                       for _, g in conditions]) if design.learning else None)
    got = None
    if native:
        try:
            got = _native(loop, plant, n, x_ref, u_f, fb_arg, run,
                          anchor if design.anchoring else None, learning, guard_on, t)
        except NaNCommand:      # the Python loop runs the experiment afresh
            return run_experiments(design, freq_Hz, conditions, seed, loop, feedback, settle_cycles,
                                   plant_overrides, estimator_ground_m, native=False)
    if got is not None:
        q, dac = got.q_m, got.dac
        q_hat = np.stack([got.records["x0"], got.records["x2"]], axis=-1).reshape(n, B, N_CHANNELS)
        loop.observe(got.records)
    else:
        for k in range(n):
            q[k] = plant.truth().q_m
            d = loop.step(s.vm_counts, s.v_counts, x_ref[k], u_f[k], feedback=fb_arg, run=run,
                          anchor_m=anchor if design.anchoring else None,
                          extra=None if learning is None else learning.inputs(k, t[k]),
                          guard_on=guard_on)
            q_hat[k] = loop.x_hat[:, :, [0, 2]].reshape(B, N_CHANNELS)
            dac[k] = d
            s = plant.step(d)
    return [Run(t, q[:, b], q_hat[:, b], None if g is None else
                x_ref[:, b][:, :, [0, 2]].reshape(n, N_CHANNELS), dac[:, b], freq_Hz)
            for b, (_, g) in enumerate(conditions)]


def _native(loop: FloatLoop, plant, n: int, x_ref: np.ndarray, u_f: np.ndarray, feedback,
            run: np.ndarray, anchor: np.ndarray | None, learning: PhaseLearning | None,
            guard_on: np.ndarray, t: np.ndarray) -> NativeRun | None:
    """The loop of :func:`run_experiments` in C: FloatLoop.step's inputs, per tick (the
    reference, the feed-forward, the learning's flags and basis) and constant."""
    B = loop.batch
    per_robot = lambda a: np.repeat(np.asarray(a, float).reshape(-1, 1), N_LEGS, axis=1)  # noqa: E731
    const = {"resync": np.zeros((B, N_LEGS)), "run": per_robot(run)}
    if loop.guard_refs:
        const["sgon"] = per_robot(np.broadcast_to(np.asarray(guard_on, float), (B,)))
    if loop.anchoring:
        if anchor is None:
            return None     # the Python loop names what is missing
        const["ath"] = np.broadcast_to(np.asarray(anchor, float), (B, N_LEGS))
    names = [f"xr{i}" for i in range(4)] + ["uf0", "uf1"]
    if loop.extra_names:
        if learning is None:
            return None     # the Python loop names what is missing
        const.update(learning.constant_inputs())
        names += learning.varying_names()

    def varying(k0: int, k1: int) -> dict[str, np.ndarray]:
        out = {f"xr{i}": x_ref[k0:k1, ..., i] for i in range(4)}
        out.update({f"uf{a}": u_f[k0:k1, ..., a] for a in range(2)})
        if loop.extra_names:
            out.update(learning.chunk(k0, k1, t))
        return out

    gain = None if feedback is True else np.asarray(feedback, float).reshape(-1)
    return run_native(loop, plant, n, names, varying, const, gain, ("x0", "x2", *loop.RECORD))


def stance_ground_offset_m(ref) -> np.ndarray:
    """Surface height (4,) for controller validation with contact, relative to each leg
    tip's rest height: ``STANCE_DEPTH_FRACTION`` of the vertical reference stroke above
    the lowest reference point.

    The paper validates the controller with contact on a running robot, whose body rides
    at the height where the feet carry it at the bottom of their stroke. A surface at the
    rest height (the estimator experiments' single-leg setup) would instead ask the leg
    tip to go the reference's full depth (1.7 mm for the pronk) into the ground
    (docs/design.md, "Contact experiments").
    """
    lz = ref.leg_xz_m[:, :, 1]
    return lz.min(axis=1) + STANCE_DEPTH_FRACTION * np.ptp(lz, axis=1)


def channel_pair(values: np.ndarray) -> dict[str, float]:
    """Worst leg per actuator kind: {'swing': max over legs, 'lift': max over legs}."""
    return {"swing": float(np.max(values[0::2])), "lift": float(np.max(values[1::2]))}


def estimator_validation(design: Design, freqs_Hz=None) -> dict:
    """E_est[air|contact][freq] -> {'swing', 'lift'} (percent, worst leg)."""
    out: dict = {}
    for contact in (False, True):
        key = "contact" if contact else "air"
        out[key] = {}
        for f in freqs_Hz or design.reference_set.freqs_Hz:
            r = run_experiment(design, f, contact, None)
            out[key][f"{f:g}"] = channel_pair(cycle_metric(r.q_hat, r.q, r.q, r.t_s, f))
    return out


def controller_validation(design: Design, freqs_Hz=None) -> tuple[dict, dict]:
    """(E_cont, E_track)[air|contact][gait][freq] -> {'swing', 'lift'} (percent, worst leg)."""
    e_cont: dict = {}
    e_track: dict = {}
    for contact in (False, True):
        key = "contact" if contact else "air"
        e_cont[key], e_track[key] = {}, {}
        for gait in design.reference_set.gaits:
            e_cont[key][gait], e_track[key][gait] = {}, {}
            for f in freqs_Hz or design.reference_set.freqs_Hz:
                r = run_experiment(design, f, contact, gait)
                e_cont[key][gait][f"{f:g}"] = channel_pair(cycle_metric(r.q_hat, r.q_ref, r.q_ref, r.t_s, f))
                e_track[key][gait][f"{f:g}"] = channel_pair(cycle_metric(r.q, r.q_ref, r.q_ref, r.t_s, f))
    return e_cont, e_track
