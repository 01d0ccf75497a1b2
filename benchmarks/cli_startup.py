"""Wall time of CLI start-up: ``python -m hamrgen --help`` and an argument error
(``hamrgen run --freq x``), median of N fresh interpreters each (the cost every CLI
subprocess in the tests pays before parsing its arguments).

    PYTHONPATH=. python benchmarks/cli_startup.py [N]
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = (("--help",), ("run", "--freq", "x"))


def wall_s(args: tuple[str, ...], n: int) -> list[float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hamrgen", *args], env=env, capture_output=True)
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    base = wall_s((), 1)  # warm the file cache and the .pyc files first
    del base
    for args in COMMANDS:
        t = wall_s(args, n)
        print(f"python -m hamrgen {' '.join(args)}: median {statistics.median(t):.3f} s "
              f"(min {min(t):.3f}, max {max(t):.3f}, n={n})")


if __name__ == "__main__":
    main()
