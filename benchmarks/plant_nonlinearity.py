"""Amplitude dependence of the plant's steady-state gain (prints a table; not a test).

For each default transmission and stride frequency, both actuators are driven at once
(lift leading by 90 deg) with the sine amplitude that gives 30 um and 150 um in the
linearised plant; the table shows the first-harmonic gain at 150 um relative to 30 um.

Run: python benchmarks/plant_nonlinearity.py
"""

from __future__ import annotations

import numpy as np

from hamrgen.plant.drives import sine_gains, small_signal_drive_V
from hamrgen.plant.from_robot import robot_params
from hamrgen.plant.linearize import resonances
from hamrgen.robot.load import load


def main() -> None:
    robot = load()
    p = robot_params(robot)
    sub = robot.data["loop"]["plant_substeps"]
    print("# linearised in-air modes at u_0 (Hz, damping ratio)")
    for leg, pi in zip(robot.legs, p):
        print(f"{leg}: " + ", ".join(f"{m.freq_Hz:6.2f} Hz (zeta {m.damping:.3f})"
                                     for m in resonances(pi)))
    print("\n# gain(150 um) / gain(30 um) - 1, percent")
    print(f"{'f [Hz]':>7} " + " ".join(f"{leg + ' ' + a:>10}" for leg in robot.legs
                                       for a in ("swing", "lift")))
    worst = 0.0
    for f in (10.0, 20.0, 30.0, 40.0, 50.0):
        v = np.concatenate([small_signal_drive_V(p, f, 30e-6), small_signal_drive_V(p, f, 150e-6)])
        g, _ = sine_gains(np.concatenate([p, p]), robot.period_s, sub, f, v)
        d = 100 * (g[4:] / g[:4] - 1)
        worst = max(worst, float(np.abs(d).max()))
        print(f"{f:7.0f} " + " ".join(f"{x:10.2f}" for x in d.ravel()))
    print(f"# largest |difference|: {worst:.2f} % (check: >= 3 %)")


if __name__ == "__main__":
    main()
