"""The running robot with the body's weight in the feed-forward (issue 23, item 2): the
paper's law against the same design whose feed-forward is re-solved holding each reference
against the stance load that the description gives (hamrgen.design.stance: m g shared by
the legs down, through the leg Jacobian and the calibrated coupling; docs/design.md,
"The body's weight on the stance legs"). Measured, not a design option.

Per reference and seed: the compiled firmware in the whole robot's native loop
(``hamrgen.whole.run.run``, no twin check), judged like
``benchmarks/running_robot_learning.py``: the worst channel's E_track and E_cont over 15
strides from 0.2 s and over the last 15 strides, the longest hold on a hard stop, and the
body's heave that does not repeat from stride to stride and its speed over the last
window. Prints the worst over the seeds (heave and speed: the median).

Run: PYTHONPATH=. python benchmarks/stance_load.py --design build/hamr/design.json
         [--refs trot-10Hz,...] [--seeds 0,1,2] [--seconds 30] [--jobs 2] [--out FILE.json]
(about 16 s of one core per 30 s run; the default, 10 references x 3 seeds x 2 laws, about
8 minutes on 2 cores)
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from pronk_bound_evidence import only  # noqa: E402  (the one-reference design)
from running_robot_learning import judge  # noqa: E402  (the same windows and split)

from hamrgen.checks.fuzz import load_design  # noqa: E402
from hamrgen.design.feedforward import periodic_feedforward  # noqa: E402
from hamrgen.design.stance import stance_load_V  # noqa: E402
from hamrgen.plant.whole_robot import WholeRobotPlant  # noqa: E402
from hamrgen.whole.run import RunSpec, run  # noqa: E402

ALL = ",".join(f"{g}-{f}Hz" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50))
LAWS = ("paper", "weight")


def with_law(des, key: str, law: str):
    """``des`` with the one reference ``key`` (``pronk_bound_evidence.only``); ``law``
    "weight": its feed-forward re-solved against the stance load (the same identified
    model, drive limits and reference)."""
    d1 = only(des, key)
    if law == "weight":
        ref = d1.references[key]
        n = d1.feedforward[key][0].cmd_V.shape[0]
        loads = stance_load_V(des.robot, des.identification, ref, n)
        d1.feedforward[key] = [periodic_feedforward(ffm, ref.stride_ticks(i, n),
                                                    des.board.v_min_V, des.board.v_max_V,
                                                    load_V=loads[i])
                               for i, ffm in enumerate(des.ff_models)]
    return d1


def one(job: tuple) -> dict:
    path, key, law, seed, seconds = job
    des = load_design(path)
    return judged_run(with_law(des, key, law), key, law, seed, seconds)


def judged_run(d1, key: str, law: str, seed: int, seconds: float) -> dict:
    """One closed-loop run of ``d1``'s reference ``key`` on the whole robot, judged."""
    spec = d1.references[key].spec
    r = run(d1, RunSpec(spec.gait, spec.freq_Hz, seconds=seconds, seed=seed),
            allow_hard_stop=True, check_twin=False)
    hs = WholeRobotPlant(d1.robot).hard_stop_m
    return {"ref": key, "law": law, "seed": seed,
            **judge(r.trajectory, spec.freq_Hz, hs, 1.0 / d1.robot.loop_hz)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--refs", default=ALL)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="json of every run")
    args = ap.parse_args()
    refs, seeds = args.refs.split(","), [int(s) for s in args.seeds.split(",")]
    jobs = [(args.design, key, law, seed, args.seconds)
            for law in LAWS for key in refs for seed in seeds]
    rows = run_jobs(one, jobs, args.jobs)
    print_table(rows, refs, LAWS, args.seeds, args.seconds)
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1))


def run_jobs(fn, jobs: list, n_jobs: int) -> list[dict]:
    """``fn`` over ``jobs`` on ``n_jobs`` processes, each row echoed to stderr as it ends."""
    rows = []
    with ProcessPoolExecutor(n_jobs) as ex:
        for row in ex.map(fn, jobs):
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


def print_table(rows: list[dict], refs: list[str], laws, seeds: str, seconds: float) -> None:
    """Per reference and law: the worst over the seeds (heave and speed: the median)."""
    print(f"worst channel, worst of seeds {seeds}, %: E_track first ; last, E_cont "
          f"first ; last (15 strides from 0.2 s ; the last 15 of {seconds:g} s); "
          "hard-stop hold ms (worst); non-repeating heave um and v mm/s (median, last window)\n")
    print("| reference | law | E_track | E_cont | hold ms | heave um | v mm/s |")
    print("|---|---|---|---|---|---|---|")
    for key in refs:
        for law in laws:
            sel = [r for r in rows if r["ref"] == key and r["law"] == law]
            w = {k: max(r[k] for r in sel) for k in ("E_track_first", "E_track_last",
                                                     "E_cont_first", "E_cont_last",
                                                     "hard_stop_held_ms")}
            med = {k: float(np.median([r[k] for r in sel]))
                   for k in ("heave_non_repeating_um_last", "v_mm_per_s_last")}
            print(f"| {key} | {law} | {w['E_track_first']:.1f} ; {w['E_track_last']:.1f} | "
                  f"{w['E_cont_first']:.1f} ; {w['E_cont_last']:.1f} | "
                  f"{w['hard_stop_held_ms']:.1f} | {med['heave_non_repeating_um_last']:.0f} | "
                  f"{med['v_mm_per_s_last']:.0f} |")


if __name__ == "__main__":
    main()
