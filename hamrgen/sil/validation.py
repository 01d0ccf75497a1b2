"""The paper's experiments in software-in-the-loop: compiled fixed-point core against the
float loop, on the same plant and noise seed.

For every trial (estimator validation with the open-loop sine, or controller validation
with a trot/pronk reference; in air or with contact; 10-50 Hz) three loops run:

* **fixed**: the compiled core closed with the plant natively (:mod:`sil.lockstep`);
* **twin check**: the Python twin fed exactly the ADC counts the firmware read must
  reproduce every DAC count and every telemetry word (``bit_exact``), checked after the
  runs for every trial at once (:mod:`hamrgen.sil.twin_check`: a stream in 625-tick
  segments side by side, each from the C's state before it, and each seam's state
  compared; a mismatched tick or seam counts one); a float *shadow* on the same counts
  gives the estimate's fixed-minus-float error;
* **float**: the float loop (:class:`hamrgen.codegen.floatloop.FloatCore`) closed with its own
  plant of the same robots and noise seed.

Metrics are those of :mod:`hamrgen.sil.experiments` (15 cycles after 5), worst leg per
actuator kind, in percent; trials of one frequency run as one batch, the batches in
one process per core.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hamrgen.codegen.floatloop import FloatCore
from hamrgen.errors import CodegenError
from hamrgen.plant.drives import (MEASURE_CYCLES, SETTLE_CYCLES, SINE_AMPLITUDE_M, sine_drive_V,
                                  small_signal_drive_V)
from hamrgen.plant import factory
from hamrgen.plant.rig import RobotPlant
from hamrgen.sil.experiments import channel_pair, cycle_metric, integral_on, stance_ground_offset_m
from hamrgen.sil.host import HostCore, parse_telemetry
from hamrgen.sil.lockstep import Lockstep
from hamrgen.sil.twin_check import parallel_twin_check, twin_check
from hamrgen.robot.shape import N_CHANNELS, N_LEGS



@dataclass(frozen=True)
class Trial:
    """One experiment: ``gait`` None is estimator validation (open-loop sine, L = 0)."""

    freq_Hz: float
    contact: bool
    gait: str | None

    @property
    def integral(self) -> bool:
        """Integral action as the rig's firmware sets it (:func:`integral_on`)."""
        return integral_on(self.contact)

    @property
    def label(self) -> str:
        return f"{self.gait or 'estimator'} {self.freq_Hz:g} Hz {'contact' if self.contact else 'air'}"


@dataclass
class TrialResult:
    trial: Trial
    t_s: np.ndarray
    q: dict[str, np.ndarray]        # 'fixed', 'float': true deflections (T, 8)
    q_hat: dict[str, np.ndarray]
    q_ref: dict[str, np.ndarray]
    dq_shadow_m: np.ndarray         # fixed minus float estimate on the same ADC input (T, 8)
    mismatches: int | None          # ticks where the twin differed from the C (None: not checked yet)
    dac_in_range: bool
    gated_ticks: int = 0            # ticks where the innovation gate held a transmission
    #: what the firmware read and wrote, its telemetry and the trial's command: (vm, v,
    #: fw_dac, telemetry, command), the twin check's stream (hamrgen.sil.twin_check)
    stream: tuple | None = None

    @property
    def counts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(vm, v, fw_dac) counts (T, 8) each: the PIL stage replays these very streams
        (hamrgen.targets.cortex_m.pil.sil_streams)."""
        return None if self.stream is None else self.stream[:3]


@dataclass
class Scales:
    """Integer-to-metre scales of the core's estimate and reference, per leg."""

    x: np.ndarray    # (4, 6)
    xr: np.ndarray   # (4, 4)

    @classmethod
    def of(cls, core) -> "Scales":
        return cls(np.array([[p.signals[f"x{j}"].scale for j in range(6)] for p in core.programs]),
                   np.array([[p.signals[f"xr{j}"].scale for j in range(4)] for p in core.programs]))

    def q_hat(self, x_hat: np.ndarray) -> np.ndarray:
        """(..., 4, 6) integers -> (..., 8) metres."""
        return (x_hat * self.x)[..., [0, 2]].reshape(*x_hat.shape[:-2], N_CHANNELS)

    def q_ref(self, x_ref: np.ndarray) -> np.ndarray:
        return (x_ref * self.xr)[..., [0, 2]].reshape(*x_ref.shape[:-2], N_CHANNELS)


def trial_ticks(freq_Hz: float, loop_hz: float) -> int:
    return int(np.ceil((SETTLE_CYCLES + MEASURE_CYCLES) / freq_Hz * loop_hz)) + 1


def ref_index(core, gait: str, freq_Hz: float) -> int:
    keys = [r["key"] for r in core.refs]
    key = f"{gait}-{freq_Hz:g}Hz"
    if key not in keys:
        raise CodegenError(f"the firmware has no reference {key} (it has {', '.join(keys)}); "
                        "regenerate it from a design with that gait and frequency")
    return keys.index(key)


def dac_range(core) -> tuple[int, int]:
    """The counts the core may write: its DAC limits, and u_0 while disabled."""
    lo = min(p.dac_limits[0] for p in core.programs)
    hi = max(p.dac_limits[1] for p in core.programs)
    return min(lo, core.u0_counts), max(hi, core.u0_counts)


def make_plant(des, trials: list[Trial], seed: int) -> RobotPlant:
    """Plants of a batch: contact per trial; controller trials with contact get the
    stance surface of their reference (``stance_ground_offset_m``)."""
    contact = [t.contact for t in trials]
    plant = factory.make_plant([des.robot] * len(trials), "rig", contact=contact, seed=seed)
    ground = np.zeros((len(trials), N_LEGS))
    for b, t in enumerate(trials):
        if t.contact and t.gait:
            ground[b] = stance_ground_offset_m(des.references[f"{t.gait}-{t.freq_Hz:g}Hz"])
    plant.set_contact([t.contact for t in trials], ground)
    return plant


def open_loop_drive(plant: RobotPlant, trials: list[Trial], n: int, u0_V: float) -> np.ndarray:
    """DAC override (n, B, 8): the estimator trials' sine (lift leading by 90 deg), -1 for
    controller trials (the firmware drives)."""
    out = -np.ones((n, len(trials), N_CHANNELS), np.int32)
    t = np.arange(n) * plant.period_s
    params = plant.params
    e = plant.electronics
    for b, tr in enumerate(trials):
        if tr.gait is not None:
            continue
        amp = small_signal_drive_V(params[N_LEGS * b:N_LEGS * (b + 1)], tr.freq_Hz,
                                   SINE_AMPLITUDE_M).reshape(N_CHANNELS)
        u = sine_drive_V(u0_V, amp, tr.freq_Hz, t)
        u = np.clip(u, e.v_min_V[b], e.v_max_V[b])
        out[:, b] = np.clip(np.floor(u / e.dac_lsb_V[b] + 0.5), 0, e.dac_max[b])
    return out


def trial_command(core, t: Trial) -> tuple[int, bool, bool] | None:
    """What a trial sets on the core before its first tick: (reference, enable, integral
    action) for a controller trial, None for an estimator trial (the core stays disabled)."""
    return None if t.gait is None else (ref_index(core, t.gait, t.freq_Hz), True, t.integral)


def _command_all(loop, core, trials: list[Trial]) -> None:
    for b, t in enumerate(trials):
        cmd = trial_command(core, t)
        if cmd is not None:
            loop.integral(cmd[2], which=[b])
            loop.command(cmd[0], cmd[1], which=[b])


def run_batch(des, core, lib_path, trials: list[Trial], seed: int = 11,
              check_twin: bool = True) -> list[TrialResult]:
    """Fixed (native SIL), twin check and float runs of trials sharing one frequency.
    ``check_twin`` False leaves the twin check to the caller (each result's ``stream``,
    :func:`hamrgen.sil.twin_check.parallel_twin_check` over several batches; its
    ``mismatches`` are then None)."""
    freqs = {t.freq_Hz for t in trials}
    if len(freqs) != 1:
        raise ValueError("one batch holds trials of one frequency")
    (f,) = freqs
    B = len(trials)
    n = trial_ticks(f, des.robot.loop_hz)
    scales = Scales.of(core)

    # fixed: compiled core in the native loop
    plant = make_plant(des, trials, seed)
    drive = open_loop_drive(plant, trials, n, des.u0_V)
    host = HostCore(lib_path, B)
    _command_all(host, core, trials)
    plant.reset()
    seg = Lockstep(plant, host).run(n, dac_override=drive)
    tel = parse_telemetry(seg.telemetry)
    q_hat_fixed = scales.q_hat(tel["x_hat"])
    q_ref_fixed = scales.q_ref(tel["x_ref"])

    # The float shadow on the very ADC counts the firmware read, and the float loop on its
    # own plant (same robots and seed), in one pass: the shadow is rows 0..B-1 and the float
    # run rows B..2B-1 of one FloatCore (each row's arithmetic is its own), so one float
    # tick serves both; the tick loop's per-call overhead, not its arithmetic, is what this
    # stage spends its time in. The twin replays the same counts afterwards, batched.
    flt = FloatCore(des, core, 2 * B)
    _command_all(flt, core, trials + trials)
    plant_f = make_plant(des, trials, seed)
    s = plant_f.reset()
    gated = np.zeros(B, int)
    dq = np.empty((n, B, N_CHANNELS))
    q_f, qh_f, qr_f = (np.empty((n, B, N_CHANNELS)) for _ in range(3))
    for k in range(n):
        q_f[k] = plant_f.truth().q_m
        d_f = flt.step(np.concatenate([seg.vm_counts[k], s.vm_counts]),
                       np.concatenate([seg.v_counts[k], s.v_counts]))
        gated += flt.loop.gated[:B].any(axis=1)
        q_hat = flt.q_hat_m
        dq[k] = q_hat_fixed[k] - q_hat[:B]
        qh_f[k], qr_f[k] = q_hat[B:], flt.q_ref_m[B:]
        s = plant_f.step(np.where(drive[k] >= 0, drive[k], d_f[B:]))
    streams = [(seg.vm_counts[:, b].copy(), seg.v_counts[:, b].copy(), seg.fw_dac[:, b].copy(),
                seg.telemetry[:, b].copy(), trial_command(core, tr)) for b, tr in enumerate(trials)]
    mismatch = ([bad for bad, _ in twin_check(core, streams, lib_path)] if check_twin
                else [None] * B)
    lo, hi = dac_range(core)
    in_range = bool(np.all((seg.fw_dac >= lo) & (seg.fw_dac <= hi)))

    t_s = np.arange(n) * plant.period_s
    out = []
    for b, tr in enumerate(trials):
        out.append(TrialResult(
            tr, t_s, {"fixed": seg.q_m[:, b], "float": q_f[:, b]},
            {"fixed": q_hat_fixed[:, b], "float": qh_f[:, b]},
            {"fixed": q_ref_fixed[:, b], "float": qr_f[:, b]},
            dq[:, b], mismatch[b], in_range, int(gated[b]), streams[b]))
    return out


def trial_metrics(r: TrialResult) -> dict:
    """Per-channel (8,) E_est (estimator trials) or E_cont and E_track (controller trials),
    fixed and float, percent; and ``shadow``: the float loop's estimate on the fixed run's
    very ADC counts, against that run's truth and reference (the arithmetic alone)."""
    f = r.trial.freq_Hz
    out: dict = {}
    for kind in ("fixed", "float", "shadow"):
        src = "fixed" if kind == "shadow" else kind
        q, qh, qr = r.q[src], r.q_hat[src], r.q_ref[src]
        if kind == "shadow":
            qh = qh - r.dq_shadow_m
        if r.trial.gait is None:
            out[kind] = {"E_est": cycle_metric(qh, q, q, r.t_s, f)}
        else:
            out[kind] = {"E_cont": cycle_metric(qh, qr, qr, r.t_s, f),
                         "E_track": cycle_metric(q, qr, qr, r.t_s, f)}
    return out


def max_dq_percent(r: TrialResult) -> float:
    """Largest |fixed - float| estimate on the same input over the measured cycles, percent
    of the true deflection's peak-to-peak, worst channel."""
    f = r.trial.freq_Hz
    sel = r.t_s >= SETTLE_CYCLES / f
    ptp = np.ptp(r.q["fixed"][sel], axis=0)
    return float(100 * np.max(np.abs(r.dq_shadow_m[sel]).max(axis=0) / ptp))


#: Independent noise realisations per experiment (the paper averages its metrics over
#: cycles of several transmissions and robots). The estimate's slow position error is a
#: random walk of signal-dependent ADC quantisation, so one 15-cycle trial's E_cont moves
#: by ~1 percentage point when a single DAC count differs; averaging replicas measures the
#: loop, not one realisation.
#: The noise seed of the SIL validation (the build's, and the PIL streams').
SEED = 11
REPLICAS = 8


def experiments(freq_Hz: float, gaits) -> list[Trial]:
    """The validation's experiments at one stride frequency, in its batches' order: the
    estimator, then each gait; each in air, then in contact."""
    return [Trial(freq_Hz, c, g) for g in (None, *gaits) for c in (False, True)]


def batch_trials(freq_Hz: float, gaits, replicas: int = REPLICAS) -> list[Trial]:
    """One frequency's lockstep batch: every experiment, ``replicas`` times in a row."""
    return [t for t in experiments(freq_Hz, gaits) for _ in range(replicas)]


@dataclass(frozen=True)
class Validation:
    """Results of :func:`validate` (trees keyed like report.json)."""

    fixed: dict = field(default_factory=dict)
    float: dict = field(default_factory=dict)
    ticks: int = 0
    mismatched_ticks: int = 0
    dac_in_range: bool = True
    max_dq_percent_p2p: float = 0.0
    gated_ticks: int = 0
    traces: dict = field(default_factory=dict)
    #: the float loop's metrics on the fixed runs' own ADC counts (the arithmetic alone)
    shadow: dict = field(default_factory=dict)
    #: 3 standard errors of the paired fixed - float closed-loop difference, points
    spread: dict = field(default_factory=dict)
    #: {freq: [(trial, (vm, v, fw_dac)), ...]} in each batch's order (the PIL's streams)
    counts: dict = field(default_factory=dict, repr=False)
    #: noise realisations per experiment and the plant seed these ran with
    replicas: int = REPLICAS
    seed: int = SEED

    @property
    def bit_exact(self) -> bool:
        return self.mismatched_ticks == 0 and self.ticks > 0

    def document(self) -> dict:
        """The results as JSON-able trees (``sil.json``; ``report.json`` takes from it)."""
        return {"fixed": self.fixed, "float": self.float,
                "fixed_minus_float": difference(self.fixed, self.float),
                "fixed_minus_float_same_input": difference(self.fixed, self.shadow),
                "fixed_minus_float_spread_pp": self.spread,
                "ticks_simulated": self.ticks, "mismatched_ticks": self.mismatched_ticks,
                "bit_exact": self.bit_exact, "dac_in_range": self.dac_in_range,
                "max_dq_percent_p2p": self.max_dq_percent_p2p, "gated_ticks": self.gated_ticks}


def _put(tree: dict, path: tuple, value) -> None:
    for p in path[:-1]:
        tree = tree.setdefault(p, {})
    tree[path[-1]] = value



def validate(des, core, lib_path, freqs_Hz=None, gaits=None, seed: int = 11,
             replicas: int = REPLICAS, progress: Callable[[str], None] | None = None) -> Validation:
    """Every experiment of the float pipeline, in SIL and float (see the module docstring):
    per channel the mean over ``replicas`` noise realisations, then the worst leg."""
    freqs = tuple(freqs_Hz or des.reference_set.freqs_Hz)
    gaits = tuple(gaits or des.reference_set.gaits)
    fixed: dict = {}
    flt: dict = {}
    shadow: dict = {}
    spread: dict = {}
    traces: dict = {}
    ticks = mismatched = gated = 0
    in_range, max_dq = True, 0.0
    conditions_of = {f: experiments(f, gaits) for f in freqs}
    batches = {f: batch_trials(f, gaits, replicas) for f in freqs}
    if progress:
        progress(f"SIL: {len(freqs)} frequencies x {len(conditions_of[freqs[0]])} experiments "
                 f"x {replicas} noise realisations in lockstep (fixed and float; then the twin check)"
                 + (f" on {_workers(freqs)} cores" if _workers(freqs) > 1 else ""))
    by_freq = _run_batches(des, core, lib_path, batches, seed, progress)
    # the twin check of every trial at once: the twin's cost is per step, so every stream
    # side by side in segments costs a segment's steps, not every batch's
    flat = [r for f in freqs for r in by_freq[f]]
    if progress:
        progress(f"SIL: twin check of every tick of the {len(flat)} runs")
    checks = parallel_twin_check(core, [r.stream for r in flat], lib_path, _workers(freqs))
    for r, (bad, _) in zip(flat, checks):
        r.mismatches = bad
    counts = {f: [(r.trial, r.counts) for r in by_freq[f]] for f in freqs}
    for f in freqs:
        conditions = conditions_of[f]
        results = by_freq[f]
        for i, cond in enumerate(conditions):
            group = results[i * replicas:(i + 1) * replicas]
            ms = [trial_metrics(r) for r in group]
            env = "contact" if cond.contact else "air"
            for kind, tree in (("fixed", fixed), ("float", flt), ("shadow", shadow)):
                for name in ms[0][kind]:
                    mean = np.mean([m[kind][name] for m in ms], axis=0)
                    path = (name, env) + ((cond.gait,) if cond.gait else ()) + (f"{f:g}",)
                    _put(tree, path, channel_pair(mean))
            for name in ms[0]["fixed"]:
                # the closed-loop difference's own spread: fixed and float run on paired
                # realisations (same seeds), so 3 standard errors of their paired difference
                d = np.array([m["fixed"][name] - m["float"][name] for m in ms])
                se = d.std(axis=0, ddof=1) / np.sqrt(len(ms)) if len(ms) > 1 else np.zeros(d.shape[1])
                path = (name, env) + ((cond.gait,) if cond.gait else ()) + (f"{f:g}",)
                _put(spread, path, channel_pair(3 * se))
            for r in group:
                ticks += len(r.t_s)
                mismatched += r.mismatches
                gated += r.gated_ticks
                in_range &= r.dac_in_range
                max_dq = max(max_dq, max_dq_percent(r))
            if f == freqs[len(freqs) // 2] and cond.contact:
                traces[cond.gait or "estimator"] = group[0]
    return Validation(fixed, flt, ticks, mismatched, in_range, max_dq, gated, traces, shadow,
                      spread, counts, replicas, seed)


def _workers(freqs) -> int:
    return max(1, min(os.cpu_count() or 1, len(freqs)))


def _run_batches(des, core, lib_path, batches: dict, seed: int,
                 progress: Callable[[str], None] | None) -> dict:
    """:func:`run_batch` of every frequency's trials: one process per core, the slowest
    (lowest frequency: the most ticks) first. A batch's per-tick loop (twin check, float
    shadow) holds the GIL, so processes, not threads, use the second core."""
    freqs = sorted(batches)
    workers = _workers(freqs)
    say = progress or (lambda s: None)
    if workers == 1:
        out = {}
        for f in freqs:
            out[f] = run_batch(des, core, lib_path, batches[f], seed, False)
            say(f"SIL {f:g} Hz done")
        return out
    out = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futs = {pool.submit(run_batch, des, core, lib_path, batches[f], seed, False): f
                for f in freqs}
        for fut in as_completed(futs):
            out[futs[fut]] = fut.result()
            say(f"SIL {futs[fut]:g} Hz done ({len(out)} of {len(freqs)})")
    return out


def difference(fixed: dict, flt: dict) -> dict:
    """fixed - float, leaf by leaf (percentage points)."""
    if isinstance(fixed, dict):
        return {k: difference(fixed[k], flt[k]) for k in fixed}
    return float(fixed - flt)
