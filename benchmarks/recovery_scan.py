"""Fault recovery against the recovery duration, the fault's stride phase and k_p.

For each recovery duration (and k_p), regenerates and compiles the design's core and runs
the fault campaign (:mod:`hamrgen.sil.faults`, compiled core in the loop, twin and
sanitizer checks skipped: this is about recovery) with the fault starting at four points
of the stride. Prints the recovery time of each fault in seconds (">H": not recovered
within the horizon). This is the scan behind docs/design.md ("Innovation gate") and the
k_p cap of :mod:`hamrgen.tuning`. About 6 s per (duration, phase) row.

Run: python benchmarks/recovery_scan.py --design build/hamr/design.json
         [--recovery-s 0.0004,0.002,0.005,0.02,0.1,0.5] [--k-p 1e11,3.16e11] [--horizon-s 30]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from hamrgen.codegen.firmware import generate
from hamrgen.design.artifact import load
from hamrgen.design.pipeline import derived_k_d, design
from hamrgen.sil import faults

PHASES_CYCLES = (8.0, 8.25, 8.5, 8.75)
NAMES = ["adc-stuck", "adc-rail-high", "dropped-ticks", "noise-burst", "contact-toggle"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default="build/hamr/design.json")
    ap.add_argument("--recovery-s", default="0.0004,0.002,0.005,0.02,0.1,0.5")
    ap.add_argument("--k-p", default=None, help="k_p values (default: the design's)")
    ap.add_argument("--horizon-s", type=float, default=30.0)
    args = ap.parse_args()
    des0, _ = load(args.design)
    # recovery only: the twin and sanitizer checks of the campaign are not what is scanned
    faults._sanitizer_replay = lambda fw, r, n: (True, "")
    faults._twin_matches = lambda core, r, n: True
    faults.AFTER_SECONDS = args.horizon_s
    k_ps = [float(x) for x in args.k_p.split(",")] if args.k_p else [des0.options.k_p]
    print(f"design {args.design}: k_p {des0.options.k_p:.3g}, recovery_s "
          f"{des0.options.recovery_s:.4g} s, gate {des0.options.innovation_gate_V:.2f} V")
    print(f"{'k_p':>9} {'recovery s':>10} {'start cyc':>9} " + " ".join(f"{n:>14}" for n in NAMES))
    with tempfile.TemporaryDirectory() as tmp:
        for kp in k_ps:
            for rs in [float(x) for x in args.recovery_s.split(",")]:
                opts = dataclasses.replace(des0.options, recovery_s=rs, k_p=kp,
                                           k_d=derived_k_d(kp, des0.robot))
                des = design(des0.identification, opts, des0.reference_set, reuse=des0,
                             tuning=des0.tuning)
                fw = generate(des, Path(tmp) / f"fw_{kp:g}_{rs:g}").compile()
                for ph in PHASES_CYCLES:
                    faults.FAULT_START_CYCLES = ph
                    res = faults.campaign(des, fw.core, fw.library, NAMES, fw.folder)
                    cells = [f">{args.horizon_s:g}" if r["recovery_ms"] is None
                             else f"{r['recovery_ms'] / 1e3:.3f}" for r in res]
                    print(f"{kp:9.3g} {rs:10.4g} {ph:9.2f} " + " ".join(f"{c:>14}" for c in cells),
                          flush=True)


if __name__ == "__main__":
    main()
