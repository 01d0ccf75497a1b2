"""Processor-in-the-loop: the SIL's recorded input streams through Cortex-M images.

The host run records, per tick, what the firmware read (ADC counts of V^m and V of the 8
channels) and the events around it (the command of the experiment, ticks the firmware
missed). :func:`run` replays those streams through one harness (``cortex_m/pil_main.c``)
built for the host with gcc and for Cortex-M3 (mps2-an385) and Cortex-M4 (mps2-an386)
with arm-none-eabi-gcc at -O2 and -Os, run under ``qemu-system-arm -icount``. Every DAC
count and every telemetry byte of every stepped tick is compared with the host build's,
and the host build's DAC counts with the closed-loop SIL run's; the first difference is
named. SysTick around each tick gives its emulated instruction count (QEMU counts
instructions, not cycles: one instruction advances virtual time by 2^shift ns).

The stage is generic in the plant: its input is streams of ADC counts and events, however
they were recorded (:func:`nominal_streams`, :func:`fault_streams` record today's rig
experiments; any other recorder may build :class:`Stream` objects).

Beside the realistic streams :func:`run` replays :func:`adversarial_streams`: inputs chosen
for their cost, not their realism (ADC rails at 0 and full scale, full-range 16-bit counts,
missed ticks, the first tick with a command and every gate open). Their expected output is
the Python twin's (they were never run in closed loop), compared like the rest; the
published maximum is over both, so a real-time budget reads the worst tick the core can
take, not the worst of nice inputs. Mean and median stay those of the realistic streams.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen.codegen.render import core_sources
from hamrgen.codegen.twin import CoreTwin
from hamrgen.errors import UserError
from hamrgen.sil import faults
from hamrgen.sil.faults import CHECK_SECONDS
from hamrgen.sil.host import HostCore
from hamrgen.sil.lockstep import Lockstep
from hamrgen.sil.validation import (REPLICAS, SEED, batch_trials, make_plant, open_loop_drive,
                                    ref_index, trial_ticks)
from hamrgen.robot.shape import N_CHANNELS
# the stream format is every target's (targets/streams.py); its names stay readable here
from hamrgen.targets.streams import (OP_COMMAND, OP_MISSED, OP_RESET, OP_STEP,  # noqa: F401
                                     REC_BYTES, Stream, twin_outputs)

MAGIC = 0x4C495048             # "HPIL"
#: an output record (pil_main.c's PIL_OUT_*): the DAC counts (uint16), the tick's SysTick
#: counts (uint32), the core's telemetry record
OUT_TIME = 2 * N_CHANNELS
OUT_TEL = OUT_TIME + 4
#: one instruction = 2^10 ns of virtual time = 25.6 SysTick counts at 25 MHz: a tick's
#: count of instructions is exact after rounding (reads are 1/25.6 instruction apart)
ICOUNT_SHIFT = 10
SYSTICK_HZ = 25_000_000
BOARDS = {"cortex-m3": "mps2-an385", "cortex-m4": "mps2-an386"}
CPU_FLAGS = {"cortex-m3": ["-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"],
             "cortex-m4": ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]}
OPT_LEVELS = ("-O2", "-Os")
WARN = "-std=c99 -Wall -Wextra -Wconversion -Wsign-conversion -Wshadow -pedantic -Werror".split()
QEMU_TIMEOUT_S = 600


class PilMismatch(UserError):
    """A Cortex-M image's output differs from the host run's (exit 1, like a SIL mismatch)."""

    exit_code = 1


def nominal_streams(des, core, lib: Path, replicas: int | None = None) -> list[Stream]:
    """The SIL validation's streams: every experiment (:func:`validation.validate`'s
    batches, same plant seed, so the very ticks the SIL stage ran) and the first
    ``replicas`` of its noise realisations (default: all)."""
    return [s for f in des.reference_set.freqs_Hz for s in _nominal_batch(des, core, lib, f, replicas)]


def _nominal_batch(des, core, lib: Path, f: float, replicas: int | None) -> list[Stream]:
    """:func:`nominal_streams` of one stride frequency (one lockstep batch)."""
    trials = batch_trials(f, des.reference_set.gaits)
    n = trial_ticks(f, des.robot.loop_hz)
    plant = make_plant(des, trials, SEED)
    drive = open_loop_drive(plant, trials, n, des.u0_V)
    host = HostCore(lib, len(trials))
    refs = [ref_index(core, t.gait, t.freq_Hz) if t.gait else 0 for t in trials]
    for b, t in enumerate(trials):
        if t.gait is not None:
            host.integral(t.integral, which=[b])
            host.command(refs[b], True, which=[b])
    plant.reset()
    seg = Lockstep(plant, host).run(n, dac_override=drive)
    return _streams_of(core, [(t, (seg.vm_counts[:, b], seg.v_counts[:, b], seg.fw_dac[:, b]))
                              for b, t in enumerate(trials)], replicas)


def _streams_of(core, batch: list, replicas: int | None) -> list[Stream]:
    """The streams of one batch's trials [(trial, (vm, v, fw_dac)), ...] (``REPLICAS`` of
    each experiment in a row), the first ``replicas`` realisations of each."""
    keep = REPLICAS if replicas is None else min(int(replicas), REPLICAS)
    out: list[Stream] = []
    for b, (t, (vm, v, dac)) in enumerate(batch):
        r = b % REPLICAS
        if r >= keep:
            continue
        ops = np.zeros(len(vm), np.uint8)
        if t.gait is not None:
            ops[0] = OP_COMMAND
        ref = ref_index(core, t.gait, t.freq_Hz) if t.gait else 0
        out.append(Stream(f"{t.label} #{r}", "nominal", ops, np.array(vm), np.array(v), np.array(dac),
                          ref, int(t.gait is not None), r, t.freq_Hz, integral=t.integral))
    return out


def sil_streams(des, core, validation, replicas: int | None = None) -> list[Stream] | None:
    """:func:`nominal_streams` taken from the SIL stage's own runs (``validation``: its
    :class:`hamrgen.sil.validation.Validation`, which keeps what the firmware read and
    wrote), so the build does not run them twice; None if that validation is not the one
    the PIL replays (other realisations, seed or frequencies)."""
    counts = getattr(validation, "counts", None)
    if (not counts or validation.replicas != REPLICAS or validation.seed != SEED
            or sorted(counts) != sorted(des.reference_set.freqs_Hz)):
        return None
    for f in des.reference_set.freqs_Hz:   # the very experiments, in the batch's order
        if [t for t, _ in counts[f]] != batch_trials(f, des.reference_set.gaits):
            return None
    return [s for f in des.reference_set.freqs_Hz for s in _streams_of(core, counts[f], replicas)]


def recorded_streams(des, core, lib: Path, replicas: int | None = None,
                     fault_names: list[str] | None = None, after_s: float | None = None,
                     workers: int | None = None, nominal: list[Stream] | None = None) -> list[Stream]:
    """:func:`nominal_streams` (or ``nominal``, those streams recorded already:
    :func:`sil_streams`) then :func:`fault_streams`, in that order, their lockstep runs on
    ``workers`` threads (default: one per core; the native loop releases the GIL)."""
    with ThreadPoolExecutor(max_workers=max(1, workers or os.cpu_count() or 1)) as pool:
        parts = ([] if nominal is not None else
                 [pool.submit(_nominal_batch, des, core, lib, f, replicas)
                  for f in des.reference_set.freqs_Hz])
        parts += [pool.submit(fault_streams, des, core, lib, [nm], after_s)
                  for nm in (fault_names or list(faults.FAULTS))]
        return [*(nominal or []), *(s for part in parts for s in part.result())]


def fault_streams(des, core, lib: Path, names: list[str] | None = None,
                  after_s: float | None = None) -> list[Stream]:
    """The fault campaign's faulted runs (:mod:`hamrgen.sil.faults`), up to ``after_s``
    after the fault (default: the campaign's own twin and sanitizer window)."""
    after = faults.CHECK_SECONDS if after_s is None else after_s
    out = []
    for name in names or list(faults.FAULTS):
        r = faults._run(des, core, lib, name, after_s=after)
        dropped = np.asarray(r["dropped"], bool)
        ops = np.where(dropped, OP_MISSED, OP_STEP).astype(np.uint8)
        ops[np.argmax(~dropped)] = OP_COMMAND      # the trot command before the first step
        out.append(Stream(f"fault {name}", "fault", ops, r["vm"].astype(np.uint16),
                          r["v"].astype(np.uint16), r["fw"][~dropped].astype(np.uint16),
                          int(r["ref"]), 1, 0, faults.FREQ_HZ, int(r["n0"] + r["n1"])))
    return out


#: the adversarial streams' seed and length (ticks per long stream)
ADV_SEED = 21
ADV_TICKS = 1000


def _first_tick_all_gates_open(core, ref: int, rng: np.random.Generator,
                               candidates: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """An ADC sample (8,) x 2 whose first tick after init, commanded, leaves every
    transmission's innovation within the gate (the twin says so): the first-tick branch
    (carried samples set from the sample) with every gate open. The legs are independent,
    so each leg's 4 counts come from the first of ``candidates`` random samples (one twin
    instance each) that opens its gate."""
    twin = CoreTwin(core, candidates)
    twin.command(ref, True)
    vm = rng.integers(0, core.adc_max + 1, (candidates, N_CHANNELS))
    v = rng.integers(0, core.adc_max + 1, (candidates, N_CHANNELS))
    twin.step(vm, v)
    is_open = twin.telemetry()["gate_open"] != 0             # (candidates, legs)
    if not is_open.any(axis=0).all():
        raise RuntimeError(f"PIL: no ADC sample of {candidates} opens every gate on the first tick")
    pick = np.argmax(is_open, axis=0)                         # per leg
    rows = np.repeat(pick, 2)                                 # its 2 channels
    cols = np.arange(N_CHANNELS)
    return vm[rows, cols].astype(np.uint16), v[rows, cols].astype(np.uint16)


def adversarial_streams(core, seed: int = ADV_SEED, ticks: int = ADV_TICKS) -> list[Stream]:
    """Streams chosen for their cost, each from init with the command on its first tick
    (every reference enabled; the expected DAC and telemetry are the twin's,
    :func:`~hamrgen.targets.streams.twin_outputs`):

    * ``rails``: every channel at 0 or full scale, in blocks of all-low / all-high and then
      independently per channel and tick (the gate shuts and reopens, the recovery gain
      runs, the drive sits on its limits);
    * ``16-bit noise``: every count uniform in [0, 65535] (the input saturation every tick);
    * ``missed ticks``: in-range noise with ticks missed (1 before every other step, bursts
      of 3), the resync and the phase advance across stride boundaries;
    * ``first tick``: per reference, the first tick after init with its command and every
      gate open, then two more; and the same after a missed tick reported first (whose
      resync shuts the gates)."""
    rng = np.random.default_rng(seed)
    amax = int(core.adc_max)
    n_refs = len(core.refs)
    specs: list[tuple] = []

    def add(name: str, ops, vm, v, ref: int) -> None:
        specs.append((name, np.asarray(ops, np.uint8), np.asarray(vm, np.uint16),
                      np.asarray(v, np.uint16), ref))

    def commanded(n: int) -> np.ndarray:
        ops = np.zeros(n, np.uint8)
        ops[0] = OP_COMMAND
        return ops

    half = ticks // 2
    block = (np.arange(half) // 25) % 2 * amax                      # 25 ticks low, 25 high
    rails_vm = np.concatenate([np.repeat(block[:, None], N_CHANNELS, 1),
                               rng.integers(0, 2, (ticks - half, N_CHANNELS)) * amax])
    rails_v = np.concatenate([np.repeat(block[::-1, None], N_CHANNELS, 1),
                              rng.integers(0, 2, (ticks - half, N_CHANNELS)) * amax])
    add("rails", commanded(ticks), rails_vm, rails_v, 0)
    add("16-bit noise", commanded(ticks), rng.integers(0, 65536, (ticks, N_CHANNELS)),
        rng.integers(0, 65536, (ticks, N_CHANNELS)), n_refs - 1)
    ops = commanded(ticks)
    k = np.arange(ticks)
    ops[(k % 2 == 1) & (k < half)] = OP_MISSED
    ops[(k >= half) & (k % 7 >= 4)] = OP_MISSED
    add("missed ticks", ops, rng.integers(0, amax + 1, (ticks, N_CHANNELS)),
        rng.integers(0, amax + 1, (ticks, N_CHANNELS)), n_refs // 2)
    for ref in range(n_refs):
        vm, v = _first_tick_all_gates_open(core, ref, rng)
        for missed_first in (False, True):   # after a missed tick the resync shuts the gates
            ops = np.array([OP_MISSED, OP_COMMAND, OP_STEP, OP_STEP] if missed_first
                           else [OP_COMMAND, OP_STEP, OP_STEP], np.uint8)
            n = len(ops)
            add(f"first tick, ref {ref}{', after a missed tick' if missed_first else ''}", ops,
                np.repeat(vm[None], n, 0), np.repeat(v[None], n, 0), ref)
    # the expected outputs: every stream side by side in one twin
    outputs = twin_outputs(core, [(ops, vm, v, ref, 1, True) for _, ops, vm, v, ref in specs])
    return [Stream(f"adversarial {name}", "adversarial", ops, vm, v, dac, ref, 1, twin_tel=tel)
            for (name, ops, vm, v, ref), (dac, tel) in zip(specs, outputs)]


def _run(cmd: list[str], cwd: Path | None = None, timeout: float | None = None) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}")
    return proc.stdout + proc.stderr


def _core_sources(fw: Path) -> list[Path]:
    """The generated core's C files, as the folder's manifest (core.json) names them."""
    return core_sources(Path(fw))


def build_host_harness(fw: Path, core, out: Path) -> Path:
    """pil_main.c with the core for the host (gcc -O2)."""
    exe = out / "pil_host"
    _run(["gcc", *WARN, "-O2", f"-I{fw}", "-o", str(exe),
          *map(str, _core_sources(fw)), str(fw / "cortex_m/pil_main.c")])
    return exe


def build_image(fw: Path, core, target: str, opt: str, out: Path) -> Path:
    """pil_main.c with the core for ``target`` at ``opt`` (semihosting: newlib's rdimon)."""
    elf = out / f"pil_{target}{opt}.elf"
    _run(["arm-none-eabi-gcc", *WARN, opt, *CPU_FLAGS[target], f"-I{fw}",
          f"-I{fw}/cortex_m", "-o", str(elf), *map(str, _core_sources(fw)),
          str(fw / "cortex_m/pil_main.c"), str(fw / "cortex_m/startup.c"),
          "-T", str(fw / "cortex_m/link.ld"), "--specs=rdimon.specs", "-lc", "-lrdimon"])
    return elf


@dataclass(frozen=True)
class Output:
    """Per stepped tick: DAC counts (N, channels), raw telemetry bytes (N, T), SysTick counts (N,)."""

    dac: np.ndarray
    tel: np.ndarray
    counts: np.ndarray
    base: int


def read_output(path: Path) -> Output:
    raw = np.fromfile(path, np.uint8)
    head = raw[:16].view("<u4")
    if len(head) < 4 or head[0] != MAGIC:
        raise RuntimeError(f"{path}: not a PIL output file")
    rec, tel = int(head[1]), int(head[2])
    body = raw[16:]
    if len(body) % rec:
        raise RuntimeError(f"{path}: truncated ({len(body)} bytes is not a multiple of {rec})")
    body = body.reshape(-1, rec)
    return Output(body[:, :OUT_TIME].copy().view("<u2"), body[:, OUT_TEL:OUT_TEL + tel],
                  body[:, OUT_TIME:OUT_TEL].copy().view("<u4")[:, 0], int(head[3]))


def run_host(exe: Path, inp: Path, work: Path) -> Output:
    work.mkdir(parents=True, exist_ok=True)
    _run([str(exe), str(inp), str(work / "pil_out.bin")])
    return read_output(work / "pil_out.bin")


def run_qemu(elf: Path, board: str, inp: Path, work: Path) -> Output:
    """The image under QEMU with semihosting; files are named relative to ``work``."""
    work.mkdir(parents=True, exist_ok=True)
    link = work / "pil_in.bin"
    if not link.exists():
        link.symlink_to(inp)
    _run(["qemu-system-arm", "-M", board, "-nographic", "-monitor", "none",
          "-semihosting-config", "enable=on,target=native",
          "-icount", f"shift={ICOUNT_SHIFT},sleep=off", "-kernel", str(elf)],
         cwd=work, timeout=QEMU_TIMEOUT_S)
    return read_output(work / "pil_out.bin")


def instructions(out: Output) -> np.ndarray:
    """Emulated instructions of each tick: SysTick counts (less an empty measurement's)
    x 2^-shift ns per instruction, exact to the instruction."""
    ns_per_count = 1e9 / SYSTICK_HZ
    return np.rint((out.counts.astype(np.int64) - out.base) * ns_per_count
                   / 2 ** ICOUNT_SHIFT).astype(np.int64)


def _locate(streams: list[Stream], i: int) -> str:
    """Stepped tick ``i`` of the concatenation -> 'stream name, tick k'."""
    for s in streams:
        if i < s.steps:
            k = int(np.flatnonzero(s.ops != OP_MISSED)[i])
            return f"{s.name}, tick {k}"
        i -= s.steps
    return f"stepped tick {i} past the end"


def first_difference(streams: list[Stream], a: Output, b: Output, what: str) -> tuple[int, str | None]:
    """(ticks that differ, the first difference named) between host ``a`` and ``b``."""
    if a.dac.shape != b.dac.shape or a.tel.shape != b.tel.shape:
        return max(len(a.dac), len(b.dac)), (f"{what}: {len(b.dac)} ticks of {b.tel.shape[1]} "
                                             f"telemetry bytes, host {len(a.dac)} of {a.tel.shape[1]}")
    bad_dac = np.any(a.dac != b.dac, axis=1)
    bad = bad_dac | np.any(a.tel != b.tel, axis=1)
    n = int(np.count_nonzero(bad))
    if n == 0:
        return 0, None
    i = int(np.argmax(bad))
    if bad_dac[i]:
        c = int(np.argmax(a.dac[i] != b.dac[i]))
        detail = f"DAC channel {c}: host {a.dac[i, c]}, {what} {b.dac[i, c]}"
    else:
        j = int(np.argmax(a.tel[i] != b.tel[i]))
        detail = f"telemetry byte {j}: host {a.tel[i, j]}, {what} {b.tel[i, j]}"
    return n, f"{_locate(streams, i)}: {detail}"


@dataclass(frozen=True)
class ImageResult:
    target: str
    opt: str
    board: str
    ticks: int
    mismatches: int
    first_mismatch: str | None
    mean: float                # mean, median and p99: the realistic (recorded) streams
    median: float
    max: int                   # the bound: max over the realistic and adversarial streams
    p99: float
    worst_tick: str            # where the maximum occurred
    mean_by_kind: dict         # "nominal" / "fault" / "adversarial" -> mean instructions
    text_bytes: int            # .text of the whole image (core, harness, newlib)
    qemu_seconds: float
    max_realistic: int = 0     # max over the recorded streams alone
    max_adversarial: int = 0   # max over the adversarial streams alone (0: none replayed)
    worst_realistic_tick: str = "-"

    @property
    def label(self) -> str:
        return f"{self.target} {self.opt}"


@dataclass(frozen=True)
class PilResult:
    streams: tuple[tuple[str, str, int, int], ...]   # (name, kind, ticks, stepped ticks)
    host_vs_sil_mismatches: int
    host_vs_sil_first: str | None
    images: tuple[ImageResult, ...]
    subsample: str
    seconds: float
    instructions: dict = field(default_factory=dict, repr=False, compare=False)  # label -> (N,)
    inputs: tuple = field(default=(), repr=False, compare=False)   # the given or recorded Streams

    @property
    def ticks(self) -> int:
        return sum(s[3] for s in self.streams)

    @property
    def ok(self) -> bool:
        return self.host_vs_sil_mismatches == 0 and all(i.mismatches == 0 for i in self.images)

    def recorded(self, label: str) -> np.ndarray:
        """Per-tick instructions of image ``label`` on the given (recorded) streams alone:
        they come first, the adversarial ones after them."""
        n = sum(s[3] for s in self.streams if s[1] != "adversarial")
        return self.instructions[label][:n]

    def first_failure(self) -> str | None:
        if self.host_vs_sil_mismatches:
            return f"host replay vs SIL run: {self.host_vs_sil_first}"
        for im in self.images:
            if im.mismatches:
                return f"{im.label}: {im.mismatches} ticks differ; first at {im.first_mismatch}"
        return None

    def document(self) -> dict:
        return {"ticks": self.ticks, "streams": len(self.streams),
                "nominal_streams": sum(s[1] == "nominal" for s in self.streams),
                "fault_streams": sum(s[1] == "fault" for s in self.streams),
                "adversarial_streams": sum(s[1] == "adversarial" for s in self.streams),
                "missed_ticks": sum(s[2] - s[3] for s in self.streams if s[1] != "adversarial"),
                "adversarial_ticks": sum(s[3] for s in self.streams if s[1] == "adversarial"),
                "host_vs_sil_mismatches": self.host_vs_sil_mismatches,
                "subsample": self.subsample, "icount_shift": ICOUNT_SHIFT,
                "seconds": round(self.seconds, 1), "ok": self.ok,
                "first_failure": self.first_failure(),
                "images": [{"target": i.target, "opt": i.opt, "board": i.board, "ticks": i.ticks,
                            "mismatches": i.mismatches, "first_mismatch": i.first_mismatch,
                            "instructions": {"mean": round(i.mean, 1), "median": i.median,
                                             "max": i.max, "p99": i.p99,
                                             "max_realistic": i.max_realistic,
                                             "max_adversarial": i.max_adversarial,
                                             "worst_realistic_tick": i.worst_realistic_tick,
                                             "mean_by_kind": {k: round(v, 1)
                                                              for k, v in i.mean_by_kind.items()}},
                            "worst_tick": i.worst_tick, "image_text_bytes": i.text_bytes,
                            "qemu_seconds": round(i.qemu_seconds, 1)} for i in self.images]}


def tools_missing() -> list[str]:
    return [t for t in ("gcc", "arm-none-eabi-gcc", "qemu-system-arm") if shutil.which(t) is None]


def run(des, core, lib: Path, fw: Path, replicas: int | None = None,
        fault_names: list[str] | None = None, after_s: float | None = None,
        targets: tuple[str, ...] = ("cortex-m3", "cortex-m4"), opts: tuple[str, ...] = OPT_LEVELS,
        streams: list[Stream] | None = None, adversarial: bool = True,
        progress: Callable[[str], None] | None = None,
        nominal: list[Stream] | None = None) -> PilResult:
    """Record (unless ``streams`` are given), replay on the host and on every image, compare.
    ``nominal``: the nominal streams taken from the SIL stage's runs (:func:`sil_streams`;
    only the fault campaign's are then recorded here).
    ``adversarial``: append :func:`adversarial_streams` (after the given streams, so a
    position in the realistic ones is the same either way). The harness and the images
    are cross-compiled (gcc processes, in threads) while the streams are recorded."""
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    fw = Path(fw)
    if streams is not None and not streams:
        raise UserError("PIL: no input streams to replay")
    jobs = [(t, o) for t in targets for o in opts]
    with tempfile.TemporaryDirectory(prefix="hamr-pil-") as tmp, \
            ThreadPoolExecutor(max_workers=2) as builds:
        work = Path(tmp)
        say(f"PIL: building the harness for the host and {len(jobs)} Cortex-M images")
        host_exe = builds.submit(build_host_harness, fw, core, work)
        elf_futs = {j: builds.submit(build_image, fw, core, j[0], j[1], work) for j in jobs}
        if streams is None:
            say("PIL: recording the SIL's input streams (nominal experiments, fault campaign)"
                if nominal is None else
                f"PIL: the SIL stage's {len(nominal)} nominal streams; recording the fault campaign's")
            streams = recorded_streams(des, core, lib, replicas, fault_names, after_s,
                                       nominal=nominal)
        if not streams:
            raise UserError("PIL: no input streams to replay")
        inputs = tuple(streams)
        if adversarial:
            say("PIL: adversarial streams (rails, 16-bit noise, missed ticks, first ticks) and their twin output")
            streams = [*streams, *adversarial_streams(core)]
        inp = work / "streams.bin"
        with open(inp, "wb") as fh:
            for s in streams:
                fh.write(s.records())
        elfs = {j: f.result() for j, f in elf_futs.items()}
        host_exe = host_exe.result()
        host = run_host(host_exe, inp, work / "host")
        sil_dac = np.concatenate([s.sil_dac for s in streams]).astype(np.uint16)
        n_sil, first_sil = 0, None
        if host.dac.shape != sil_dac.shape:
            n_sil, first_sil = len(sil_dac), (f"host replay stepped {len(host.dac)} ticks, "
                                              f"the SIL run {len(sil_dac)}")
        elif np.any(host.dac != sil_dac):
            bad = np.any(host.dac != sil_dac, axis=1)
            n_sil = int(bad.sum())
            i = int(np.argmax(bad))
            c = int(np.argmax(host.dac[i] != sil_dac[i]))
            first_sil = (f"{_locate(streams, i)}: DAC channel {c}: SIL {sil_dac[i, c]}, "
                         f"host replay {host.dac[i, c]}")
        if n_sil == 0:   # the twin's telemetry of the streams that carry it, byte for byte
            at = 0
            for st in streams:
                if st.twin_tel is not None:
                    bad = np.any(host.tel[at:at + st.steps] != st.twin_tel, axis=1)
                    if bad.any():
                        i = at + int(np.argmax(bad))
                        j = int(np.argmax(host.tel[i] != st.twin_tel[i - at]))
                        n_sil += int(bad.sum())
                        first_sil = first_sil or (f"{_locate(streams, i)}: telemetry byte {j}: twin "
                                                  f"{st.twin_tel[i - at, j]}, host replay {host.tel[i, j]}")
                at += st.steps
        kinds = np.concatenate([np.full(s.steps, s.kind) for s in streams])
        say(f"PIL: {len(host.dac)} ticks of {len(streams)} streams through "
            + ", ".join(f"{t} {o}" for t, o in jobs) + " under QEMU")

        def one(job):
            t, o = job
            t0 = time.perf_counter()
            out = run_qemu(elfs[job], BOARDS[t], inp, work / f"q_{t}{o}")
            secs = time.perf_counter() - t0
            n_bad, first = first_difference(streams, host, out, f"{t} {o}")
            ins = instructions(out) if len(out.counts) == len(host.dac) else np.zeros(0, np.int64)
            (work / f"q_{t}{o}" / "pil_out.bin").unlink()
            size = _run(["arm-none-eabi-size", str(elfs[job])]).splitlines()[1].split()
            return job, n_bad, first, ins, secs, int(size[0])

        images, arrays = [], {}
        with ThreadPoolExecutor(max_workers=2) as ex:
            for (t, o), n_bad, first, ins, secs, text in ex.map(one, jobs):
                real = kinds != "adversarial"
                if len(ins) and real.any():
                    w = int(np.argmax(ins))
                    wr = int(np.flatnonzero(real)[np.argmax(ins[real])])
                    adv = ins[~real]
                    stats = dict(mean=float(ins[real].mean()), median=float(np.median(ins[real])),
                                 max=int(ins.max()), p99=float(np.percentile(ins[real], 99)),
                                 worst_tick=_locate(streams, w),
                                 max_realistic=int(ins[wr]), worst_realistic_tick=_locate(streams, wr),
                                 max_adversarial=int(adv.max()) if len(adv) else 0,
                                 mean_by_kind={k: float(ins[kinds == k].mean())
                                               for k in ("nominal", "fault", "adversarial")
                                               if np.any(kinds == k)})
                else:
                    stats = dict(mean=0.0, median=0.0, max=0, p99=0.0, worst_tick="-", mean_by_kind={})
                im = ImageResult(t, o, BOARDS[t], len(host.dac), n_bad, first, text_bytes=text,
                                 qemu_seconds=secs, **stats)
                images.append(im)
                arrays[im.label] = ins
    sub = ("every stream of the SIL validation" if replicas is None
           else f"the first {replicas} noise realisation(s) of each SIL experiment")
    sub += (f"; fault runs up to {CHECK_SECONDS if after_s is None else after_s:g} s after the "
            "fault (the campaign's twin/sanitizer window)")
    return PilResult(tuple((s.name, s.kind, len(s.ops), s.steps) for s in streams), n_sil, first_sil,
                     tuple(images), sub, time.perf_counter() - t_start, arrays, inputs)


def format_table(res: PilResult) -> str:
    lines = [f"# PIL: {res.ticks} stepped ticks of {len(res.streams)} recorded streams ({res.subsample}); "
             f"host replay vs SIL: {res.host_vs_sil_mismatches} mismatches",
             "# per-tick emulated instructions (QEMU -icount, not cycles) of hamr_ctrl_missed + hamr_ctrl_step",
             "# mean, median, p99 and realistic max: the recorded streams; adversarial max: "
             "rails, 16-bit noise, missed ticks, first ticks (twin-checked); max = the larger",
             f"{'target':10} {'opt':4} {'mismatches':>10} {'mean':>8} {'median':>7} {'p99':>7} "
             f"{'real max':>8} {'adv max':>7}  worst tick"]
    for i in res.images:
        lines.append(f"{i.target:10} {i.opt:4} {i.mismatches:10d} {i.mean:8.1f} {i.median:7.0f} "
                     f"{i.p99:7.0f} {i.max_realistic:8d} {i.max_adversarial:7d}  {i.worst_tick}")
    return "\n".join(lines)


def figure(res: PilResult, path: Path) -> None:
    """Histogram of per-tick instructions, one line per image (log count axis)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4))
    arrays = [a for a in res.instructions.values() if len(a)]
    if arrays:
        lo, hi = min(int(a.min()) for a in arrays), max(int(a.max()) for a in arrays)
        bins = np.arange(lo - lo % 10, hi + 20, 10)
        for label, a in res.instructions.items():
            if len(a):
                ax.hist(a, bins=bins, histtype="step", label=f"{label} (mean {a.mean():.0f}, max {a.max()})")
    ax.set_yscale("log")
    ax.set_xlabel("emulated instructions per tick (QEMU -icount; not cycles)")
    ax.set_ylabel("ticks")
    ax.set_title(f"PIL: {res.ticks} recorded ticks (SIL experiments and fault campaign)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
