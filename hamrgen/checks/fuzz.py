"""libFuzzer over a generated firmware folder (``fuzz/`` of the folder, from ``firmware/host/fuzz/``).

:func:`encode_ops` writes the harness's input format, :func:`closed_loop_seed` records a
realistic seed from the SIL, :func:`build_fuzzer` and :func:`run_fuzzer` build and run the
harness and parse its figures. The MISRA-style gate is :mod:`hamrgen.checks.misra`;
docs/firmware-checks.md describes both checks.
"""

from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from hamrgen.design import artifact
from hamrgen.errors import UserError
from hamrgen.sil.host import HostCore
from hamrgen.sil.lockstep import Lockstep
from hamrgen.sil.validation import Trial, dac_range, make_plant, ref_index
from hamrgen.robot.shape import N_CHANNELS

OP_STEP, OP_COMMAND, OP_MISSED, OP_TELEMETRY = 0, 1, 2, 3
CLANG = "clang-14"
REPO = Path(__file__).resolve().parents[2]


TEST_DESIGN = REPO / "tests" / "data" / "design-trot30.json.gz"


def load_design(path: Path = TEST_DESIGN):
    """A design file, gzip-compressed (``.gz``) or not. The default is the checked-in
    design of the default robot with one reference (trot 30 Hz): designing takes ~30 s,
    too long for the checks' tests, which only need some generated core."""
    return artifact.load(Path(path))[0]


# ---------------------------------------------------------------- fuzzing

def encode_ops(ops: Iterable[tuple]) -> bytes:
    """Fuzz input of a sequence of operations (firmware/host/fuzz/fuzz_core.c's format):
    ``("step", vm[8], v[8])``, ``("command", ref, enable)``, ``("missed", n)``, ``("telemetry",)``
    and ``("integral", on)`` (integral action on or off, then a telemetry read)."""
    out = bytearray()
    for op in ops:
        kind = op[0]
        if kind == "step":
            vm, v = (np.asarray(a).astype("<u2").reshape(N_CHANNELS) for a in op[1:3])
            out += bytes([OP_STEP]) + vm.tobytes() + v.tobytes()
        elif kind == "command":
            out += bytes([OP_COMMAND, op[1] & 0xFF, op[2] & 0xFF])
        elif kind == "missed":
            out += bytes([OP_MISSED]) + struct.pack("<I", op[1] & 0xFFFFFFFF)
        elif kind == "telemetry":
            out += bytes([OP_TELEMETRY])
        elif kind == "integral":   # bit 2 of the telemetry opcode: integral action off
            out += bytes([OP_TELEMETRY | (0 if op[1] else 4)])
        else:
            raise ValueError(f"unknown fuzz operation {kind!r}")
    return bytes(out)


def closed_loop_seed(des, core, lib: Path, ticks: int = 300, gait: str = "trot",
                     freq_Hz: float = 30.0, telemetry_every: int = 25, seed: int = 5) -> bytes:
    """A realistic seed: the ADC counts a closed-loop ``gait`` at ``freq_Hz`` (in air) feeds
    the core from init, as recorded by the SIL (compiled core ``lib`` in the loop), with
    the enabling command first, a telemetry read every ``telemetry_every`` ticks and
    integral action off for the third quarter."""
    plant = make_plant(des, [Trial(freq_Hz, False, gait)], seed)
    host = HostCore(lib, 1)
    ref = ref_index(core, gait, freq_Hz)
    host.command(ref, True)
    plant.reset()
    seg = Lockstep(plant, host).run(ticks)
    ops: list[tuple] = [("command", ref, 1)]
    for k in range(ticks):
        ops.append(("step", seg.vm_counts[k, 0], seg.v_counts[k, 0]))
        if (k + 1) % telemetry_every == 0:
            ops.append(("telemetry",))
        if k + 1 in (ticks // 2, 3 * ticks // 4):   # integral action off, then on again
            ops.append(("integral", k + 1 != ticks // 2))
    return encode_ops(ops)


@dataclass(frozen=True)
class FuzzRun:
    """Figures of one libFuzzer run (its own ``stat::`` and status lines)."""

    executions: int
    exec_per_s: float
    seconds: float
    cov: int                 # covered code edges (libFuzzer's ``cov:``)
    ft: int                  # features (``ft:``)
    corpus_units: int
    finding: str | None      # the sanitizer or harness message, None if clean
    crash_input: Path | None
    log: str


def have_clang() -> bool:
    return shutil.which(CLANG) is not None


def build_fuzzer(folder: Path, dac_lo: int | None = None, dac_hi: int | None = None,
                 extra_defs: str = "") -> Path:
    """``make`` the harness in ``folder/fuzz`` (copied there by codegen) with the DAC
    limits ``[dac_lo, dac_hi]`` (None: the generated header's) and ``extra_defs``
    (``-DFUZZ_...`` overrides); returns the executable."""
    fz = Path(folder) / "fuzz"
    if not (fz / "fuzz_core.c").exists():
        raise UserError(f"{folder}: no fuzz/fuzz_core.c; regenerate the folder with this hamrgen")
    limits = [f"DAC_MIN={dac_lo}"] if dac_lo is not None else []
    limits += [f"DAC_MAX={dac_hi}"] if dac_hi is not None else []
    limits += [f"EXTRA_DEFS={extra_defs}"] if extra_defs else []
    proc = subprocess.run(["make", "-s", "-C", str(fz), "-B", "fuzz_core", f"CLANG={CLANG}", *limits],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        hint = "" if dac_hi is not None else " (no <PREFIX>_DAC_MAX_DRIVE in the meta header? pass the DAC limits)"
        raise RuntimeError(f"building the fuzz harness failed{hint}:\n{proc.stderr[-2000:]}")
    return fz / "fuzz_core"


def build_for_core(folder: Path, core) -> Path:
    lo, hi = dac_range(core)
    return build_fuzzer(folder, lo, hi)


def run_fuzzer(exe: Path, corpus: Path, runs: int | None = None, seconds: float | None = None,
               seed: int = 1, work: Path | None = None, max_len: int | None = None) -> FuzzRun:
    """Run the harness from the seeds in ``corpus`` (read only: new units go to a scratch
    folder) for ``runs`` executions or ``seconds``; crash inputs land in ``work``."""
    work = Path(work or tempfile.mkdtemp(prefix="fuzz-"))
    new = work / "new"
    new.mkdir(parents=True, exist_ok=True)
    args = [str(exe), f"-seed={seed}", "-print_final_stats=1", f"-artifact_prefix={work}/",
            str(new), str(corpus)]
    if runs is not None:
        args.insert(1, f"-runs={runs}")
    if seconds is not None:
        args.insert(1, f"-max_total_time={int(seconds)}")
    if max_len is not None:
        args.insert(1, f"-max_len={max_len}")
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True,
                          env={**os.environ, "ASAN_OPTIONS": "detect_leaks=0"})
    wall = time.perf_counter() - t0
    log = proc.stderr
    stat = dict(re.findall(r"^stat::(\w+):\s*(\S+)", log, re.M))
    status = re.findall(r"cov: (\d+) ft: (\d+) corp: (\d+)/", log)
    cov, ft, units = (int(x) for x in status[-1]) if status else (0, 0, 0)
    finding = None
    crash = None
    if proc.returncode != 0:
        msg = [ln for ln in log.splitlines()
               if "runtime error:" in ln or ln.startswith("==") and "ERROR" in ln
               or ln.startswith("fuzz_core:") or "deadly signal" in ln]
        finding = "\n".join(msg[:3]) or log[-800:]
        m = re.search(r"Test unit written to (\S+)", log)
        crash = Path(m.group(1)) if m else None
    execs = int(stat.get("number_of_executed_units", 0))
    return FuzzRun(executions=execs, exec_per_s=execs / wall if wall > 0 else 0.0, seconds=wall,
                   cov=cov, ft=ft, corpus_units=units, finding=finding, crash_input=crash, log=log)
