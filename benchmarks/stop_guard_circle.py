"""The stop guard's engaged loop against the circle criterion: the largest guard gain with a
stability argument (not a test).

The guard (hamrgen/design/guard.py) adds to a lift's command a push back from the
references' envelope: K times the estimate's excursion beyond it, held to the drive range
(K = the drive range over the description's stop margin). As a function of the excursion
the push is monotone with slope 0 or K: a nonlinearity in the sector [0, K], also
incrementally, so around any equilibrium a constant load holds the lift at. By the
discrete-time circle criterion the loop it closes with the law's own loop T (the lift's
response to a drive added to its command; ``hamrgen.design.learning.closed_loop_T``: the
identified model, the design's LQR and voltage lag, the estimate taken as the truth, the
drive off its rails) has
no oscillation that lasts, for every such push, when 1 + K Re T(e^{jw}) > 0 at every w:
K < K_circle = -1 / min_w Re T. This prints K_circle for each leg's lift on the in-air
model and on the learning check's nine in-contact models (added stiffness 0.5-3 times the
mode's own, damping ratio 0-0.5: ``learning.CONTACT_FAMILY``), beside the guard's K and the
linearised loop's critical gain (the gain at which its Nyquist plot crosses -1), in V/m and
in DAC counts per um.

Run: PYTHONPATH=. python benchmarks/stop_guard_circle.py --design build/hamr/design.json
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from hamrgen.design.guard import stop_guards
from hamrgen.design.learning import CONTACT_FAMILY, closed_loop_T
from hamrgen.workspace import load_design


def gains(T: np.ndarray) -> tuple[float, float, float]:
    """(K_circle, the Nyquist critical gain, its frequency in rad/tick) of the loop 1 + K T."""
    w = np.linspace(0.0, np.pi, len(T))
    k_circle = np.inf if T.real.min() >= 0 else -1.0 / T.real.min()
    cross = [j for j in np.flatnonzero(np.diff(np.sign(T.imag)) != 0) if T.real[j] < 0]
    if not cross:
        return k_circle, np.inf, float("nan")
    j = min(cross, key=lambda j: -1.0 / T.real[j])
    return k_circle, -1.0 / T.real[j], w[j]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", required=True)
    ap.add_argument("--points", type=int, default=20001, help="frequencies from 0 to Nyquist")
    args = ap.parse_args()
    des = load_design(args.design)
    guarded = replace(des, options=replace(des.options, stop_guard="lift"))
    per_um = 1e-6 / des.board.dac_lsb_V          # V/m -> DAC counts per um
    hz = des.robot.loop_hz / (2 * np.pi)
    w = np.linspace(0.0, np.pi, args.points)
    names = ["in air"] + [f"contact r {r:g}, zeta {z:g}" for r, z in CONTACT_FAMILY]
    worst = np.inf
    for leg in range(len(des.controllers)):
        guard = next(g for g in stop_guards(guarded, leg) if g.actuator == 1)
        K = guard.gain_V_per_m
        ffm = des.ff_models[leg]
        print(f"leg {leg} lift: the guard's K = {K:.4g} V/m ({K * per_um:.0f} counts/um; "
              f"margin {guard.margin_m * 1e6:.1f} um)")
        for name, (A, B) in zip(names, des.learning_loops[leg]):
            T = closed_loop_T(A, B, des.controllers[leg].L, ffm.lag_a, ffm.lag_b, w)[:, 1, 1]
            kc, kk, wk = gains(T)
            worst = min(worst, kc * per_um)
            print(f"  {name:22s} K_circle {kc:.4g} V/m = {kc * per_um:5.1f} counts/um "
                  f"({kc / K:.3f} K) | critical gain {kk * per_um:5.1f} counts/um at "
                  f"{wk * hz:.0f} Hz")
    print(f"the largest guard gain with a stability argument on every loop: {worst:.1f} counts/um")


if __name__ == "__main__":
    main()
