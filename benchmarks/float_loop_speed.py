"""Cost of the float loop: FloatLoop.step per tick, numpy statements (the specification)
against the native tick (hamrgen.codegen.floatnative, the default), and the tuning
search's experiment batch at one frequency three ways: the numpy loop, the native tick
stepped from Python, and loop and plant in the SIL's native lockstep
(hamrgen.sil.float_lockstep, run_experiments' default) (not a test).

Both step the same realistic ADC counts (near the operating point, with noise) on the
checked-in small design; the two are timed in alternating repeats, each figure the median
over repeats of the mean over a block of ticks, all in one run. The experiment figure is
``hamrgen.sil.experiments.run_experiments`` on the search's batch (6 conditions x 4
realisations, 30 Hz), float loop and plant together: the median of ``--repeats`` runs of
each way, alternating, and a check that all three give the same truth, estimates and
commands bit for bit.

Run: PYTHONPATH=. python benchmarks/float_loop_speed.py [--sizes 1 4 24] [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from hamrgen.checks.fuzz import load_design
from hamrgen.codegen.floatloop import FloatLoop
from hamrgen.sil.experiments import run_experiments


def _block_us(loop: FloatLoop, vm, v, xr, uf, anchor) -> float:
    t0 = time.perf_counter()
    for k in range(len(vm)):
        loop.step(vm[k], v[k], xr, uf, anchor_m=anchor)
    return (time.perf_counter() - t0) / len(vm) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 4, 24])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ticks", type=int, default=200, help="ticks per repeat")
    args = ap.parse_args()
    des = load_design()
    print(f"# FloatLoop.step, us per tick (median of {args.repeats} x {args.ticks} ticks)")
    print(f"{'batch':>5} {'numpy':>9} {'native':>9} {'speed-up':>9}")
    for n in args.sizes:
        rng = np.random.default_rng(1)
        vm = 1843 + rng.integers(-40, 40, (args.ticks, n, 8))
        v = np.clip(vm + rng.integers(-5, 5, (args.ticks, n, 8)), 0, 4095)
        xr, uf = np.zeros((n, 4, 4)), np.full((n, 4, 2), 112.5)
        loops = {nat: FloatLoop.of(des, n, native=nat) for nat in (False, True)}
        for loop in loops.values():   # warm-up (first tick, caches)
            _block_us(loop, vm[:20], v[:20], xr, uf, des.anchor_idle_m)
        times: dict[bool, list[float]] = {False: [], True: []}
        for _ in range(args.repeats):
            for nat, loop in loops.items():
                times[nat].append(_block_us(loop, vm, v, xr, uf, des.anchor_idle_m))
        a, b = statistics.median(times[False]), statistics.median(times[True])
        print(f"{n:5d} {a:9.0f} {b:9.0f} {a / b:8.1f}x")
    conds = [(c, g) for g in (None, "trot") for c in (False, True) for _ in range(4)]
    print(f"# run_experiments, the search's batch at 30 Hz (float loop and rig plant), s "
          f"(median of {args.repeats})")
    ways = {"numpy, Python steps": (False, False), "native tick, Python steps": (True, False),
            "native lockstep": (True, True)}
    secs: dict[str, list[float]] = {w: [] for w in ways}
    runs: dict[str, list] = {}
    for _ in range(args.repeats):
        for way, (tick, lockstep) in ways.items():
            loop = FloatLoop.of(des, len(conds), native=tick)
            t0 = time.perf_counter()
            runs[way] = run_experiments(des, 30.0, conds, 11, loop, native=lockstep)
            secs[way].append(time.perf_counter() - t0)
    ref = runs["numpy, Python steps"]
    base = statistics.median(secs["numpy, Python steps"])
    for way in ways:
        same = all(np.array_equal(a.q, b.q) and np.array_equal(a.q_hat, b.q_hat)
                   and np.array_equal(a.dac, b.dac) for a, b in zip(ref, runs[way]))
        med = statistics.median(secs[way])
        print(f"{way:>26}: {med:6.2f} s ({base / med:4.1f}x), bit for bit the numpy loop's: {same}")
    print(f"({len(ref[0].t_s)} ticks of {len(conds)} robots)")


if __name__ == "__main__":
    main()
