"""The running robot with and without the stride-phase learning feed-forward (issue 23):
the compiled fixed-point firmware in the whole robot's native loop (``hamrgen run``'s
``run``), per gait, stride frequency and seed, judged over a window that can see drift.

Per run: the worst channel's E_track (actual vs reference) and E_cont (estimate vs
reference) over 15 strides from 0.2 s and over the last 15 strides, and the longest hold
on a hard stop. Then the median over the seeds.

Each window's tracking error is also split, on its worst channel, into the part that
repeats every stride (the stride-phase mean over the window's strides: what a periodic
feed-forward can remove) and the rest, with the body's heave that does not repeat from
stride to stride and the body's speed over the window (docs/design.md, "What the learned
term trades"). ``--twin`` checks every tick against the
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
from hamrgen.design.references import parse_reference_key
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, hard_stop_hold, run

ALL = ",".join(f"{g}-{f}" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50))
STRIDES = 15


def split(traj: dict, freq_Hz: float, t0_s: float, loop_hz: float) -> dict:
    """The window's tracking error on its worst channel, split into the part that repeats
    every stride and the rest (% of the reference's peak to peak, RMS), the body's heave
    that does not repeat (um RMS) and the body's speed (mm/s)."""
    t = traj["t_s"]
    n = int(round(loop_hz / freq_Hz))
    i0 = int(np.searchsorted(t, t0_s))
    e = (traj["q_m"] - traj["q_ref_m"])[i0:i0 + STRIDES * n].reshape(STRIDES, n, -1)
    ptp = np.ptp(traj["q_ref_m"][i0:i0 + n], axis=0)
    per = e.mean(axis=0)                                     # the stride-phase mean
    rep = 100 * np.sqrt((per ** 2).mean(axis=0)) / ptp
    non = 100 * np.sqrt(((e - per) ** 2).mean(axis=(0, 1))) / ptp
    c = int(np.argmax(100 * np.sqrt((e ** 2).mean(axis=(0, 1))) / ptp))
    z = traj["body_pos_m"][i0:i0 + STRIDES * n, 2].reshape(STRIDES, n)
    xy = traj["body_pos_m"][[i0, i0 + STRIDES * n - 1], :2]
    return {"repeating": round(float(rep[c]), 1), "non_repeating": round(float(non[c]), 1),
            "heave_non_repeating_um": round(float(1e6 * np.sqrt(((z - z.mean(axis=0)) ** 2).mean())), 1),
            "v_mm_per_s": round(float(1e3 * np.linalg.norm(xy[1] - xy[0]) * freq_Hz / STRIDES), 1)}


def judge(traj: dict, freq_Hz: float, hard_stop_m: np.ndarray, period_s: float) -> dict:
    t = traj["t_s"]
    late = t[-1] - STRIDES / freq_Hz - 0.01
    out = {}
    for name, t0 in (("first", 0.2), ("last", late)):
        et = window_cycle_metric(traj["q_m"], traj["q_ref_m"], traj["q_ref_m"], t, freq_Hz, t0, STRIDES)
        ec = window_cycle_metric(traj["q_hat_m"], traj["q_ref_m"], traj["q_ref_m"], t, freq_Hz, t0, STRIDES)
        out[f"E_track_{name}"] = round(float(et.max()), 1)
        out[f"E_cont_{name}"] = round(float(ec.max()), 1)
        out.update({f"{k}_{name}": v for k, v in split(traj, freq_Hz, t0, 1.0 / period_s).items()})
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
            gait, freq = parse_reference_key(key)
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
    print("\nthe tracking error's parts on the worst channel (repeating / non-repeating, %), the "
          "body's non-repeating heave (um) and speed (mm/s), median over the seeds, first ; last")
    print(f"{'ref':10} " + " ".join(f"{m:>44}" for m in args.modes.split(",")))
    for key in args.refs.split(","):
        cells = []
        for mode in args.modes.split(","):
            sel = [r for r in rows if r["ref"] == key and r["mode"] == mode]
            med = {k: np.median([r[k] for r in sel]) for k in sel[0] if k.endswith(("_first", "_last"))}
            cells.append(" ; ".join(
                f"{med['repeating_' + w]:.1f}/{med['non_repeating_' + w]:.1f} "
                f"{med['heave_non_repeating_um_' + w]:.0f}um {med['v_mm_per_s_' + w]:.0f}mm/s"
                for w in ("first", "last")))
        print(f"{key:10} " + " ".join(f"{c:>44}" for c in cells))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
