"""Tuning chosen for the robot: a search against the float loop's validation metrics.

What is searched, what is derived (docs/design.md, "Tuning"):

* ``process_noise_scale`` (the multiplier of the identified W^p that trades drift in air
  against tracking in contact) and ``k_p`` (the LQR position weight) are **searched**:
  first the process-noise scale over ``PROCESS_NOISE_GRID`` with k_p at its nominal
  value (Bryson's rule, :func:`hamrgen.design.pipeline.nominal_k_p`), then k_p over
  ``K_P_FACTORS`` times that nominal (at and below it) with the chosen scale: a fixed
  budget of
  ``len(PROCESS_NOISE_GRID) + len(K_P_FACTORS) - 1`` evaluations. The k_p step's new
  candidates at the nominal scale run in the process-noise batch's idle slots (5 on 2
  cores leave one), so when the scale stays nominal the k_p step costs no time.
* A candidate replaces the current choice only when it beats it by more than
  ``SEARCH_MARGIN`` (the objective's noise between realisations).
* The objective of a candidate is its worst margin: the largest ratio of a validation
  metric (E_est and E_cont, swing and lift, air and contact, every gait and frequency of
  the reference set, worst leg) to its bound (the paper's hardware figures,
  :data:`hamrgen.sil.experiments.BOUNDS`). Lower is better; a tie keeps the earlier
  candidate. Every candidate runs the same experiments on the same noise seed, so the
  search is deterministic for a seed; candidates are evaluated in parallel on the
  machine's cores.
* The process-noise choice is also run over a **drift window** (DRIFT_FRACTION of the
  filter's slowest error mode, :func:`drift_window`), judged like a long run; a choice
  whose estimate drifts gives way to the next best candidate that holds.
* ``k_d`` is derived from k_p and the loop period (:func:`hamrgen.design.pipeline.resolve`).
* ``innovation_gate_V`` is **derived** from the innovation statistics: ``GATE_MARGIN``
  times the largest innovation of any transmission over the chosen candidate's nominal
  experiments (run with the gate open), so that nominal operation never gates and a
  stuck, railed or glitching ADC does.
* When the choice still fails its bounds (objective > 1), k_p is also tried at
  ``K_P_STIFFER`` times its nominal value, best first; a stiffer candidate is taken only
  when it beats the choice by ``SEARCH_MARGIN`` and its compiled core, with its own
  derived gate and recovery duration, recovers from the fault campaign at every stride
  phase (a stiffer loop on an estimate with a 20 s error mode can fail to: docs/design.md).
* ``recovery_s`` is **derived** from the chosen gate and the recovery filter's slowest
  error mode (:func:`hamrgen.design.pipeline.derived_recovery_s`).

An option given explicitly is used as given and skips its part of the search.
"""

from __future__ import annotations

import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.codegen.firmware import generate
from hamrgen.codegen.floatloop import FloatLoop
from hamrgen.design.pipeline import (Design, DesignOptions, ReferenceSet, derived_k_d,
                                     derived_recovery_s, design, error_time_constant_ticks,
                                     resolve)
from hamrgen.ident.identification import Identification
from hamrgen.sil import faults
from hamrgen.plant.drives import MEASURE_CYCLES, SETTLE_CYCLES
from hamrgen.sil.experiments import (BOUNDS, LONG_RUN_BOUNDS, channel_pair, cycle_metric,
                                     run_experiments)

PROCESS_NOISE_GRID = (1e6, 1e7, 1e8, 1e9, 1e10)
#: k_p is searched at and below its nominal value only. Stiffer gains score better on the
#: nominal metrics but can break fault recovery, which the objective does not see: before
#: anchoring, on the default robot k_p = 3.16e11 left a 20 ms ADC noise burst unrecovered
#: after 60 s, and dropped ticks took 22-54 s, against 14 ms at the nominal 1e11. With
#: anchoring 3.16e11 recovers within 21 ms and 1e12 still does not (38-57 s), and the
#: running robot gains nothing from 3.16e11 (docs/design.md, "Why k_p stops at its nominal
#: value"): stiffer gains stay behind the fault check below.
K_P_FACTORS = (10 ** -0.5, 1.0)
#: Stiffer k_p, tried only when the design at the search's choice fails its bounds, and
#: accepted only when the compiled core recovers from every fault of the recovery check
#: at every stride phase (:func:`hamrgen.sil.faults.recovery_check`).
K_P_STIFFER = (10 ** 0.25, 10 ** 0.5)
#: The gate's margin over the largest nominal innovation: nominal operation never gates,
#: and a stuck or railed channel is caught early (on the default robot a stuck V^m peaks
#: at 22 % tracking error with 1.6 x, 79 % with 2 x: docs/design.md, "Tuning").
GATE_MARGIN = 1.6
#: A candidate replaces the current choice only when its objective is lower by more than
#: this fraction: between noise realisations the objective moves by a few percent, so a
#: smaller gain is noise, not a better design.
SEARCH_MARGIN = 0.02
SEED = 11
#: Noise realisations per experiment: one 15-cycle trial's E_cont moves by a point or two
#: between realisations, more than the candidates differ; the mean of several does not.
REPLICAS = 4

#: The drift window (issue 23). The search's metrics see a run's first second, and the
#: estimate's position offset is its slowest error mode (16-22 s on the default robot): a
#: process-noise scale whose estimate drifts scores as well there as one whose does not. So
#: the search's choice also runs the estimator experiments in air and in contact at the
#: slowest stride frequency for DRIFT_FRACTION of that mode's time constant (an offset the
#: filter lets grow has reached 1 - e^(-1/4) = 22 % of where it goes), judged like a long
#: run (LONG_RUN_BOUNDS) over their last 15 strides against their first; a choice that
#: fails gives way to the next best candidate that passes.
DRIFT_FRACTION = 0.25
DRIFT_MAX_S = 30.0

Progress = Callable[[str], None]


class _InnovationLoop(FloatLoop):
    """The float loop, keeping the largest innovation it has seen."""

    max_innovation_V = 0.0
    RECORD = ("inn0", "inn1")

    def observe(self, records: dict[str, np.ndarray]) -> None:
        # as step's max(m, tick's max) tick by tick: a tick whose max is NaN is passed over
        per_tick = np.abs(np.stack([records[n] for n in self.RECORD])).max(axis=(0, 2, 3))
        per_tick = per_tick[~np.isnan(per_tick)]
        if per_tick.size:
            self.max_innovation_V = max(self.max_innovation_V, float(per_tick.max()))

    def step(self, *args, **kwargs):
        out = super().step(*args, **kwargs)
        inn = np.abs(np.stack([self.sig["inn0"], self.sig["inn1"]]))
        self.max_innovation_V = max(self.max_innovation_V, float(inn.max()))
        return out


def evaluate(des: Design) -> dict:
    """The float loop's validation metrics of ``des`` (every experiment of the reference
    set, batched per frequency), its worst margin and its largest innovation."""
    gaits = des.reference_set.gaits
    conditions = [(c, g) for g in (None, *gaits) for c in (False, True)]
    metrics: dict = {"E_est": {}, "E_cont": {}}
    worst, where, max_inn = 0.0, "", 0.0
    for f in des.reference_set.freqs_Hz:
        batch = [cond for cond in conditions for _ in range(REPLICAS)]
        loop = _InnovationLoop.of(des, len(batch))
        runs = run_experiments(des, f, batch, SEED, loop)
        max_inn = max(max_inn, loop.max_innovation_V)
        for i, (contact, gait) in enumerate(conditions):
            group = runs[i * REPLICAS:(i + 1) * REPLICAS]
            env = "contact" if contact else "air"
            if gait is None:
                name = "E_est"
                val = channel_pair(np.mean([cycle_metric(r.q_hat, r.q, r.q, r.t_s, f)
                                            for r in group], axis=0))
                path = (name, env, f"{f:g}")
            else:
                name = "E_cont"
                val = channel_pair(np.mean([cycle_metric(r.q_hat, r.q_ref, r.q_ref, r.t_s, f)
                                            for r in group], axis=0))
                path = (name, env, gait, f"{f:g}")
            node = metrics
            for p in path[:-1]:
                node = node.setdefault(p, {})
            node[path[-1]] = val
            for side, v in val.items():
                ratio = v / BOUNDS[name][env][side]
                if ratio > worst:
                    worst, where = ratio, ".".join(path) + f".{side} = {v:.2f} %"
    return {"objective": worst, "worst": where, "max_innovation_V": max_inn, "metrics": metrics}


def drift_window(des: Design) -> dict:
    """The estimator experiments of ``des`` (float loop, air and contact, one realisation)
    at its slowest stride frequency over the drift window (DRIFT_FRACTION of the slowest
    error mode's time constant of its filters): E_est over the first 15 strides after
    settling and the last 15, swing / lift, and whether it holds LONG_RUN_BOUNDS."""
    f = min(des.reference_set.freqs_Hz)
    tau_s = max(error_time_constant_ticks(e) for e in des.estimators) * des.robot.period_s
    seconds = min(max(DRIFT_FRACTION * tau_s, (SETTLE_CYCLES + 2 * MEASURE_CYCLES) / f), DRIFT_MAX_S)
    last = int(np.floor(seconds * f)) - MEASURE_CYCLES      # the last window's first stride
    runs = run_experiments(des, f, [(False, None), (True, None)], SEED, settle_cycles=last)
    windows, worst, where = {}, 0.0, ""
    for env, r in zip(("air", "contact"), runs):
        first = channel_pair(cycle_metric(r.q_hat, r.q, r.q, r.t_s, f))
        end = channel_pair(cycle_metric(r.q_hat, r.q, r.q, r.t_s, f, settle_cycles=last))
        windows[env] = {"first": first, "last": end}
        for side in ("swing", "lift"):
            for ratio, text in ((end[side] / LONG_RUN_BOUNDS["E_est"],
                                 f"E_est.{env}.{f:g}.{side} = {end[side]:.2f} % from "
                                 f"{last / f:g} s"),
                                ((end[side] - first[side]) / LONG_RUN_BOUNDS["drift_pp"],
                                 f"E_est.{env}.{f:g}.{side} rose {end[side] - first[side]:+.2f} "
                                 f"points by {last / f:g} s")):
                if ratio > worst:
                    worst, where = ratio, text
    return {"freq_Hz": f, "seconds": round((last + MEASURE_CYCLES) / f, 2),
            "error_time_constant_s": round(float(tau_s), 2), "from_s": round(last / f, 2),
            "windows": windows, "objective": float(worst), "worst": where, "ok": bool(worst <= 1.0)}


def _evaluate(args: tuple[Identification, DesignOptions, ReferenceSet, Design]) -> dict:
    ident, opts, refset, base = args
    return evaluate(design(ident, opts, refset, reuse=base))


def _run(jobs: list, workers: int) -> list[dict]:
    if not jobs:
        return []
    if workers <= 1 or len(jobs) == 1:
        return [_evaluate(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        return list(pool.map(_evaluate, jobs))


def tune(ident: Identification, options: DesignOptions, reference_set: ReferenceSet,
         base: Design | None = None, progress: Progress | None = None,
         workers: int | None = None) -> tuple[DesignOptions, dict]:
    """Resolve ``options``' automatic values for ``ident`` (module docstring); returns
    the options to design with (every value a number) and the record of the choice."""
    say = progress or (lambda s: None)
    workers = workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    if not reference_set.gaits or not reference_set.freqs_Hz:
        opts, sources = resolve(ident, options, reference_set)
        return opts, {"sources": sources, "search": [], "note": "no references: nominal values"}
    nominal, sources = resolve(ident, replace(options, innovation_gate_V=options.innovation_gate_V
                                              or float("inf")), reference_set)
    base = base or design(ident, nominal, reference_set, progress=progress)
    record: list[dict] = []
    evaluated: list[tuple[DesignOptions, dict]] = []

    def search(name: str, cands: list[DesignOptions],
               ahead: tuple[str, list[DesignOptions]] = ("", [])) -> DesignOptions:
        """Evaluate the candidates not yet evaluated; the best of ``cands`` wins.
        ``ahead``: a later step's name and candidates, evaluated in the same batch (a
        slot the batch would leave idle) and recorded under that step."""
        new = [(name, c) for c in cands if all(c != e for e, _ in evaluated)]
        new += [(ahead[0], c) for c in ahead[1]
                if all(c != e for e, _ in evaluated) and all(c != d for _, d in new)]
        if new:
            extra = sum(1 for n, _ in new if n != name)
            say(f"tuning: {name}, {len(new) - extra} candidates"
                + (f" (and {extra} of {ahead[0]}, ahead)" if extra else "")
                + f" on {min(workers, len(new))} cores")
        else:
            say(f"tuning: {name}: evaluated ahead, beside an earlier step")
        for (step, c), r in zip(new, _run([(ident, c, reference_set, base) for _, c in new], workers)):
            evaluated.append((c, r))
            record.append({"searched": step, "k_p": c.k_p, "k_d": c.k_d,
                           "process_noise_scale": c.process_noise_scale,
                           "objective": r["objective"], "worst": r["worst"],
                           "max_innovation_V": r["max_innovation_V"]})
        scores = [next(r["objective"] for e, r in evaluated if e == c) for c in cands]
        best = min(range(len(cands)), key=lambda i: (scores[i], i))
        if chosen in cands and scores[best] > (1 - SEARCH_MARGIN) * scores[cands.index(chosen)]:
            return chosen
        return cands[best]

    def with_k_p(k_p: float) -> DesignOptions:
        k_d = options.k_d if options.k_d is not None else derived_k_d(k_p, ident.robot)
        return replace(chosen, k_p=k_p, k_d=k_d)

    chosen = nominal
    drift: list[dict] = []
    if options.process_noise_scale is None:
        cands = [replace(chosen, process_noise_scale=v) for v in PROCESS_NOISE_GRID]
        # the k_p step's candidates at the nominal scale ride along where the batch leaves
        # a core idle (5 candidates on 2 cores); the search keeps the nominal scale unless
        # another beats it by SEARCH_MARGIN, and then the k_p step finds them evaluated
        slots = -len(cands) % max(workers, 1)
        ahead = ([c for c in (with_k_p(nominal.k_p * f) for f in K_P_FACTORS)
                  if c not in cands][:slots] if options.k_p is None else [])
        searched = search("process_noise_scale", cands, ("k_p", ahead))
        sources["process_noise_scale"] = "search"
        # the drift window: the choice first, then the others best first
        score = lambda c: next(r["objective"] for e, r in evaluated if e == c)  # noqa: E731
        for c in [searched] + sorted((c for c in cands if c != searched), key=score):
            say(f"tuning: drift window of process_noise_scale = {c.process_noise_scale:g}")
            d = drift_window(design(ident, c, reference_set, reuse=base))
            drift.append({"process_noise_scale": c.process_noise_scale, **d})
            if d["ok"]:
                chosen = c
                break
        else:   # none holds: the search's choice stays, and the verdict's long run judges it
            chosen = searched
    if chosen.process_noise_scale != nominal.process_noise_scale:
        # the candidates run ahead were at the nominal scale: recorded, but not the k_p step's
        for r in record:
            if r["searched"] == "k_p":
                r["searched"] = "k_p (ahead, at a scale not chosen)"
    if options.k_p is None:
        chosen = search("k_p", [with_k_p(nominal.k_p * f) for f in K_P_FACTORS])
        sources["k_p"] = "search"
        current = next(r for e, r in evaluated if e == chosen)
        # only a failing E_cont can gain from a stiffer loop: E_est is judged with L = 0
        if current["objective"] > 1.0 and current["worst"].startswith("E_cont"):
            stiffer = [with_k_p(nominal.k_p * f) for f in K_P_STIFFER]
            search("k_p (stiffer, fault-checked)", stiffer)
            ranked = sorted(stiffer, key=lambda c: next(r["objective"] for e, r in evaluated if e == c))
            for c in ranked:
                r = next(r for e, r in evaluated if e == c)
                if r["objective"] > (1 - SEARCH_MARGIN) * current["objective"]:
                    break
                say(f"tuning: fault recovery of k_p = {c.k_p:.3g}")
                check = _recovery_check(ident, c, r, options, reference_set, base)
                record.append({"searched": "k_p (fault check)", "k_p": c.k_p, "k_d": c.k_d,
                               "process_noise_scale": c.process_noise_scale,
                               "objective": r["objective"], "worst": r["worst"],
                               "max_innovation_V": r["max_innovation_V"], "fault_check": check})
                if check["ok"]:
                    chosen = c
                    break
    best = next((r for e, r in evaluated if e == chosen), None)
    if options.innovation_gate_V is None:
        max_inn = best["max_innovation_V"] if best else evaluate(
            design(ident, chosen, reference_set, reuse=base))["max_innovation_V"]
        gate = float(GATE_MARGIN * max_inn)
        chosen = replace(chosen, innovation_gate_V=gate)
        sources["innovation_gate_V"] = "derived"
        derivation = {"max_nominal_innovation_V": max_inn, "margin": GATE_MARGIN}
    else:
        derivation = {}
    rec_derivation: dict = {}
    if options.recovery_s is None:
        rec_s, rec_derivation = derived_recovery_s(ident, chosen.innovation_gate_V,
                                                   chosen.recovery_process_noise_scale)
        chosen = replace(chosen, recovery_s=rec_s)
        sources["recovery_s"] = "derived"
    return chosen, {"sources": sources, "search": record, "drift": drift,
                    "objective": "max over E_est, E_cont of metric / bound (worst leg)",
                    "chosen_objective": best["objective"] if best else None,
                    "chosen_worst": best["worst"] if best else None,
                    "gate": derivation, "recovery": rec_derivation, "seconds": round(time.perf_counter() - t0, 1)}


def _recovery_check(ident: Identification, cand: DesignOptions, result: dict,
                    options: DesignOptions, reference_set: ReferenceSet, base: Design) -> dict:
    """The fault campaign's recovery (compiled core, every stride phase) of candidate
    ``cand`` with the gate and recovery duration it would get."""
    gate = options.innovation_gate_V or float(GATE_MARGIN * result["max_innovation_V"])
    rec_s = options.recovery_s or derived_recovery_s(ident, gate, cand.recovery_process_noise_scale)[0]
    des = design(ident, replace(cand, innovation_gate_V=gate, recovery_s=rec_s), reference_set,
                 reuse=base)
    if f"{faults.CHECK_GAIT}-{faults.FREQ_HZ:g}Hz" not in des.references:
        return {"ok": False, "worst_ms": None,
                "worst": f"no {faults.CHECK_GAIT} reference at {faults.FREQ_HZ:g} Hz to run the faults on"}
    with tempfile.TemporaryDirectory(prefix="hamrgen-tune-") as tmp:
        fw = generate(des, Path(tmp) / "fw", gaits=(faults.CHECK_GAIT,)).compile()
        return faults.recovery_check(des, fw.core, fw.library)


def tuned_design(ident: Identification, options: DesignOptions = DesignOptions(),
                 reference_set: ReferenceSet = ReferenceSet(), say: Progress | None = None,
                 reuse: Design | None = None) -> Design:
    """The design of ``ident`` with its automatic options chosen for the robot (the
    module docstring); the search's record is in ``Design.tuning``."""
    base = design(ident, options, reference_set, progress=say, reuse=reuse)
    if options.resolved:
        return base
    chosen, record = tune(ident, options, reference_set, base, progress=say)
    return design(ident, chosen, reference_set, progress=say, reuse=base, tuning=record,
                  requested=options)
