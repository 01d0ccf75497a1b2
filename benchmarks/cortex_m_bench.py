"""Emulated Cortex-M cost of one control tick: hamrgen's fixed-point core against
CasADi-generated floating-point C of the same per-tick computation (prints a table; the
work is in hamrgen/sil/cortexm.py, which `hamrgen build` also runs).

Run: python benchmarks/cortex_m_bench.py [--design D.json] [--ticks 500]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from hamrgen.codegen.render import build_core, write
from hamrgen.design import artifact
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.ident.identification import identify
from hamrgen.robot.load import load
from hamrgen.sil.cortexm import benchmark, format_rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", default=None)
    ap.add_argument("--ticks", type=int, default=500)
    args = ap.parse_args()
    des = artifact.load(args.design)[0] if args.design else design(
        identify(load()), DesignOptions(), ReferenceSet(gaits=("trot",), freqs_Hz=(20.0,)))
    with tempfile.TemporaryDirectory() as tmp:
        fw = Path(tmp) / "fw"
        write(build_core(des), des, fw)
        print(format_rows(benchmark(des, fw, args.ticks), args.ticks))


if __name__ == "__main__":
    main()
