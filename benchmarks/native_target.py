"""The simulation's C compiled for this machine's CPU against the generic target (not a test).

hamrgen compiles its simulation libraries (the CasADi transmissions, the native loops)
with ``-march=native`` where gcc can say what that means (``hamrgen.plant.compiled``,
``target_flags``); ``HAMRGEN_MARCH=generic`` compiles them for the generic x86-64/ARM
target. This runs the same whole-robot run (the checked-in trot-30 design's firmware,
trot at 30 Hz on the default robot, ``--seconds`` long) in fresh processes, the two
targets alternating, ``--repeats`` times each, and prints the medians of wall and process
CPU time side by side, their ratio, and a digest of each run's ADC counts, DAC counts and
recorded trajectory (truth and estimates): the two targets must give the same digest (the
same numbers, bit for bit). Each target's libraries are compiled once, before the timed
runs, into ``--cache`` (default: a temporary folder).

Run: PYTHONPATH=. python benchmarks/native_target.py [--seconds 8] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import hashlib, sys, time
import numpy as np
from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.render import build_core
from hamrgen.codegen.firmware import generate, build_host
from hamrgen.whole.run import RunSpec, run
from pathlib import Path
seconds, fw_dir = float(sys.argv[1]), Path(sys.argv[2])
des = load_design()
core = build_core(des)
if not (fw_dir / "done").exists():
    generate(des, fw_dir)
    build_host(fw_dir)
    (fw_dir / "done").write_text("")
lib = next(fw_dir.glob("lib*_ctrl.so"))
run(des, RunSpec("trot", 30.0, seed=0, seconds=0.3), fw=(core, lib), allow_hard_stop=True,
    check_twin=False)                      # compiles (once per cache) and warms up
t, c = time.perf_counter(), time.process_time()
r = run(des, RunSpec("trot", 30.0, seed=0, seconds=seconds), fw=(core, lib),
        allow_hard_stop=True, check_twin=False)
wall, cpu = time.perf_counter() - t, time.process_time() - c
vm, v, dac = (np.ascontiguousarray(a) for a in r.stream[1][:3])
h = hashlib.sha256(vm.tobytes() + v.tobytes() + dac.tobytes())
for key in sorted(r.trajectory):          # the truth and the estimates of every tick
    a = r.trajectory[key]
    if isinstance(a, np.ndarray) and a.dtype.kind in "fiub":
        h.update(key.encode() + np.ascontiguousarray(a).tobytes())
print(f"{wall:.3f} {cpu:.3f} {h.hexdigest()[:16]} {r.metrics['ticks']}")
"""


def one(target: str, seconds: float, cache: Path, fw: Path) -> tuple[float, float, str, int]:
    env = dict(os.environ, HAMRGEN_CACHE=str(cache), OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in os.environ.get(
                   "PYTHONPATH", "").split(os.pathsep) if p]))
    env.pop("HAMRGEN_MARCH", None)
    if target == "generic":
        env["HAMRGEN_MARCH"] = "generic"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(seconds), str(fw)], env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{target} run failed:\n{proc.stderr[-2000:]}")
    wall, cpu, digest, ticks = proc.stdout.split()[-4:]
    return float(wall), float(cpu), digest, int(ticks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache", type=Path, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="hamr-native-target-") as tmp:
        cache = args.cache or Path(tmp, "cache")
        fw = Path(tmp, "firmware")
        targets = ("generic", "native")
        for t in targets:           # compile each target's libraries before timing
            one(t, 0.3, cache, fw)
        got: dict[str, list] = {t: [] for t in targets}
        for r in range(args.repeats):
            for t in targets:
                got[t].append(one(t, args.seconds, cache, fw))
                w, c, d, n = got[t][-1]
                print(f"repeat {r + 1}: {t:8s} wall {w:6.2f} s  cpu {c:6.2f} s  digest {d}  "
                      f"({n} ticks)", flush=True)
    med = {t: (statistics.median(x[0] for x in got[t]), statistics.median(x[1] for x in got[t]))
           for t in targets}
    digests = {x[2] for t in targets for x in got[t]}
    (gw, gc), (nw, nc) = med["generic"], med["native"]
    print(f"medians of {args.repeats}: generic wall {gw:.2f} s cpu {gc:.2f} s | native wall "
          f"{nw:.2f} s cpu {nc:.2f} s | native/generic wall {nw / gw:.2f}x cpu {nc / gc:.2f}x")
    print("same numbers bit for bit on both targets: " + ("yes" if len(digests) == 1 else
                                                          f"NO ({sorted(digests)})"))
    if len(digests) != 1:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
