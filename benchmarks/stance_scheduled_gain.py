"""A stance-scheduled LQR on the running robot, measured (not a test, not in the firmware).

Two compiled cores of the same identification and estimator (same process-noise scale,
gate and recovery time), one with the paper's k_p and one stiffer, both fed the robot's
ADC counts: their estimates agree on every tick (the estimator's input is the measured
drive voltage, not the command), so this is one estimator with two control laws. Per leg
and tick the stiff core's command drives the leg where its lift reference is in stance
(at or below rest), the nominal one's elsewhere. The whole robot runs on the Python
lockstep path (hamrgen.whole.lockstep, native=False). Prints the worst channel's E_cont /
E_track / E_est over 15 strides from 0.2 s and over the last 15 strides, the speed and the
body's height peak to peak over the second half. docs/design.md, "Why k_p stops at its
nominal value", has the measured table.

Run: PYTHONPATH=. python benchmarks/stance_scheduled_gain.py GAIT FREQ KP_AIR KP_STANCE SECONDS [SEED]
     e.g. trot 30 1e11 1e12 6 (about 10 s per run)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.ident.identification import identify
from hamrgen.plant.factory import make_plant
from hamrgen.robot.load import load
from hamrgen.sil.host import HostCore, parse_telemetry
from hamrgen.sil.store import firmware
from hamrgen.sil.validation import Scales
from hamrgen.whole.lockstep import WholeLockstep
from hamrgen.whole.locomotion import window_cycle_metric


class Scheduled:
    """Two cores behind HostCore's interface (as WholeLockstep's Python path uses it)."""

    n = 1

    def __init__(self, lib_air, lib_stance, scales: Scales):
        self.air, self.stance = HostCore(lib_air, 1), HostCore(lib_stance, 1)
        self.air.command(0, True)
        self.stance.command(0, True)
        self.tel_size = self.air.tel_size
        self.scales = scales
        self.estimates_differ = 0
        self.stance_ticks = np.zeros(4)

    def step(self, vm, v):
        ua, us = self.air.step(vm, v), self.stance.step(vm, v)
        ta = parse_telemetry(self.air.telemetry())
        ts = parse_telemetry(self.stance.telemetry())
        self.estimates_differ += int(np.any(ta["x_hat"] != ts["x_hat"]))
        stance = self.scales.q_ref(ta["x_ref"])[0][1::2] <= 0.0
        self.stance_ticks += stance
        return np.where(np.repeat(stance, 2)[None, :], us, ua)

    def telemetry(self):
        return self.air.telemetry()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("gait", choices=("trot", "pronk"))
    ap.add_argument("freq", type=float)
    ap.add_argument("kp_air", type=float)
    ap.add_argument("kp_stance", type=float)
    ap.add_argument("seconds", type=float)
    ap.add_argument("seed", type=int, nargs="?", default=0)
    a = ap.parse_args()
    robot = load()
    ident = identify(robot)
    refs = ReferenceSet(gaits=(a.gait,), freqs_Hz=(a.freq,))

    def lib(k_p: float):
        # the estimator's derived constants fixed, so that the two cores' filters are one
        # the velocity weight of the paper's-law era it was measured with: k_p (h / 4)^2
        des = design(ident, DesignOptions(k_p=k_p, k_d=k_p * (robot.period_s / 4) ** 2, k_i=0.0,
                                          process_noise_scale=1e8, innovation_gate_V=30.0,
                                          recovery_s=0.0264), refs)
        return firmware(des)

    core_a, lib_a = lib(a.kp_air)
    _, lib_s = lib(a.kp_stance)
    scales = Scales.of(core_a)
    core = Scheduled(lib_a, lib_s, scales)
    n = int(round(a.seconds * robot.loop_hz))
    t0 = time.perf_counter()
    seg = WholeLockstep(make_plant(robot, "whole", seed=a.seed), core, native=False,
                        hard_stop_s=None).run(n)
    tel = parse_telemetry(seg.telemetry)
    qh, qr, q = scales.q_hat(tel["x_hat"]), scales.q_ref(tel["x_ref"]), seg.q_m
    t = np.arange(n) * robot.period_s
    cells = []
    for s0 in (0.2, a.seconds - 16 / a.freq):
        e = [window_cycle_metric(x, y, y, t, a.freq, s0, 15).max()
             for x, y in ((qh, qr), (q, qr), (qh, q))]
        cells.append(" / ".join(f"{x:.1f}" for x in e))
    v = 1e3 * np.mean(seg.body_vel_m_per_s[n // 2:, 0])
    print(f"{a.gait} {a.freq:g} Hz, k_p air {a.kp_air:g}, stance {a.kp_stance:g}, seed {a.seed}: "
          f"E_cont / E_track / E_est {cells[0]} ; last 15 strides {cells[1]} | v {v:.0f} mm/s | "
          f"body height p2p {1e3 * np.ptp(seg.body_pos_m[n // 2:, 2]):.2f} mm | estimates differ "
          f"on {core.estimates_differ} ticks | stance {core.stance_ticks.mean() / n:.2f} of the "
          f"ticks ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
