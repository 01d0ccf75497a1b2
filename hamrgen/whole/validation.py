"""Whole-robot validation for `hamrgen build`: the paper's full-robot experiments with the
build's own firmware in charge of the running robot (:func:`hamrgen.whole.run.run`).

- estimator: every actuator a sine at the stride frequency, L = 0 (the firmware only
  estimates), the leg-tip estimate (l^x, l^z through the design's kinematics) judged
  against the truth: leg-tip E_est, bound 15 % (the paper reports 6-15 %);
- controller: trot and pronk at every stride frequency of the design, three sensor-noise
  realisations each, the firmware tracking its references while the robot runs: E_cont
  and E_track (bound 16 %, worst channel and seed) and the holds past a hard stop judged
  (issue 23), beside the locomotion metrics nu, sigma, epsilon, COT and the speed;
- ground range (reported, not judged): the same closed-loop gaits at every stride frequency,
  seed 0, on the robot with its floor at each end of its plausible range
  (:mod:`hamrgen.robot.ground`), beside the nominal floor's seed-0 run.

Every run is checked against the Python twin tick by tick.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.errors import UserError
from hamrgen.plant.whole_robot import UnstableError
from hamrgen.robot.ground import COLUMNS, ENDS, ground_range
from hamrgen.sil.experiments import LONG_RUN_BOUNDS
from hamrgen.sil.twin_check import parallel_twin_check
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import HARD_STOP_LIMIT_S, MEASURE_STRIDES, PAPER_RANGES, RunSpec, run

E_EST_TIP_BOUND = 15.0
E_CONT_BOUND = 16.0
#: the running robot's true tracking error (truth against the reference) is held to the
#: same bound: an estimate that agrees with the reference while the leg does not is no
#: tracking (issue 23)
E_TRACK_BOUND = E_CONT_BOUND
SEED = 0
#: sensor-noise realisations of each controller run: the running robot's E_cont varies
#: from one to the next (at 50 Hz by up to 10 points: the front feet land on some strides
#: and not others), so the bound is judged on the worst of them
CONTROLLER_SEEDS = (0, 1, 2)
#: one long run of the estimator experiment (sine drive, L = 0) beside the paper's 15
#: strides: those windows see a run's first second, and an estimate that drifts does so
#: over seconds (docs/design.md, "Anchoring"). Judged: over its last 15 strides actuator
#: E_est <= LONG_RUN_E_EST_BOUND, leg-tip E_est <= LONG_RUN_TIP_BOUND, and the actuator
#: E_est at most LONG_RUN_DRIFT_PP above its first window's
LONG_RUN_S = 30.0     # its twin check runs in segments beside the short runs (hamrgen.sil.twin_check)
LONG_RUN_E_EST_BOUND = LONG_RUN_BOUNDS["E_est"]
LONG_RUN_TIP_BOUND = LONG_RUN_BOUNDS["E_est_leg_tip"]
LONG_RUN_DRIFT_PP = LONG_RUN_BOUNDS["drift_pp"]
#: threads the runs are spread over (the build's machine has two cores)
WORKERS = 2
#: the ground-range runs: one sensor-noise realisation at each end of the floor's range
GROUND_SEED = 0
#: the ground-range metrics reported per end (worst channel for E_cont and E_track)
GROUND_METRICS = ("v_mm_per_s", "E_cont_max", "E_track_max", "sigma")


@dataclass(frozen=True)
class WholeValidation:
    runs: tuple[dict, ...]            # one summary per run
    seconds: float
    long_run: dict | None = None      # the estimator experiment over LONG_RUN_S, by window
    ground: dict | None = None        # the ground range: the range and a row per gait, frequency
    ground_runs: tuple[dict, ...] = ()   # each ground-range run's check summary
    long_running: tuple[dict, ...] = ()  # the running robot over LONG_RUN_S, per gait, by window

    @property
    def checked(self) -> tuple[dict, ...]:
        """Every twin-checked run's summary: the grouped runs, the long run, the ground-range
        runs."""
        return (self.runs + (() if self.long_run is None else (self.long_run,))
                + self.long_running + self.ground_runs)

    @property
    def bit_exact(self) -> bool:
        return all(r["bit_exact"] for r in self.checked)

    @property
    def dac_in_range(self) -> bool:
        return all(r["dac_in_range"] for r in self.runs + self.long_running)

    def document(self) -> dict:
        est = [r for r in self.runs if r["mode"] == "estimator"]
        ctl = [r for r in self.runs if r["mode"] == "closed-loop"]
        return {"runs": list(self.runs), "seconds": round(self.seconds, 1),
                "bit_exact": self.bit_exact, "dac_in_range": self.dac_in_range,
                "ticks": sum(r["ticks"] for r in self.checked),
                "bounds": {"E_est_leg_tip": E_EST_TIP_BOUND, "E_cont": E_CONT_BOUND,
                           "E_track": E_TRACK_BOUND,
                           "long_run": {"E_est": LONG_RUN_E_EST_BOUND,
                                        "E_est_leg_tip": LONG_RUN_TIP_BOUND,
                                        "drift_pp": LONG_RUN_DRIFT_PP}},
                "E_est_leg_tip_max": max((r["E_est_leg_tip_max"] for r in est), default=None),
                "E_cont_max": max((r["E_cont_max"] for r in ctl), default=None),
                "within_bounds": (all(r["E_est_leg_tip_max"] <= E_EST_TIP_BOUND for r in est)
                                  and all(r["E_cont_max"] <= E_CONT_BOUND
                                          and r["E_track_max"] <= E_TRACK_BOUND for r in ctl)),
                "paper_ranges": PAPER_RANGES, "long_run": self.long_run,
                "long_running": list(self.long_running),
                "ground_range": self.ground}


def _summary(res) -> dict:
    m = res.metrics
    loc = m["locomotion"]
    out = {"gait": res.spec.gait, "freq_Hz": res.spec.freq_Hz, "mode": m["mode"],
           "ticks": m["ticks"], "bit_exact": m["bit_exact"], "dac_in_range": m["dac_in_range"],
           "mismatched_ticks": m["mismatched_ticks"], "first_mismatch": m["first_mismatch"],
           "E_est_leg_tip": m["E_est_leg_tip"], "E_est_leg_tip_max": m["E_est_leg_tip_max"],
           "E_est_max": m["E_est_max"], "strides": m["strides_measured"],
           "seconds": round(res.seconds, 1), "hard_stop": m["hard_stop"],
           "tipped_over": m.get("tipped_over"),
           "integral_action": m["firmware"]["integral_action"],
           "integrated": m["firmware"].get("integrated", []),
           **{k: loc[k] for k in ("v_mm_per_s", "v_bl_per_s", "nu", "sigma", "epsilon", "cot",
                                  "heading_drift_deg_per_s", "stride_speed_cv", "power_W",
                                  "step_length_m")}}
    if "E_cont" in m:
        out.update({"E_cont": m["E_cont"], "E_cont_max": m["E_cont_max"],
                    "E_cont_by_actuator": m["E_cont_by_actuator"],
                    "E_track_max": m["E_track_max"]})
    return out


def validate_whole(des, core, lib: Path, freqs_Hz=None, gaits=None,
                   progress: Callable[[str], None] | None = None,
                   long_run_s: float | None = LONG_RUN_S,
                   ground: bool = True) -> WholeValidation:
    """Estimator and controller validation on the whole robot with ``core`` (compiled in
    ``lib``, generated from ``des``), the estimator experiment over ``long_run_s`` at
    the middle stride frequency (None: not run), and with ``ground`` the closed-loop gaits
    on the floor's plausible ends (:func:`hamrgen.robot.ground.ground_range`)."""
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    freqs = tuple(freqs_Hz or des.reference_set.freqs_Hz)
    gaits = tuple(gaits or des.reference_set.gaits)
    mid = sorted(freqs)[len(freqs) // 2]
    # the long runs first: the pool then ends on short runs and both cores stay busy
    long_specs = [] if not long_run_s else (
        [RunSpec("sine", mid, seconds=long_run_s, seed=SEED)]
        + [RunSpec(g, mid, seconds=long_run_s, seed=SEED) for g in gaits])
    specs = [RunSpec("sine", f, seed=SEED) for f in freqs]
    specs += [RunSpec(g, f, seed=s) for g in gaits for f in freqs for s in CONTROLLER_SEEDS]
    rng = ground_range(des.robot) if ground and gaits else None
    robots = {end: rng.robot_at(des.robot, end) for end in ENDS} if rng is not None else {}
    gspecs = [(end, RunSpec(g, f, seed=GROUND_SEED)) for end in robots for g in gaits for f in freqs]
    jobs = [(None, s) for s in long_specs + specs] + gspecs

    windows: dict = {}      # a long run's windows, by its spec

    def one(job):
        end, spec = job
        try:
            res = run(des, spec, robot=robots.get(end), fw=(core, lib), allow_hard_stop=True,
                      check_twin=False)
        except (UnstableError, UserError) as exc:
            if end is None:
                raise
            return str(exc).splitlines()[0]     # a ground-range run that stopped: reported
        # what is read of a run's trajectory is read now (a long run's windows; the metrics
        # are in res.metrics): the twin check needs its stream alone, and every run's arrays
        # kept to the end were the build's peak memory
        if end is None and spec.seconds:
            windows[spec] = (_estimate_windows if spec.gait == "sine" else _running_windows)(res)
        return replace(res, trajectory={})

    def done(i, job, res):
        end, spec = job
        what = "estimator" if spec.gait == "sine" else spec.gait
        length = f", {spec.seconds:g} s" if spec.seconds else ""
        where = f"ground range, {end} end: " if end else ""
        say(f"whole robot: {where}{what} at {spec.freq_Hz:g} Hz{length}, seed {spec.seed} "
            f"({i} of {len(jobs)} done)")

    out = parallel_map(one, jobs, WORKERS, done)
    n_long = len(long_specs)
    long_res, results = out[:n_long], out[n_long:len(long_specs) + len(specs)]
    ground_res = {(end, s.gait, s.freq_Hz): r for (end, s), r in zip(gspecs, out[n_long + len(specs):])}
    ran = [r for r in ground_res.values() if not isinstance(r, str)]
    checked = long_res + results + ran
    say(f"whole robot: twin check of every tick of the {len(checked)} runs")
    checks = parallel_twin_check(core, [r.stream[1] for r in checked], lib, WORKERS)
    for res, (bad, first) in zip(checked, checks):
        res.metrics.update(bit_exact=bad == 0, mismatched_ticks=bad, first_mismatch=first)
    long_doc = _long_run(long_res[0], windows[long_specs[0]]) if long_res else None
    running_docs = tuple(_long_running(r, windows[sp])
                         for r, sp in zip(long_res[1:], long_specs[1:]))
    grouped = _grouped(results)
    ground_doc = None if rng is None else {
        **_ground(rng, grouped, ground_res),
        # each end's physics step: refined for a stiffer floor (robot.ground.converged_substeps)
        "substeps": {end: int(r.data["loop"]["whole_robot_substeps"]) for end, r in robots.items()}}
    ground_runs = tuple({"gait": r.spec.gait, "freq_Hz": r.spec.freq_Hz, "ground": r.metrics["robot"],
                         "ticks": r.metrics["ticks"], "bit_exact": r.metrics["bit_exact"],
                         "first_mismatch": r.metrics["first_mismatch"]} for r in ran)
    return WholeValidation(tuple(grouped), time.perf_counter() - t0, long_doc, ground_doc,
                           ground_runs, running_docs)


def parallel_map(fn: Callable, items: list, workers: int,
                 done: Callable[[int, object, object], None] | None = None) -> list:
    """``[fn(x) for x in items]`` on ``workers`` threads, in order; ``done(k, x, fn(x))``
    from the calling thread as the k-th item finishes. The runs' native loops (plant, MuJoCo and the
    firmware in one C call) release the GIL, so two threads use two cores. Daemon threads:
    a Ctrl-C stops the caller at once, and the process does not wait for a run in flight.
    The first failure is raised (in item order) once it is seen; no new item starts."""
    items = list(items)
    if workers <= 1 or len(items) <= 1:
        out = []
        for k, x in enumerate(items):
            out.append(fn(x))
            if done:
                done(k + 1, x, out[-1])
        return out
    todo: queue.Queue = queue.Queue()
    for i, x in enumerate(items):
        todo.put(i)
    finished: queue.Queue = queue.Queue()
    stop = threading.Event()
    results: list = [None] * len(items)

    def work() -> None:
        while not stop.is_set():
            try:
                i = todo.get_nowait()
            except queue.Empty:
                return
            try:
                results[i] = (True, fn(items[i]))
            except BaseException as exc:   # handed to the caller, raised there
                results[i] = (False, exc)
            finished.put(i)

    for _ in range(min(workers, len(items))):
        threading.Thread(target=work, daemon=True).start()
    try:
        for k in range(len(items)):
            while True:
                try:
                    i = finished.get(timeout=0.2)   # short waits: a Ctrl-C lands promptly
                    break
                except queue.Empty:
                    continue
            ok, val = results[i]
            if not ok:
                raise val
            if done:
                done(k + 1, items[i], val)
    finally:
        stop.set()
    return [r[1] for r in results]


def _ground_cell(res) -> dict:
    """One ground-range run's reported metrics (or why it stopped)."""
    if isinstance(res, str):
        return {"stopped": res}
    m = res.metrics
    hold = m["hard_stop"]
    return {"v_mm_per_s": round(m["locomotion"]["v_mm_per_s"], 1),
            "E_cont_max": m["E_cont_max"], "E_track_max": m["E_track_max"],
            "E_cont_channel": _worst_channel(m["E_cont"]),
            "E_track_channel": _worst_channel(m["E_track"]),
            "sigma": round(m["locomotion"]["sigma"], 3), "bit_exact": m["bit_exact"],
            "hard_stop_s": None if not hold else round(hold["held_s"], 4),
            **({"hard_stop": hold} if hold else {}),
            **({"tipped_over": m["tipped_over"]} if m.get("tipped_over") else {})}


def _ground(rng, grouped: list[dict], ground_res: dict) -> dict:
    """The ground-range document: the range, and per (gait, frequency) the metrics at the
    low end, the nominal floor (the controller run's own seed-0 realisation) and the high
    end."""
    rows = []
    for row in grouped:
        if row["mode"] != "closed-loop" or (ENDS[0], row["gait"], row["freq_Hz"]) not in ground_res:
            continue
        seed0 = next(x for x in row["seeds"] if x["seed"] == GROUND_SEED)
        nominal = {"v_mm_per_s": round(row["v_mm_per_s"], 1), "E_cont_max": seed0["E_cont_max"],
                   "E_track_max": seed0["E_track_max"], "sigma": round(row["sigma"], 3)}
        cells = {end: _ground_cell(ground_res[(end, row["gait"], row["freq_Hz"])]) for end in ENDS}
        rows.append({"gait": row["gait"], "freq_Hz": row["freq_Hz"], "seed": GROUND_SEED,
                     "low": cells["low"], "nominal": nominal, "high": cells["high"]})
    return {"range": rng.document(), "columns": list(COLUMNS), "metrics": list(GROUND_METRICS),
            "seed": GROUND_SEED, "judged": True, "rows": rows}


def _window_starts(t: np.ndarray, f: float) -> list[float]:
    """A long run's windows of the paper's 15 strides: from 0.2 s (the short runs'
    settling), from mid-run and at the run's end; those that do not fit are left out."""
    strides = int(MEASURE_STRIDES)
    last = math.floor(100 * (float(t[-1]) - strides / f - 2 * float(t[1] - t[0]))) / 100
    return [s for s in sorted({0.2, math.floor(100 * float(t[-1]) / 2) / 100, last})
            if s >= 0.2 and s + strides / f <= t[-1]]


def _estimate_windows(res) -> list[dict]:
    """Actuator and leg-tip E_est over the paper's 15 strides from 0.2 s (the short runs'
    settling), from mid-run and at the run's end (worst channel); windows that do not fit
    the run are left out."""
    tr, f = res.trajectory, res.spec.freq_Hz
    t = tr["t_s"]
    strides = int(MEASURE_STRIDES)
    tip, tip_hat = (tr[k].reshape(len(t), -1) for k in ("leg_xz_m", "leg_xz_hat_m"))
    windows = []
    for start in _window_starts(t, f):
        windows.append({
            "from_s": start,
            "E_est_max": round(float(window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], t, f,
                                                         start, strides).max()), 2),
            "E_est_leg_tip_max": round(float(window_cycle_metric(tip_hat, tip, tip, t, f, start,
                                                                 strides).max()), 2)})
    return windows


def _long_run(res, windows: list[dict]) -> dict:
    """The estimator experiment's long run: its ``windows`` (:func:`_estimate_windows`) and
    checks."""
    f = res.spec.freq_Hz
    m = res.metrics
    return {"gait": res.spec.gait, "freq_Hz": f, "seconds": res.spec.seconds,
            "ticks": m["ticks"], "bit_exact": m["bit_exact"],
            "first_mismatch": m["first_mismatch"], "windows": windows,
            "hard_stop": m["hard_stop"], "tipped_over": m.get("tipped_over")}


def _running_windows(res) -> list[dict]:
    """The running robot over a long run: E_cont, E_track and the actuators' E_est (worst
    channel, named) over the paper's 15 strides from 0.2 s, from mid-run and at the run's
    end; windows that do not fit the run are left out."""
    tr, f = res.trajectory, res.spec.freq_Hz
    t = tr["t_s"]
    strides = int(MEASURE_STRIDES)
    names = list(res.metrics["E_cont"])      # the channels, leg by leg (swing, lift)
    windows = []
    for start in _window_starts(t, f):
        w = {"from_s": start}
        for metric, q, r in (("E_cont", tr["q_hat_m"], tr["q_ref_m"]),
                             ("E_track", tr["q_m"], tr["q_ref_m"]),
                             ("E_est", tr["q_hat_m"], tr["q_m"])):   # the estimate on the move
            e = window_cycle_metric(q, r, r, t, f, start, strides)
            w[f"{metric}_max"] = round(float(e.max()), 2)
            w[f"{metric}_channel"] = names[int(e.argmax())]
        windows.append(w)
    return windows


def _long_running(res, windows: list[dict]) -> dict:
    """The running robot's long run: its ``windows`` (:func:`_running_windows`) and checks."""
    f = res.spec.freq_Hz
    m = res.metrics
    return {"gait": res.spec.gait, "freq_Hz": f, "seconds": res.spec.seconds, "seed": res.spec.seed,
            "ticks": m["ticks"], "bit_exact": m["bit_exact"], "dac_in_range": m["dac_in_range"],
            "first_mismatch": m["first_mismatch"], "windows": windows,
            "v_mm_per_s": round(m["locomotion"]["v_mm_per_s"], 1), "hard_stop": m["hard_stop"],
            "tipped_over": m.get("tipped_over")}


def _worst_channel(per_channel: dict) -> str:
    return max(per_channel, key=per_channel.get)


def _grouped(results) -> list[dict]:
    """One summary per (gait, frequency): the first seed's run, with every seed's E_cont,
    E_track and speed beside it; E_cont_max / E_track_max become the worst over the seeds,
    bit-exactness and DAC range hold for all of them."""
    groups: dict[tuple, list] = {}
    for res in results:
        groups.setdefault((res.spec.gait, res.spec.freq_Hz), []).append(res)
    out = []
    for rs in groups.values():
        row = _summary(rs[0])
        if "E_cont" in rs[0].metrics:   # a controller run: judged on the worst seed
            row["seeds"] = [{"seed": r.spec.seed, "E_cont_max": r.metrics["E_cont_max"],
                             "E_cont_by_actuator": r.metrics["E_cont_by_actuator"],
                             "E_cont_channel": _worst_channel(r.metrics["E_cont"]),
                             "E_track_max": r.metrics["E_track_max"],
                             "E_track_channel": _worst_channel(r.metrics["E_track"]),
                             "v_mm_per_s": r.metrics["locomotion"]["v_mm_per_s"]} for r in rs]
            e = sorted(x["E_cont_max"] for x in row["seeds"])
            row["E_cont_max"], row["E_cont_median"] = e[-1], e[len(e) // 2]
            row["E_track_max"] = max(x["E_track_max"] for x in row["seeds"])
            row["E_cont_by_actuator"] = {k: max(x["E_cont_by_actuator"][k] for x in row["seeds"])
                                         for k in ("swing", "lift")}
        holds = [dict(r.metrics["hard_stop"], seed=r.spec.seed) for r in rs if r.metrics["hard_stop"]]
        row["hard_stop"] = max(holds, key=lambda h: h["held_s"]) if holds else None  # the longest
        tips = [dict(r.metrics["tipped_over"], seed=r.spec.seed) for r in rs
                if r.metrics.get("tipped_over")]
        row["tipped_over"] = min(tips, key=lambda x: x["t_s"]) if tips else None   # the first
        row["ticks"] = sum(r.metrics["ticks"] for r in rs)
        row["bit_exact"] = all(r.metrics["bit_exact"] for r in rs)
        row["dac_in_range"] = all(r.metrics["dac_in_range"] for r in rs)
        row["mismatched_ticks"] = sum(r.metrics["mismatched_ticks"] for r in rs)
        out.append(row)
    return out


def long_run_over_bound(doc: dict | None) -> list[str]:
    """One line per long-run figure beyond its bound (the whole robot's long-run part of
    the verdict): the last window's actuator and leg-tip E_est, and its rise over the
    first window's."""
    lr = (doc or {}).get("long_run") or {}
    w = lr.get("windows") or []
    if len(w) < 2:
        return []
    b = (doc.get("bounds") or {}).get("long_run") or {
        "E_est": LONG_RUN_E_EST_BOUND, "E_est_leg_tip": LONG_RUN_TIP_BOUND, "drift_pp": LONG_RUN_DRIFT_PP}
    first, last = w[0], w[-1]
    where = f"E_est.whole.long_run.{lr['freq_Hz']:g}Hz.from_{last['from_s']:g}s"
    out = []
    if last["E_est_max"] > b["E_est"]:
        out.append(f"{where} = {last['E_est_max']:.2f} % > {b['E_est']:g} % "
                   f"(by {last['E_est_max'] - b['E_est']:.2f} points)")
    if last["E_est_leg_tip_max"] > b["E_est_leg_tip"]:
        out.append(f"{where}.leg_tip = {last['E_est_leg_tip_max']:.2f} % > {b['E_est_leg_tip']:g} % "
                   f"(by {last['E_est_leg_tip_max'] - b['E_est_leg_tip']:.2f} points)")
    rise = last["E_est_max"] - first["E_est_max"]
    if rise > b["drift_pp"]:
        out.append(f"{where} rose {rise:.2f} points over the window from {first['from_s']:g} s "
                   f"(> {b['drift_pp']:g}: the estimate drifts)")
    return out


def _judged_runs(doc: dict | None) -> list[tuple[dict, str]]:
    """Every whole-robot experiment the verdict judges, with its name in the verdict's
    lines: the estimator experiments and the long run, and the running robot (every
    controller seed, the long running runs and the ground range's ends)."""
    if not doc:
        return []
    runs = [r for r in doc.get("runs") or [] if r.get("mode") in ("estimator", "closed-loop")]
    lr = doc.get("long_run")
    if lr:
        runs.append({**lr, "mode": "estimator", "long": True})
    runs += [{**r, "mode": "closed-loop", "long": True} for r in doc.get("long_running") or []]
    runs += [{**cell, "mode": "closed-loop", "gait": row["gait"], "freq_Hz": row["freq_Hz"],
              "seed": row["seed"], "end": end} for row, end, cell in _ground_ends(doc)]
    out = []
    for r in runs:
        if r["mode"] == "closed-loop":
            what = (f"{r['gait']}.{r['freq_Hz']:g}Hz" + (".long_run" if r.get("long") else "")
                    + (f".ground_{r['end']}" if r.get("end") else ""))
        elif r.get("long"):
            what = f"long_run.{r['freq_Hz']:g}Hz"
        else:
            what = f"estimator.{r['freq_Hz']:g}Hz"
        out.append((r, what))
    return out


def hard_stop_over_limit(doc: dict | None) -> list[str]:
    """One line per whole-robot experiment that held an actuator past its hard stop for
    longer than the HARD_STOP_LIMIT_S a ``hamrgen run`` refuses: the estimator experiments
    and the long run (a leg pressed on its stop is no experiment of the estimate) and the
    running robot (every controller seed, and the ground range's ends: a leg on its stop is
    not tracking; issue 23)."""
    out = []
    for r, what in _judged_runs(doc):
        h = r.get("hard_stop")
        if not h or h["held_s"] <= HARD_STOP_LIMIT_S + 1e-12:
            continue
        seed = f", seed {h.get('seed', r.get('seed'))}" if r["mode"] == "closed-loop" else ""
        out.append(f"hard_stop.whole.{what} = {1e3 * h['held_s']:.1f} ms > "
                   f"{1e3 * HARD_STOP_LIMIT_S:g} ms ({h['channel']} held past its hard stop "
                   f"from t = {h['start_s']:.3f} s{seed})")
    return out


def tipped_over_lines(doc: dict | None) -> list[str]:
    """One line per judged whole-robot experiment in which the robot tipped over
    (:func:`hamrgen.plant.tipping.tipped_over`: its centre of mass past its feet). A robot
    on its chassis is not running, and what a run measures after it is of that robot: the
    line names the time, so that a figure of a later window is not read as drift."""
    out = []
    for r, what in _judged_runs(doc):
        tip = r.get("tipped_over")
        if not tip:
            continue
        seed = tip.get("seed", r.get("seed"))
        who = f"seed {seed}: " if seed is not None and r["mode"] == "closed-loop" else ""
        out.append(f"tipped.whole.{what} = at {tip['t_s']:.2f} s ({who}over its {tip['edge']} "
                   f"edge, tilted {tip['tilt_deg']:.1f} deg against the {tip['limit_deg']:.1f} "
                   f"deg that takes its centre of mass past its feet"
                   + ("" if tip.get("upright_at_end", False) else "; still over at the end")
                   + ")")
    return out


def running_robot_over_bound(doc: dict | None) -> list[str]:
    """One line per running-robot figure beyond its bound (issue 23: the paper's hardware
    bound, E_cont <= 16 % on the ground, for the trot and the pronk at every stride
    frequency): per gait and frequency the worst channel's E_cont (the estimate against the
    reference, the paper's figure) and E_track (the truth against it), each the worst over
    the controller seeds, named with its channel and seed. A document from before
    ``E_track`` was judged (no ``bounds.E_track``) judges E_cont alone. The long running
    runs (``long_running``: each gait at the middle stride frequency over LONG_RUN_S) are
    judged on the same bounds over their last 15 strides: a gait or estimate that drifts
    shows there; and so is their estimate (the actuators' E_est, like the estimator
    experiment's long run: at most LONG_RUN_E_EST_BOUND over the last window and
    LONG_RUN_DRIFT_PP above the first). So are the ground range's runs (``ground_range``,
    seed 0: the floor at each end of its plausible range, issue 23's acceptance); one that
    stopped (the body went unstable) fails as ``stopped``."""
    if not doc:
        return []
    b = doc.get("bounds") or {}
    bounds = {"E_cont": b.get("E_cont", E_CONT_BOUND)}
    if "E_track" in b:
        bounds["E_track"] = b["E_track"]
    out = []
    for r in doc.get("runs") or []:
        if r.get("mode") != "closed-loop":
            continue
        for metric, bound in bounds.items():
            val = r.get(f"{metric}_max")
            if val is None or val <= bound:
                continue
            seeds = r.get("seeds") or []
            worst = max(seeds, key=lambda x: x.get(f"{metric}_max", 0.0), default={})
            channel = worst.get(f"{metric}_channel")
            at = f".{channel.split('.')[-1]}" if channel else ""
            who = (f"; {channel}, seed {worst['seed']}, the worst of {len(seeds)}" if channel else "")
            out.append(f"{metric}.whole.{r['gait']}.{r['freq_Hz']:g}Hz{at} = {val:.2f} % > "
                       f"{bound:g} % (by {val - bound:.2f} points{who})")
    lb = b.get("long_run") or {"E_est": LONG_RUN_E_EST_BOUND, "drift_pp": LONG_RUN_DRIFT_PP}
    for r in doc.get("long_running") or []:     # the window that sees drift: the run's last
        w = (r.get("windows") or [None])[-1]
        if not w or len(r["windows"]) < 2:
            continue
        where = f"whole.{r['gait']}.{r['freq_Hz']:g}Hz.from_{w['from_s']:g}s"
        of = f"seed {r['seed']}, the last 15 strides of {r['seconds']:g} s"
        tip = r.get("tipped_over")
        if tip and tip["t_s"] < w["from_s"] + MEASURE_STRIDES / r["freq_Hz"]:
            of += f", after the robot tipped over at {tip['t_s']:.2f} s"
        for metric, bound in bounds.items():
            val, channel = w[f"{metric}_max"], w[f"{metric}_channel"]
            if val > bound:
                out.append(f"{metric}.{where}.{channel.split('.')[-1]} = {val:.2f} % > {bound:g} % "
                           f"(by {val - bound:.2f} points; {channel}, {of})")
        if "E_est_max" in w:   # the running robot's estimate, judged like the long run's
            val, channel = w["E_est_max"], w["E_est_channel"]
            rise = val - r["windows"][0]["E_est_max"]
            if val > lb["E_est"]:
                out.append(f"E_est.{where}.{channel.split('.')[-1]} = {val:.2f} % > "
                           f"{lb['E_est']:g} % (by {val - lb['E_est']:.2f} points; {channel}, {of})")
            if rise > lb["drift_pp"]:
                out.append(f"E_est.{where}.{channel.split('.')[-1]} rose {rise:.2f} points over "
                           f"the window from {r['windows'][0]['from_s']:g} s (> {lb['drift_pp']:g}: "
                           f"the estimate drifts; {channel}, {of})")
    for row, end, cell in _ground_ends(doc):     # the same bounds on the floor's plausible ends
        where = f"{row['gait']}.{row['freq_Hz']:g}Hz.ground_{end}"
        if "stopped" in cell:
            out.append(f"E_cont.whole.{where} = stopped (seed {row['seed']}, the floor's {end} "
                       f"end: {cell['stopped']})")
            continue
        for metric, bound in bounds.items():
            val, channel = cell.get(f"{metric}_max"), cell.get(f"{metric}_channel")
            if val is None or val <= bound:
                continue
            at = f".{channel.split('.')[-1]}" if channel else ""
            who = f"{channel}, " if channel else ""
            out.append(f"{metric}.whole.{where}{at} = {val:.2f} % > {bound:g} % (by "
                       f"{val - bound:.2f} points; {who}seed {row['seed']}, the floor's {end} end)")
    return out


def _ground_ends(doc: dict) -> list[tuple[dict, str, dict]]:
    """(row, end, cell) of every judged ground-range run (documents from before the range
    was judged, ``judged`` False, give none)."""
    g = doc.get("ground_range") or {}
    if not g.get("judged"):
        return []
    return [(row, end, row[end]) for row in g.get("rows") or [] for end in ENDS if end in row]


__all__ = ["WholeValidation", "hard_stop_over_limit", "tipped_over_lines", "running_robot_over_bound", "E_TRACK_BOUND", "validate_whole", "E_EST_TIP_BOUND",
           "E_CONT_BOUND", "LONG_RUN_S", "LONG_RUN_E_EST_BOUND", "LONG_RUN_TIP_BOUND", "LONG_RUN_DRIFT_PP", "long_run_over_bound",
           "CONTROLLER_SEEDS", "GROUND_SEED", "GROUND_METRICS"]
