"""`hamrgen sweep`'s throughput: trials per minute on 1 and on 2 local Dask workers (the
scaling ratio), where one trial's time goes, and optionally the full default 400-trial sweep.

1. Where a trial's time goes: a few trials in this process, each stage timed (the design is
   loaded once and reused, as the sweep's workers reuse the scattered design): the
   reference's feed-forward solve, the core's generation, its compile, the plant's
   construction, the simulation (the native lockstep), the twin check of every tick.
2. The same subset of the grid (one robot, both gaits, the five frequencies, four S1, one
   shape: 40 trials at the paper's 15 measured strides) as a sweep on a local cluster of 1,
   then 2 workers, each into its own database: wall time (cluster start and report
   included), trials/min over that wall time and over the steady state (first to last
   finished trial), the median of the trials' own wall times, and the machine's load average
   (another user's processes take cores from the workers).
3. ``--full``: the default sweep (2 robots x 2 gaits x 5 frequencies x 20 shapes, 400 trials,
   and its baselines) on 2 workers, into ``--out``.

Run: PYTHONPATH=. nice -n 10 python benchmarks/sweep_throughput.py --design D.json
         [--design D2.json] [--full --out build/sweep-bench]
(``--design``: build/<robot>/design.json of `hamrgen build`; without one, each robot is
designed first, ~3 min.) Not a test: the figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sqlite3
import tempfile
import time
from pathlib import Path

from hamrgen.api import Grid, load_design, load_robot, run_sweep
from hamrgen.sweep.engine import default_robots
from hamrgen.whole import run as whole_run
from hamrgen.sil import store
from hamrgen.whole.run import RunSpec, run

SUBSET = Grid(robots=(), gaits=("trot", "pronk"), freqs_Hz=(10.0, 20.0, 30.0, 40.0, 50.0),
              s1=(50.0, 60.0, 70.0, 80.0), s2=(0.0,), s3=(50.0,))


def stage_times(des, specs: list[RunSpec]) -> None:
    """Each stage of a trial, timed by wrapping the functions run() calls."""
    spent: dict[str, float] = {}

    def timed(mod, name: str, label: str) -> None:
        f = getattr(mod, name)

        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t
        setattr(mod, name, g)

    timed(whole_run, "add_reference", "reference + feed-forward solve")
    timed(whole_run, "build_core", "core generation (IR)")
    timed(store, "write", "C printing")
    timed(store, "build_host", "compile (cc)")
    timed(whole_run, "make_plant", "plant construction")
    timed(whole_run.WholeLockstep, "run", "simulation (native lockstep)")
    timed(whole_run, "twin_check", "twin check of every tick")
    total = 0.0
    for spec in specs:
        t = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            r = run(des, spec, cache=Path(tmp))
        total += time.perf_counter() - t
        print(f"  {spec.gait} {spec.freq_Hz:g} Hz S1 {spec.s1:g}: {time.perf_counter() - t:.2f} s, "
              f"{r.metrics['ticks']} ticks, bit-exact {r.bit_exact}")
    print(f"\nwhere {len(specs)} trials' {total:.1f} s went:\n\n| stage | s per trial | share |\n|---|---|---|")
    for k, v in sorted(spent.items(), key=lambda kv: -kv[1]):
        print(f"| {k} | {v / len(specs):.2f} | {100 * v / total:.0f} % |")
    rest = total - sum(spent.values())
    print(f"| the rest (metrics, trajectory, glue) | {rest / len(specs):.2f} | {100 * rest / total:.0f} % |")


def _walls(db: Path) -> tuple[list[float], float]:
    """The trials' own wall times, and the span from the first to the last finished (s)."""
    con = sqlite3.connect(db)
    try:
        walls = [w for (w,) in con.execute("SELECT wall_s FROM trials WHERE mode = 'closed-loop'")]
        first, last = con.execute("SELECT min(finished_utc), max(finished_utc) FROM trials").fetchone()
    finally:
        con.close()
    span = (time.mktime(time.strptime(last, "%Y-%m-%dT%H:%M:%SZ"))
            - time.mktime(time.strptime(first, "%Y-%m-%dT%H:%M:%SZ")))
    return walls, span


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", action="append", default=[], help="design file(s) to use")
    ap.add_argument("--full", action="store_true", help="also run the full default sweep")
    ap.add_argument("--out", default="build/sweep-bench", help="the full sweep's folder")
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args()
    designs = [load_design(p) for p in args.design]
    hamr = next((d for d in designs if d.robot.text == load_robot(None).text), None)
    if hamr is not None:
        print("1. where a trial's time goes (robot hamr)\n")
        stage_times(hamr, [RunSpec("trot", 10.0, 70.0, 0.0), RunSpec("trot", 30.0, 70.0, -50.0),
                           RunSpec("pronk", 20.0, 50.0, None, 35.0),
                           RunSpec("pronk", 50.0, 80.0, None, 50.0)])
    if not args.skip_scaling:
        print("\n2. trials per minute, one robot (hamr), "
              f"{len(SUBSET.gaits) * len(SUBSET.freqs_Hz) * len(SUBSET.s1)} trials\n")
        print("| workers | wall s | trials/min | steady trials/min | median trial s | load avg |\n"
              "|---|---|---|---|---|---|")
        rates, steady = {}, {}
        for n in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                t = time.perf_counter()
                res = run_sweep(SUBSET, [load_robot(None)], Path(tmp) / "out", designs=designs,
                                workers=n, baselines=False, report=False)
                wall = time.perf_counter() - t
                walls, span = _walls(res.db)
            rates[n] = len(walls) / wall * 60
            steady[n] = (len(walls) - 1) / max(span, 1.0) * 60
            print(f"| {n} | {wall:.0f} | {rates[n]:.1f} | {steady[n]:.1f} | "
                  f"{statistics.median(walls):.2f} | {os.getloadavg()[0]:.1f} |", flush=True)
        print(f"\nscaling 1 -> 2 workers: {rates[2] / rates[1]:.2f}x over the wall time, "
              f"{steady[2] / steady[1]:.2f}x steady (on {os.cpu_count()} cores)")
    if args.full:
        print("\n3. the full default sweep (2 robots, 400 trials, baselines, report), 2 workers")
        t = time.perf_counter()
        res = run_sweep(Grid(robots=()), default_robots(), args.out, designs=designs, workers=2,
                        progress=lambda s: None)
        print(f"{res.trials} trials {res.by_status}, {res.not_bit_exact} not bit-exact, "
              f"{res.baselines} baseline rows: {(time.perf_counter() - t) / 60:.1f} min "
              f"({res.ran} run now); {res.report}")


if __name__ == "__main__":
    main()
