"""The stop guard's references, chosen from the robot's own runs (``stop_guard = "auto"``,
the default; docs/design.md, "The guard chosen from the robot's runs").

A lift held past its hard stop is a landing's, and only a reference whose body flies (a
part of the stride with no leg down, :func:`hamrgen.design.stance.supported_fraction`
below 1) lands. Each such reference runs on the whole robot under the paper's law, with
the compiled firmware, on the seeds and in the window the verdict judges
(:data:`CONTROLLER_SEEDS`, the run's own window). One whose worst seed holds a lift past
its stop for longer than a run allows (:data:`HARD_STOP_LIMIT_S`, the verdict's 10 ms)
runs again with the guard on its lifts, and keeps it where no seed then holds any stop so
long and the worst seed's E_track (the worst channel's) is lower. Nothing here is tuned:
the limit is the verdict's, the comparison the verdict's metric, and a reference the
guard does not help keeps the law. A guarded run that goes unstable (or a guarded core
that cannot be generated) keeps the law; so does a law run that goes unstable, which
leaves nothing to compare with (the verdict's own run then fails). The choice and its evidence are recorded in
``Design.tuning["stop_guard_choice"]`` and the build's report.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

from hamrgen.design.pipeline import STOP_GUARD_AUTO, Design, design
from hamrgen.design.stance import supported_fraction
from hamrgen.errors import CodegenError
from hamrgen.plant.whole_robot import UnstableError
from hamrgen.sil.store import firmware
from hamrgen.whole.run import HARD_STOP_LIMIT_S, RunSpec, run
from hamrgen.whole.validation import CONTROLLER_SEEDS, WORKERS, parallel_map

RULE = ("a flying reference whose run under the law holds a lift past its hard stop over "
        f"{HARD_STOP_LIMIT_S * 1e3:g} ms on a seed, where the guarded runs hold no stop that long "
        "and the worst seed tracks better")


def _trial(des: Design, fw, key: str, seed: int, seconds: float | None) -> dict:
    """One run of reference ``key``: the lifts' longest hold past a stop and any actuator's
    (ms), the worst channel's E_track (%), or the reason the run went unstable."""
    ref = des.references[key]
    try:
        r = run(des, RunSpec(ref.spec.gait, ref.spec.freq_Hz, seconds=seconds, seed=seed), fw=fw,
                allow_hard_stop=True, check_twin=False)
    except UnstableError as exc:
        return {"failed": f"seed {seed}: {str(exc).splitlines()[0]}"}
    hold = r.metrics["hard_stop"]
    return {"hold_ms": round(float(r.metrics["hard_stop_lift_s"]) * 1e3, 2),
            "any_hold_ms": round(float(hold["held_s"]) * 1e3, 2) if hold else 0.0,
            "E_track": round(float(r.metrics["E_track_max"]), 2)}


def _worst(runs: list[dict]) -> dict:
    """The worst of a reference's seeds: the longest holds and the largest E_track of the
    runs that ran, and the first failure."""
    ran = [r for r in runs if "failed" not in r]
    out: dict = {}
    if ran:
        out = {"hold_ms": max(r["hold_ms"] for r in ran),
               "any_hold_ms": max(r["any_hold_ms"] for r in ran),
               "E_track": max(r["E_track"] for r in ran)}
    failed = next((r["failed"] for r in runs if "failed" in r), None)
    if failed:
        out["failed"] = failed
    return out


def choose_stop_guard(des: Design, progress: Callable[[str], None] | None = None,
                      cache: Path | None = None, seconds: float | None = None,
                      seeds: tuple[int, ...] = CONTROLLER_SEEDS) -> Design:
    """``des`` with the stop guard on the lifts of the references that need it and that it
    helps, when ``des`` was asked for ``stop_guard = "auto"`` and not chosen yet; else
    ``des`` itself. ``cache``: the compiled cores' folder (default: the run cache);
    ``seconds``: each run's length (None: the run's default, settle + 15 strides);
    ``seeds``: the realisations (default: the verdict's)."""
    asked = des.requested or des.options
    if asked.stop_guard != STOP_GUARD_AUTO or "stop_guard_choice" in des.tuning \
            or des.options.stop_guard != "off":
        return des
    if not seeds:
        raise ValueError("choose_stop_guard: give at least one seed")
    say = progress or (lambda s: None)
    record: dict = {"rule": RULE, "seeds": list(seeds), "limit_ms": HARD_STOP_LIMIT_S * 1e3,
                    "trials": {}, "references": []}

    def chosen(out: Design, why: str) -> Design:
        sources = {**out.tuning.get("sources", {}), "stop_guard": why, "stop_guard_refs": why}
        return dataclasses.replace(out, tuning={**out.tuning, "sources": sources,
                                                "stop_guard_choice": record})

    if "body" not in des.robot.data:
        record["note"] = "the robot description has no [body]: nothing lands"
        return chosen(des, "auto: the law (no [body] to run)")
    flying = [k for k in sorted(des.references) if supported_fraction(des.references[k]) < 1.0]
    if not flying:
        record["note"] = "no reference's body flies: nothing lands"
        return chosen(des, "auto: the law (no reference lands)")
    jobs = [(k, s) for k in flying for s in seeds]

    def trials(d: Design, keys: list[str]) -> dict[str, dict]:
        try:
            fw = firmware(d, cache, say)
        except CodegenError as exc:     # a core that cannot be generated: no run to judge
            return {k: {"failed": f"the core: {str(exc).splitlines()[0]}"} for k in keys}
        todo = [(k, s) for k, s in jobs if k in keys]
        got = parallel_map(lambda job: _trial(d, fw, job[0], job[1], seconds), todo, WORKERS)
        return {k: _worst([g for (kk, _), g in zip(todo, got) if kk == k]) for k in keys}

    say(f"design: the stop guard's references, from runs of {', '.join(flying)} under the law "
        f"(seeds {', '.join(map(str, seeds))})")
    law = trials(des, flying)
    held = []
    for k in flying:
        w = law[k]
        record["trials"][k] = {"law_" + n: v for n, v in w.items()}
        # a law run that went unstable leaves nothing to compare the guard with: the law
        # stays (and the verdict's own run of that seed then fails)
        if "failed" not in w and w["hold_ms"] > HARD_STOP_LIMIT_S * 1e3 + 1e-9:
            held.append(k)
    if not held:
        return chosen(des, "auto: the robot's runs (none held a lift past its stop over "
                           f"{HARD_STOP_LIMIT_S * 1e3:g} ms)")
    opts = dataclasses.replace(des.options, stop_guard="lift", stop_guard_refs=tuple(held))
    guarded = design(des.identification, opts, des.reference_set, reuse=des,
                     tuning=des.tuning, requested=asked)
    say(f"design: the same runs of {', '.join(held)} with the stop guard on their lifts")
    tried = trials(guarded, held)
    keep = []
    for k in held:
        g, t = tried[k], record["trials"][k]
        t.update({"guard_" + n: v for n, v in g.items()})
        t["guarded"] = ("failed" not in g and g["any_hold_ms"] <= HARD_STOP_LIMIT_S * 1e3 + 1e-9
                        and g["E_track"] < t["law_E_track"])
        if t["guarded"]:
            keep.append(k)
    record["references"] = keep
    if not keep:
        return chosen(des, "auto: the robot's runs (the guard did not help)")
    final = guarded if keep == held else design(
        des.identification, dataclasses.replace(opts, stop_guard_refs=tuple(keep)),
        des.reference_set, reuse=des, tuning=des.tuning, requested=asked)
    return chosen(final, "auto: the robot's runs")


__all__ = ["RULE", "choose_stop_guard"]
