"""Does the whole robot converge in the physics step? Every reported whole-robot metric at
the description's substep (``loop.whole_robot_substeps``), half and a quarter of it
(docs/plant-model.md, "The whole robot's step").

For the trot and the pronk at 10, 30 and 50 Hz (the design's references), over seeds
(ADC noise realisations: the pronk is chaotic, a seed changes a run's speed by tens of
mm/s), each run ``--seconds`` long with the firmware in charge (`hamrgen run`'s metrics:
the window after settling): v, nu, sigma, epsilon, COT, leg-tip E_est, worst-channel
E_cont and E_track, heading drift. Per reference and step it prints the seed mean and
the spread (the standard deviation across seeds); per halving of the step the change of
the seed mean, judged as the issue's check does: below 5 % relative (or 0.5 points for a
percentage, 1 deg/s for the heading drift, 0.02 for sigma, nu and epsilon near zero)
passes; otherwise it passes as "within spread" when the change is below the seed
spread across seeds (the larger of the two steps' standard deviations over seeds: a
chaotic gait, where a step's effect cannot be told from a noise realisation's), else fails.

``--ground low|high`` runs the robot with its floor at that end of its plausible range
(``hamrgen.robot.ground``, the ends the build judges): is the step converged there too?

Run: PYTHONPATH=. python benchmarks/whole_robot_convergence.py --design build/hamr/design.json
     [--seeds 4] [--seconds 2] [--refs trot:10,trot:30,trot:50,pronk:10,pronk:30,pronk:50]
     [--substeps 8,16,32] [--workers 2] [--ground nominal|low|high]
(about 5 minutes on 2 cores with the defaults)
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from hamrgen.design.artifact import load as load_design
from hamrgen.design.references import parse_reference_key
from hamrgen.errors import DesignError
from hamrgen.robot.ground import ground_range
from hamrgen.robot.load import embedded_text, parse
from hamrgen.robot.variants import Edit, Variant, apply
from hamrgen.whole.run import RunSpec, run

#: metric -> (unit kind, absolute tolerance): "pct" metrics are judged in points
METRICS = {
    "v_mm_per_s": ("rel", 0.0), "nu": ("rel", 0.02), "sigma": ("rel", 0.02),
    "epsilon": ("rel", 0.02), "cot": ("rel", 0.0), "E_est_leg_tip": ("pct", 0.5),
    "E_cont": ("pct", 0.5), "E_track": ("pct", 0.5), "heading_deg_per_s": ("abs", 1.0),
}
REL_TOL = 0.05


def _robot_text(n: int) -> str:
    text = embedded_text("hamr")
    if n == parse(text, "hamr").data["loop"]["whole_robot_substeps"]:
        return text
    return apply(text, Variant(f"sub{n}", f"{n} whole-robot substeps per tick",
                               (Edit("loop", "whole_robot_substeps", value=n),)))


def one(args: tuple) -> dict:
    design_file, gait, freq, n_sub, seed, seconds, end = args
    des, _ = load_design(design_file)
    robot = parse(_robot_text(n_sub), f"hamr-sub{n_sub}")
    if end != "nominal":
        # the floor's end, at this scan's step (robot_at would refine the step itself)
        at = ground_range(robot).robot_at(robot, end)
        robot = dataclasses.replace(at, data={**at.data, "loop": {
            **at.data["loop"], "whole_robot_substeps": n_sub}})
    t0 = time.perf_counter()
    r = run(des, RunSpec(gait, freq, seconds=seconds, seed=seed), robot=robot,
            design_file=Path(design_file), allow_hard_stop=True, check_twin=False)
    m, lo = r.metrics, r.metrics["locomotion"]
    return {"gait": gait, "freq": freq, "factor": n_sub, "substeps": n_sub, "seed": seed,
            "v_mm_per_s": lo["v_mm_per_s"], "nu": lo["nu"], "sigma": lo["sigma"],
            "epsilon": lo["epsilon"], "cot": lo["cot"],
            "E_est_leg_tip": m["E_est_leg_tip_max"], "E_cont": m["E_cont_max"],
            "E_track": m["E_track_max"], "heading_deg_per_s": lo["heading_drift_deg_per_s"],
            "wall_s": time.perf_counter() - t0}


def judge(metric: str, a: list[float], b: list[float]) -> tuple[str, float, float]:
    """(verdict, change of the seed mean, the spread it is compared with)."""
    kind, tol = METRICS[metric]
    ma, mb = statistics.fmean(a), statistics.fmean(b)
    d = mb - ma
    ok = (abs(d) <= tol if kind in ("pct", "abs")
          else abs(d) <= max(REL_TOL * abs(ma), tol))
    spread = 0.0
    if len(a) > 1:
        # the spread across seeds: the larger of the two steps' standard deviations
        spread = max(statistics.pstdev(a), statistics.pstdev(b))
    if ok:
        return "ok", d, spread
    return ("within spread" if abs(d) <= spread else "FAIL"), d, spread


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--refs", default="trot:10,trot:30,trot:50,pronk:10,pronk:30,pronk:50")
    ap.add_argument("--substeps", default="8,16,32",
                    help="whole-robot substeps per tick (loop.whole_robot_substeps), coarse to fine")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ground", choices=("nominal", "low", "high"), default="nominal",
                    help="the floor at this end of its plausible range (default: nominal)")
    a = ap.parse_args()
    try:
        refs = [parse_reference_key(r) for r in a.refs.split(",")]
    except DesignError as exc:
        ap.error(str(exc))
    factors = [int(x) for x in a.substeps.split(",")]
    default = parse(embedded_text("hamr"), "hamr").data["loop"]["whole_robot_substeps"]
    jobs = [(a.design, g, f, k, s, a.seconds, a.ground) for g, f in refs for k in factors
            for s in range(a.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(one, jobs))
    print(f"# {len(rows)} runs of {a.seconds:g} s in {time.perf_counter() - t0:.0f} s wall "
          f"({a.workers} workers), seeds 0-{a.seeds - 1}, the floor: {a.ground}")
    n_fail = 0
    for g, f in refs:
        sel = [r for r in rows if r["gait"] == g and r["freq"] == f]
        print(f"\n## {g} {f:g} Hz: seed mean (spread = std across seeds) per step")
        head = "| metric | " + " | ".join(
            f"{next(r['substeps'] for r in sel if r['factor'] == k)} substeps" for k in factors)
        print(head + " | " + " | ".join(f"change {factors[i]}->{factors[i + 1]}"
                                        for i in range(len(factors) - 1)) + " |")
        print("|---" * (1 + 2 * len(factors) - 1) + "|")
        for metric in METRICS:
            vals = {k: [r[metric] for r in sel if r["factor"] == k] for k in factors}
            cells = [f"{statistics.fmean(v):.3g} ({statistics.pstdev(v) if len(v) > 1 else 0:.2g})"
                     for v in vals.values()]
            for i in range(len(factors) - 1):
                verdict, d, spread = judge(metric, vals[factors[i]], vals[factors[i + 1]])
                n_fail += (verdict == "FAIL") and factors[i] == default
                cells.append(f"{d:+.3g} {verdict}" + (f" (spread {spread:.2g})" if verdict != "ok" else ""))
            print(f"| {metric} | " + " | ".join(cells) + " |")
        walls = {k: statistics.median(r["wall_s"] for r in sel if r["factor"] == k) for k in factors}
        print("wall per run (median): " + ", ".join(f"{k} substeps {w:.1f} s" for k, w in walls.items()))
    print(f"\nthe description's step ({default} substeps) against its half: {n_fail} metric(s) FAIL")


if __name__ == "__main__":
    main()
