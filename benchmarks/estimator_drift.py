"""The position estimate over long runs: every validation window in hamrgen (the paper's 15
cycles after a short settling) sees the first second of a run; this prints what the
estimate does after 5 and 19 s. Not a test (docs/design.md, "Anchoring"; benchmarks/long_runs.py is its successor).

A. The rig (the SIL's float loop, which the fixed-point core matches to 0.001 % of
   peak-to-peak), 30 Hz, for process-noise scales around the design's: E_est (estimator
   experiment, the operator's sine, in air and in contact) and E_est / E_cont / E_track
   for the trot, worst channel, %, over 15 cycles from 0.17 s, 5 s and 19 s.
B. The whole robot with the firmware in charge (seed 0, the design as given): trot 30 Hz
   and the full-robot estimator experiment at 30 Hz, 20 s, the same metrics per 0.5 s
   window, and the speed; ``--integral``: the trot with integral action (k_i derived) too.

Run: PYTHONPATH=. python benchmarks/estimator_drift.py --design build/hamr/design.json
     [--scales 0.01,1,100] [--freq 30] [--no-whole] [--integral]
(about 3 minutes on one core)
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import hamrgen.sil.experiments as ex
from hamrgen.design.pipeline import derived_k_i, design
from hamrgen.checks.fuzz import load_design
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, run

STARTS_S = (None, 5.0, 19.0)     # None: the validation's own settling
CONDITIONS = [(False, None), (True, None), (False, "trot"), (True, "trot")]


def rig(des, f: float) -> list[str]:
    cells = []
    for start in STARTS_S:
        settle = ex.SETTLE_CYCLES if start is None else int(round(start * f))
        runs = ex.run_experiments(des, f, CONDITIONS, seed=11, settle_cycles=settle)

        def metric(a, b, r):
            return ex.cycle_metric(a, b, b, r.t_s, f, settle).max()
        row = []
        for (contact, gait), r in zip(CONDITIONS, runs):
            e = f"{metric(r.q_hat, r.q, r):.1f}"
            if gait:
                e += f" / {metric(r.q_hat, r.q_ref, r):.1f} / {metric(r.q, r.q_ref, r):.1f}"
            row.append(e)
        cells.append(row)
    return cells


def whole(des, gait: str, f: float, seconds: float = 20.0) -> list[str]:
    r = run(des, RunSpec(gait, f, seconds=seconds), allow_hard_stop=True, check_twin=False)
    tr = r.trajectory
    t = tr["t_s"]
    n = int(0.5 * f)
    out = []
    for t0 in (0.2, 2.0, 5.0, 10.0, 15.0, seconds - 1.0):
        e = window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], t, f, t0, n).max()
        cell = f"{e:.1f}"
        if gait != "sine":
            c = window_cycle_metric(tr["q_hat_m"], tr["q_ref_m"], tr["q_ref_m"], t, f, t0, n).max()
            k = window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, f, t0, n).max()
            i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t0 + 0.5)
            v = (tr["body_pos_m"][i1, 0] - tr["body_pos_m"][i0, 0]) / (t[i1] - t[i0]) * 1e3
            cell += f" / {c:.1f} / {k:.1f}, {v:.0f} mm/s"
        out.append(cell)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--scales", default="0.01,1,100")
    ap.add_argument("--freq", type=float, default=30.0)
    ap.add_argument("--no-whole", action="store_true", help="part A only")
    ap.add_argument("--integral", action="store_true",
                    help="part B also with integral action (k_i derived)")
    args = ap.parse_args()
    base = load_design(args.design)
    f = args.freq
    t0 = time.perf_counter()
    print(f"A. the rig at {f:g} Hz (float loop): E_est, and for the trot E_est / E_cont / "
          "E_track, worst channel, %; the design's process-noise scale is "
          f"{base.options.process_noise_scale:.3g}\n")
    print("| scale | window from | est air | est contact | trot air | trot contact |\n"
          "|---|---|---|---|---|---|")
    for mult in (float(x) for x in args.scales.split(",")):
        des = base if mult == 1 else design(
            base.identification, dataclasses.replace(
                base.options, process_noise_scale=base.options.process_noise_scale * mult),
            base.reference_set, reuse=base)
        for start, row in zip(STARTS_S, rig(des, f)):
            when = f"{ex.SETTLE_CYCLES / f:.2f} s" if start is None else f"{start:g} s"
            print(f"| x{mult:g} | {when} | " + " | ".join(row) + " |", flush=True)
    if args.no_whole:
        return
    print(f"\nB. the whole robot, firmware in charge, {f:g} Hz, 20 s, per 0.5 s window: E_est, and "
          "for the trot E_est / E_cont / E_track, speed\n")
    print("| run | 0.2 s | 2 s | 5 s | 10 s | 15 s | 19 s |\n|---|---|---|---|---|---|---|")
    for gait in ("sine", "trot"):
        print(f"| {'estimator (sine)' if gait == 'sine' else gait} | "
              + " | ".join(whole(base, gait, f)) + " |", flush=True)
    if args.integral:
        o = base.options
        k_i = derived_k_i(base.identification, o.k_p, o.k_d, o.k_u, base.reference_set)[0]
        des_i = design(base.identification, dataclasses.replace(o, k_i=k_i),
                       base.reference_set, reuse=base)
        print("| trot, integral action | " + " | ".join(whole(des_i, "trot", f)) + " |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
