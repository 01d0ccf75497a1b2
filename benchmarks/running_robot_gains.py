"""The LQR's gains on the running robot: do stiffer legs or more damping track the stance?

For each (k_p, k_d, k_i) and reference, designs the default robot's identification with
those gains (the build's process-noise scale, the reference alone: a small core), runs
the compiled firmware in charge of the whole robot and prints, for one seed, the worst
channel's E_cont / E_track / E_est over 15 strides from 0.2 s and over the run's last
15 strides, the body's height peak to peak over the run's second half (a body that rocks
or bounces), its speed, the longest hold past a hard stop and the tip-over, if any
(``hamrgen.plant.tipping``). docs/design.md, "Why k_p stops at its nominal value", has
the measured table. Not a test.

Run: PYTHONPATH=. python benchmarks/running_robot_gains.py
         [--refs trot-10,trot-30,pronk-30] [--k-p 1e11,1e12] [--k-d derived] [--k-i 0,derived]
         [--seconds 6] [--seed 0] [--process-noise-scale 1e8]
(about 6-10 s per run on one core)
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from hamrgen.design.pipeline import DesignOptions, ReferenceSet, derived_k_d, design
from hamrgen.design.references import parse_reference_key
from hamrgen.ident.identification import identify
from hamrgen.robot.load import load
from hamrgen.whole.locomotion import window_cycle_metric
from hamrgen.whole.run import MEASURE_STRIDES, RunSpec, run

REFS = ",".join(f"{g}-{f}" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50))


def _floats(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refs", default=REFS)
    ap.add_argument("--k-p", default="1e11,1e12")
    ap.add_argument("--k-d", default="derived", help="k_d values, or 'derived' (from k_p)")
    ap.add_argument("--k-i", default="0", help="k_i values; 'derived' asks for it")
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--process-noise-scale", type=float, default=1e8)
    a = ap.parse_args()
    robot = load()
    ident = identify(robot)
    print("ref | k_p | k_d | k_i | E_cont / E_track / E_est from 0.2 s | the same, last 15 "
          "strides | body height p2p mm | v mm/s | hard-stop hold ms | tipped over")
    for ref, kp, kd, ki in itertools.product(_floats(a.refs), _floats(a.k_p), _floats(a.k_d),
                                             _floats(a.k_i)):
        gait, f = parse_reference_key(ref)
        k_p = float(kp)
        k_d = derived_k_d(k_p, robot) if kd == "derived" else float(kd)
        k_i = None if ki == "derived" else float(ki)
        t0 = time.perf_counter()
        des = design(ident, DesignOptions(k_p=k_p, k_d=k_d, k_i=k_i,
                                          process_noise_scale=a.process_noise_scale),
                     ReferenceSet(gaits=(gait,), freqs_Hz=(f,)))
        r = run(des, RunSpec(gait, f, seconds=a.seconds, seed=a.seed), allow_hard_stop=True,
                check_twin=False)
        tr = r.trajectory
        cells = []
        for start in (0.2, a.seconds - (MEASURE_STRIDES + 1) / f):
            e = [window_cycle_metric(q, b, b, tr["t_s"], f, start, int(MEASURE_STRIDES)).max()
                 for q, b in ((tr["q_hat_m"], tr["q_ref_m"]), (tr["q_m"], tr["q_ref_m"]),
                              (tr["q_hat_m"], tr["q_m"]))]
            cells.append(" / ".join(f"{x:.1f}" for x in e))
        n = len(tr["t_s"])
        z = tr["body_pos_m"][n // 2:, 2]
        v = 1e3 * float(np.mean(tr["body_vel_m_per_s"][n // 2:, 0]))
        hs, tip = r.metrics["hard_stop"], r.metrics["tipped_over"]
        print(f"{ref} | {k_p:g} | {k_d:g} | {ki} | {cells[0]} | {cells[1]} | "
              f"{1e3 * np.ptp(z):.2f} | {v:.0f} | {0 if not hs else 1e3 * hs['held_s']:.1f} | "
              + ("-" if not tip else f"at {tip['t_s']:.2f} s over its {tip['edge']} edge")
              + f"  ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
