"""The stop guard's references, chosen from the robot's own runs (``stop_guard = "auto"``,
the default; docs/design.md, "The guard chosen from the robot's runs").

A lift held past its hard stop is a landing's, and only a reference whose body flies (a
part of the stride with no leg down, :func:`hamrgen.design.stance.supported_fraction`
below 1) lands. Each such reference runs once on the whole robot under the paper's law
(seed :data:`SEED`, the run's own window, the compiled firmware). Those that hold a lift
past its stop for longer than a run allows (:data:`HARD_STOP_LIMIT_S`, the verdict's
10 ms) run again with the guard on their lifts, and keep it where that run holds no stop
so long and tracks better (the worst channel's E_track). Nothing here is tuned: the limit
is the verdict's, the comparison the verdict's metric, and a reference the guard does not
help keeps the law. The choice and its evidence are recorded in ``Design.tuning``
(``stop_guard_choice``) and the build's report.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

from hamrgen.design.pipeline import STOP_GUARD_AUTO, Design, design
from hamrgen.design.stance import supported_fraction
from hamrgen.sil.store import firmware
from hamrgen.whole.run import HARD_STOP_LIMIT_S, RunSpec, run
from hamrgen.whole.validation import SEED, WORKERS, parallel_map

def _trial(des: Design, fw, key: str, seconds: float | None) -> tuple[float, float]:
    """(longest hold past a stop in s, worst channel's E_track in %) of ``key``'s run."""
    ref = des.references[key]
    r = run(des, RunSpec(ref.spec.gait, ref.spec.freq_Hz, seconds=seconds, seed=SEED), fw=fw,
            allow_hard_stop=True, check_twin=False)
    hold = r.metrics["hard_stop"]
    return (float(hold["held_s"]) if hold else 0.0), float(r.metrics["E_track_max"])


def choose_stop_guard(des: Design, progress: Callable[[str], None] | None = None,
                      cache: Path | None = None, seconds: float | None = None) -> Design:
    """``des`` with the stop guard on the lifts of the references that need it and that it
    helps, when ``des`` was asked for ``stop_guard = "auto"``; else ``des`` itself.
    ``cache``: the compiled cores' folder (default: the run cache); ``seconds``: each
    trial's length (None: the run's default, settle + 15 strides)."""
    asked = des.requested or des.options
    if asked.stop_guard != STOP_GUARD_AUTO:
        return des
    say = progress or (lambda s: None)
    record: dict = {"rule": ("a flying reference whose run under the law holds a lift past its "
                             f"hard stop over {HARD_STOP_LIMIT_S * 1e3:g} ms, where the guarded "
                             "run holds none that long and tracks better"),
                    "seed": SEED, "limit_ms": HARD_STOP_LIMIT_S * 1e3, "trials": {},
                    "references": []}

    def done(rec: dict) -> Design:
        sources = {**des.tuning.get("sources", {}), "stop_guard": "auto: the robot's runs"}
        return dataclasses.replace(des, tuning={**des.tuning, "sources": sources,
                                                "stop_guard_choice": rec})

    if "body" not in des.robot.data:
        record["note"] = "the robot description has no [body]: nothing lands"
        return done(record)
    flying = [k for k in sorted(des.references) if supported_fraction(des.references[k]) < 1.0]
    if not flying:
        record["note"] = "no reference's body flies: nothing lands"
        return done(record)
    say(f"design: the stop guard's references, from runs of {', '.join(flying)} under the law")
    law_fw = firmware(des, cache, say)
    law = parallel_map(lambda k: _trial(des, law_fw, k, seconds), flying, WORKERS)
    trials = record["trials"]
    for k, (hold, e) in zip(flying, law):
        trials[k] = {"law_hold_ms": round(hold * 1e3, 2), "law_E_track": round(e, 2)}
    held = [k for k, (hold, _) in zip(flying, law) if hold > HARD_STOP_LIMIT_S + 1e-12]
    if not held:
        return done(record)
    opts = dataclasses.replace(des.options, stop_guard="lift", stop_guard_refs=tuple(held))
    guarded = design(des.identification, opts, des.reference_set, reuse=des,
                     tuning=des.tuning, requested=asked)
    say(f"design: the same runs of {', '.join(held)} with the stop guard on their lifts")
    g_fw = firmware(guarded, cache, say)
    tried = parallel_map(lambda k: _trial(guarded, g_fw, k, seconds), held, WORKERS)
    keep = []
    for k, (hold, e) in zip(held, tried):
        ok = hold <= HARD_STOP_LIMIT_S + 1e-12 and e < trials[k]["law_E_track"]
        trials[k].update(guard_hold_ms=round(hold * 1e3, 2), guard_E_track=round(e, 2),
                         guarded=ok)
        if ok:
            keep.append(k)
    record["references"] = keep
    if not keep:
        return done(record)
    final = guarded if keep == held else design(
        des.identification, dataclasses.replace(opts, stop_guard_refs=tuple(keep)),
        des.reference_set, reuse=des, tuning=des.tuning, requested=asked)
    sources = {**final.tuning.get("sources", {}),
               "stop_guard": "auto: the robot's runs", "stop_guard_refs": "auto: the robot's runs"}
    return dataclasses.replace(final, tuning={**final.tuning, "sources": sources,
                                              "stop_guard_choice": record})


__all__ = ["choose_stop_guard"]
