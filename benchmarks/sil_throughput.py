"""SIL throughput: robot-ticks per wall second of the native closed loop (plant + compiled
fixed-point core + ADC/DAC conversion), batch 1 and batch 64, medians of 5 (prints).

Run: taskset -c 0 python benchmarks/sil_throughput.py [--design D.json] [--ticks 5000]
(one core; without --design the embedded robot is designed first, ~30 s).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hamrgen.codegen.firmware import build_host
from hamrgen.codegen.render import build_core, write
from hamrgen.design import artifact
from hamrgen.design.pipeline import design
from hamrgen.ident.identification import identify
from hamrgen.plant.rig import RobotPlant
from hamrgen.robot.load import load
from hamrgen.sil.host import HostCore
from hamrgen.sil.lockstep import Lockstep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--design", default=None)
    ap.add_argument("--ticks", type=int, default=5000)
    args = ap.parse_args()
    des = artifact.load(args.design)[0] if args.design else design(identify(load()))
    core = build_core(des)
    with tempfile.TemporaryDirectory() as tmp:
        fw = Path(tmp) / "firmware"
        write(core, des, fw)
        lib = build_host(fw)
        print(f"{'batch':>5} {'robot-ticks/s':>14} {'x real time':>11}   (median of 5, {args.ticks} ticks each)")
        for batch in (1, 64):
            plant = RobotPlant(des.robot, batch=batch, seed=1)
            host = HostCore(lib, batch)
            host.command(0, True)
            plant.reset()
            loop = Lockstep(plant, host)
            loop.run(200)
            rates = []
            for _ in range(5):
                t = time.perf_counter()
                loop.run(args.ticks)
                rates.append(args.ticks * batch / (time.perf_counter() - t))
            r = float(np.median(rates))
            print(f"{batch:5d} {r:14,.0f} {r / des.robot.loop_hz:11.1f}")


if __name__ == "__main__":
    main()
