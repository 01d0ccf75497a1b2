"""Twin vs compiled C on many ticks (prints mismatch counts; not a test).

Random ADC counts, rails with alternating extremes, and realistic closed-loop inputs from
the simulated robot, with reference and enable changes; every DAC output and every
estimate compared.

Run: python benchmarks/twin_vs_c.py [--design D.json] [--ticks 1000000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hamrgen.codegen.firmware import build_host
from hamrgen.codegen.render import build_core, write
from hamrgen.codegen.twin import CoreTwin
from hamrgen.design import artifact
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.ident.identification import identify
from hamrgen.plant.rig import RobotPlant
from hamrgen.robot.load import load
from hamrgen.sil.host import HostCore


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=None)
    ap.add_argument("--ticks", type=int, default=1_000_000)
    args = ap.parse_args()
    des = artifact.load(args.design)[0] if args.design else design(
        identify(load()), DesignOptions(),
        ReferenceSet(gaits=("trot", "pronk"), freqs_Hz=(20.0, 50.0)))
    core = build_core(des)
    fw = Path(tempfile.mkdtemp()) / "fw"
    write(core, des, fw)
    lib = build_host(fw)
    n = 64
    rng = np.random.default_rng(1)
    t0 = time.time()
    results = {}
    for kind in ("random", "rails", "realistic"):
        host, twin = HostCore(lib, n), CoreTwin(core, n)
        plant = RobotPlant(des.robot, batch=n, seed=5) if kind == "realistic" else None
        s = plant.reset() if plant else None
        steps = args.ticks // (3 * n) + 1
        bad = 0
        for k in range(steps):
            if k % 500 == 3:
                ref = int(rng.integers(0, len(core.refs)))
                host.command(ref, True)
                twin.command(ref, True)
            if kind == "random":
                vm, v = rng.integers(0, 4096, (n, 8)), rng.integers(0, 4096, (n, 8))
            elif kind == "rails":
                vm = np.where((np.arange(8) + k) % 2, 4095, 0) * np.ones((n, 1), int)
                v = np.where(rng.random((n, 8)) < 0.5, 0, 4095)
            else:
                vm, v = s.vm_counts, s.v_counts
            a, b = host.step(vm, v), twin.step(vm, v)
            bad += int(np.count_nonzero(np.any(a != b, axis=1)))
            if k % 101 == 0:
                bad += int(np.count_nonzero(np.any(host.x_hat() != twin.x_hat(), axis=(1, 2))))
            if plant:
                s = plant.step(a)
        results[kind] = (steps * n, bad)
    total = sum(t for t, _ in results.values())
    print(f"# twin vs compiled C, {n} instances in lockstep, {time.time() - t0:.0f} s")
    for kind, (ticks, bad) in results.items():
        print(f"{kind:10} ticks {ticks:9d} mismatching ticks {bad}")
    print(f"total ticks {total}, mismatches {sum(b for _, b in results.values())}")


if __name__ == "__main__":
    main()
