"""The running robot with and without the stride-phase learning feed-forward (issue 23):
the compiled fixed-point firmware in the whole robot's native loop (``hamrgen run``'s
``run``), per gait, stride frequency and seed, judged over a window that can see drift.

Per run: the worst channel's E_track (actual vs reference) and E_cont (estimate vs
reference) over 15 strides from 0.2 s and over the last 15 strides, and the longest hold
on a hard stop. Then the median over the seeds. ``--twin`` checks every tick against the
Python twin (slow: ~10x the native loop).

Run: PYTHONPATH=. python benchmarks/running_robot_learning.py --design build/hamr/design.json
         [--refs trot-10,...] [--seeds 0,1,2] [--seconds 30] [--modes off,lift] [--twin]
(about 15 s of wall time per 30 s run on one free core)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from hamrgen.checks.fuzz import load_design
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, hard_stop_hold, run

ALL = ",".join(f"{g}-{f}" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50))
STRIDES = 15


def judge(traj: dict, freq_Hz: float, hard_stop_m: np.ndarray, period_s: float) -> dict:
    t = traj["t_s"]
    late = t[-1] - STRIDES / freq_Hz - 0.01
    out = {}
    for name, t0 in (("first", 0.2), ("last", late)):
        et = window_cycle_metric(traj["q_m"], traj["q_ref_m"], traj["q_ref_m"], t, freq_Hz, t0, STRIDES)
        ec = window_cycle_metric(traj["q_hat_m"], traj["q_ref_m"], traj["q_ref_m"], t, freq_Hz, t0, STRIDES)
        out[f"E_track_{name}"] = round(float(et.max()), 1)
        out[f"E_cont_{name}"] = round(float(ec.max()), 1)
    hold = hard_stop_hold(traj["q_m"], hard_stop_m, period_s)
    out["hard_stop_held_ms"] = 0.0 if hold is None else round(hold["held_s"] * 1e3, 1)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--refs", default=ALL)
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--modes", default="off,lift", help="learning: off, lift, both")
    ap.add_argument("--cut", type=float, default=None, help="learn_cut_Hz (default: the design's)")
    ap.add_argument("--twin", action="store_true", help="check every tick against the twin")
    ap.add_argument("--out", default=None, help="json of every run")
    args = ap.parse_args()
    base = load_design(args.design)
    hs = WholeRobotPlant(base.robot).hard_stop_m
    period = 1.0 / base.robot.loop_hz
    rows = []
    for mode in args.modes.split(","):
        opts = dataclasses.replace(base.options, learning=mode)
        if args.cut is not None:
            opts = dataclasses.replace(opts, learn_cut_Hz=args.cut)
        des = dataclasses.replace(base, options=opts)
        for key in args.refs.split(","):
            gait, f = key.split("-")
            freq = float(f)
            for seed in (int(s) for s in args.seeds.split(",")):
                t0 = time.perf_counter()
                r = run(des, RunSpec(gait, freq, seconds=args.seconds, seed=seed),
                        allow_hard_stop=True, check_twin=args.twin)
                row = {"mode": mode, "ref": key, "seed": seed,
                       **judge(r.trajectory, freq, hs, period),
                       "bit_exact": r.bit_exact, "wall_s": round(time.perf_counter() - t0, 1)}
                rows.append(row)
                print(json.dumps(row), flush=True)
    print(f"\nmedian over seeds {args.seeds}, worst channel, %  (first 15 strides from 0.2 s ; "
          f"last 15 strides of {args.seconds:g} s)")
    print(f"{'ref':10} " + " ".join(f"{m + ' E_track':>22} {m + ' E_cont':>22}" for m in args.modes.split(",")))
    for key in args.refs.split(","):
        cells = []
        for mode in args.modes.split(","):
            sel = [r for r in rows if r["ref"] == key and r["mode"] == mode]
            for m in ("E_track", "E_cont"):
                a = np.median([r[f"{m}_first"] for r in sel])
                b = np.median([r[f"{m}_last"] for r in sel])
                cells.append(f"{a:10.1f} ; {b:9.1f}")
        print(f"{key:10} " + " ".join(f"{c:>22}" for c in cells))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
