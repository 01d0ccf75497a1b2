"""The running robot under control laws derived from one design (issue 23, item 2): the
paper's law (k_i = 0) against integral action on both actuators and on the lifts alone
(docs/design.md, "Integral action"), each re-derived from the same identification,
references and feed-forward (``hamrgen.design.pipeline.design(..., reuse=)``).

Per law, reference and seed: one run of the compiled firmware on the whole robot, judged
and tabled as ``benchmarks/stance_load.py`` does (its ``judged_run`` and
``print_table``).

Run: PYTHONPATH=. python benchmarks/running_robot_laws.py --design build/hamr/design.json
         [--laws paper,both,lift] [--refs trot-10Hz,...] [--seeds 0,1,2] [--seconds 30]
         [--jobs 2] [--out FILE.json]
(about 16 s of one core per 30 s run: 3 laws x 10 references x 3 seeds, about 12 minutes
on 2 cores)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from pronk_bound_evidence import only  # noqa: E402  (the one-reference design)
from running_robot_learning import judge  # noqa: E402  (the same windows and split)
from stance_load import judged_run, print_table, run_jobs  # noqa: E402  (the same runs, table)

from hamrgen.checks.fuzz import load_design  # noqa: E402
from hamrgen.design.artifact import save  # noqa: E402
from hamrgen.design.pipeline import derived_k_i, design  # noqa: E402

ALL = ",".join(f"{g}-{f}Hz" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50))
#: law -> (k_i: "derived" or 0, integrated actuators' option)
LAWS = {"paper": (0, "both"), "both": ("derived", "both"), "lift": ("derived", "lift")}


def with_law(des, law: str):
    """``des`` re-derived under ``law`` (same identification, references, feed-forward)."""
    k_i, integral = LAWS[law]
    o = des.options
    if k_i == "derived":
        k_i = derived_k_i(des.identification, o.k_p, o.k_d, o.k_u, des.reference_set)[0]
    if k_i == o.k_i and integral == o.integral:
        return des
    return design(des.identification, dataclasses.replace(o, k_i=float(k_i), integral=integral),
                  des.reference_set, reuse=des)


def one(job: tuple) -> dict:
    path, law, key, seed, seconds = job
    return judged_run(only(load_design(path), key), key, law, seed, seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--laws", default=",".join(LAWS))
    ap.add_argument("--refs", default=ALL)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="json of every run")
    args = ap.parse_args()
    laws, refs = args.laws.split(","), args.refs.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    base = load_design(args.design)
    tmp = Path(tempfile.mkdtemp(prefix="hamrgen-laws-"))
    paths = {}
    for law in laws:
        paths[law] = tmp / f"{law}.json"
        save(with_law(base, law), paths[law])
    jobs = [(str(paths[law]), law, key, seed, args.seconds)
            for law in laws for key in refs for seed in seeds]
    rows = run_jobs(one, jobs, args.jobs)
    print_table(rows, refs, laws, args.seeds, args.seconds)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
