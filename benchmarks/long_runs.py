"""Long runs: does the estimate hold, and does the running robot track, after a minute?

Every validation window in hamrgen sees a run's first second; an estimate that drifts, a
gait that wanders or a learned term that winds up do so over seconds. This prints, per
experiment, the worst channel's figure over 15 strides from 0.2 s (the validation's own
window), from 30 s and over the last 15 strides:

A. The rig (the float loop, which the fixed-point core matches), the estimator experiment
   (the operator's sine, L = 0) in air and in contact at each frequency: actuator E_est;
   also with the plant's leakage changed after calibration (2 GOhm -> 1e15 Ohm).
B. The whole robot with the build's fixed-point firmware in charge: the estimator
   experiment (actuator and leg-tip E_est), the trot and the pronk (E_est / E_cont /
   E_track) at each frequency, and the longest hold past a hard stop.

``--anchor 0.3,0`` compares the design's anchoring with none (``anchor_fraction = 0``:
the filter of before, docs/design.md "Anchoring"); ``--latch 1,0`` the veto latched to
its window's end with the veto on its own tick only (``anchor_latch``).

Run: PYTHONPATH=. python benchmarks/long_runs.py --design build/hamr/design.json
     [--seconds 60] [--freqs 10,30,50] [--anchor 0.3,0] [--latch 1,0] [--no-rig] [--no-whole]
     [--gaits sine,trot,pronk] [--seeds 0]
(about 12 minutes on one core for the defaults: 60 s runs)
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import hamrgen.sil.experiments as ex
from hamrgen.checks.fuzz import load_design
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import RunSpec, run

STRIDES = 15
LEAK_OHM = 1e15


def starts(t_end: float, f: float) -> list[float]:
    last = t_end - STRIDES / f - 0.01
    return [0.2] + ([30.0] if 30.0 < last - 1.0 else []) + [round(last, 2)]


def rig(des, f: float, seconds: float) -> list[str]:
    """Estimator experiment in air and in contact, nominal plant and changed leakage."""
    settle = int(round(seconds * f)) - STRIDES
    out = []
    for label, over in (("", None), (" leak 1e15", {"swing_leak_ohm": LEAK_OHM,
                                                    "lift_leak_ohm": LEAK_OHM})):
        runs = ex.run_experiments(des, f, [(False, None), (True, None)], seed=11,
                                  settle_cycles=settle, plant_overrides=over)
        for (contact, _), r in zip([(False, None), (True, None)], runs):
            cells = [f"{window_cycle_metric(r.q_hat, r.q, r.q, r.t_s, f, s0, STRIDES).max():5.1f}"
                     for s0 in starts(r.t_s[-1], f)]
            out.append(f"rig {'contact' if contact else 'air':7s}{label:10s} {f:4g} Hz  E_est "
                       + " / ".join(cells))
    return out


def whole(des, gait: str, f: float, seconds: float, seed: int) -> str:
    r = run(des, RunSpec(gait, f, seconds=seconds, seed=seed), allow_hard_stop=True,
            check_twin=False)
    tr = r.trajectory
    t = tr["t_s"]
    cells = []
    for s0 in starts(t[-1], f):
        e = window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], t, f, s0, STRIDES).max()
        if gait == "sine":
            tip, tip_hat = (tr[k].reshape(len(t), -1) for k in ("leg_xz_m", "leg_xz_hat_m"))
            e_tip = window_cycle_metric(tip_hat, tip, tip, t, f, s0, STRIDES).max()
            cells.append(f"{e:5.1f} / {e_tip:5.1f}")
        else:
            c = window_cycle_metric(tr["q_hat_m"], tr["q_ref_m"], tr["q_ref_m"], t, f, s0, STRIDES).max()
            k = window_cycle_metric(tr["q_m"], tr["q_ref_m"], tr["q_ref_m"], t, f, s0, STRIDES).max()
            cells.append(f"{e:5.1f} / {c:5.1f} / {k:5.1f}")
    hs = r.metrics.get("hard_stop")
    held = "-" if not hs else f"{hs['held_s'] * 1e3:.1f} ms"
    what = "E_est / tip" if gait == "sine" else "E_est / E_cont / E_track"
    tip = r.metrics.get("tipped_over")
    tipped = "-" if not tip else f"at {tip['t_s']:.2f} s over its {tip['edge']} edge"
    return (f"whole {gait:5s} {f:4g} Hz seed {seed}  {what}: " + " | ".join(cells)
            + f"  hard-stop hold {held}  tipped over {tipped}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--freqs", default="10,30,50")
    ap.add_argument("--gaits", default="sine,trot,pronk")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--anchor", default=None,
                    help="anchor fractions to compare (default: the design's)")
    ap.add_argument("--latch", default=None,
                    help="anchor_latch values to compare, 1 or 0 (default: the design's)")
    ap.add_argument("--no-rig", action="store_true")
    ap.add_argument("--no-whole", action="store_true")
    a = ap.parse_args()
    base = load_design(a.design)
    fractions = ([base.options.anchor_fraction] if a.anchor is None
                 else [float(x) for x in a.anchor.split(",")])
    freqs = [float(x) for x in a.freqs.split(",")]
    latches = ([base.options.anchor_latch] if a.latch is None
               else [bool(int(x)) for x in a.latch.split(",")])
    for fr, latch in ((fr, latch) for fr in fractions for latch in latches):
        des = dataclasses.replace(base, options=dataclasses.replace(
            base.options, anchor_fraction=fr, anchor_latch=latch))
        print(f"## anchor_fraction {fr:g}, latch {latch}; windows from " + ", ".join(
            ("0.2 s", "30 s", "the last 15 strides")), flush=True)
        t0 = time.perf_counter()
        for f in freqs:
            if not a.no_rig:
                for line in rig(des, f, a.seconds):
                    print(line, flush=True)
            if not a.no_whole:
                for gait in a.gaits.split(","):
                    for seed in (int(s) for s in a.seeds.split(",")):
                        print(whole(des, gait, f, a.seconds, seed), flush=True)
        print(f"({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
