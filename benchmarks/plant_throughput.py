"""Plant throughput: transmission-ticks per wall second (prints a table; not a test).

Two measurements side by side in one run, each the median of several repeats:
* core: the compiled batched tick alone (TransmissionPlant.step, volts in);
* interface: RobotPlant.step through the firmware's interface (DAC counts in, noisy ADC
  counts out), which adds DAC conversion, noise and quantisation; batch in transmissions
  (4 per robot).

Run: python benchmarks/plant_throughput.py [--seconds-per-point 1.0]
Pin to one core for the "one core" figure: taskset -c 0 python benchmarks/plant_throughput.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from hamrgen.plant.from_robot import robot_params
from hamrgen.robot.load import load
from hamrgen.plant.rig import RobotPlant, TransmissionPlant


def rate(step, n_inst: int, budget_s: float, repeats: int = 5) -> float:
    step()  # warm up
    rates = []
    for _ in range(repeats):
        k, t0 = 0, time.perf_counter()
        while True:
            for _ in range(20):
                step()
            k += 20
            dt = time.perf_counter() - t0
            if dt > budget_s / repeats:
                break
        rates.append(k * n_inst / dt)
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds-per-point", type=float, default=1.0)
    args = ap.parse_args()
    robot = load()
    p4 = robot_params(robot)
    print(f"# plant throughput, robot '{robot.name}', {robot.loop_hz:g} Hz ticks, "
          f"{robot.data['loop']['plant_substeps']} RK4 substeps/tick, "
          f"CPU affinity {sorted(os.sched_getaffinity(0))}")
    print(f"{'batch':>6} {'core ticks/s':>14} {'interface ticks/s':>18} {'real-time x':>12}")
    for n in (1, 4, 64, 256):
        params = np.tile(p4, (int(np.ceil(n / 4)), 1))[:n]
        tp = TransmissionPlant(params, robot.period_s, robot.data["loop"]["plant_substeps"])
        v = np.full((n, 2), 130.0)
        core = rate(lambda: tp.step(v), n, args.seconds_per_point)
        if n % 4 == 0:
            rp = RobotPlant(robot, batch=n // 4)
            dac = rp.electronics.volts_to_dac(np.full((n // 4, 8), 130.0))
            iface = f"{rate(lambda: rp.step(dac), n, args.seconds_per_point):18,.0f}"
        else:
            iface = f"{'-':>18}"
        print(f"{n:6d} {core:14,.0f} {iface} {core / robot.loop_hz / n:12.1f}")
    print("# target: >= 200,000 transmission-ticks/s at batch 256 on one core")


if __name__ == "__main__":
    main()
