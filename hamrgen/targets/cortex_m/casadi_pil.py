"""The CasADi comparison on the PIL's recorded streams.

The same tick IR the fixed-point core is printed from, as one CasADi function
(:mod:`hamrgen.codegen.casadi_tick`), code-generated as float and double C and replayed
through the streams the fixed-point PIL replays (:mod:`hamrgen.targets.cortex_m.pil`: the SIL
experiments' and the fault campaign's ADC counts, commands and missed ticks) by one harness
(``targets/cortex_m/casadi_pil.c``), built for the host (gcc, double) and for Cortex-M3 (soft-float) and
Cortex-M4 (hard-float FPv4-SP: single precision in hardware, double in software) at -O2,
under ``qemu-system-arm -icount`` with SysTick around each tick (pil.py's method: exact
emulated instruction counts, not cycles).

What CasADi's function does not do is done around it, from Python: each stream's commands,
missed ticks and resets go through the float core's sequencer
(:class:`hamrgen.codegen.floatloop.FloatCore`, the Sequencer the integer twin shares with
the C core): per stepped tick the reference and feed-forward table values (legs x [xr 4,
uf 2], the IR's input order), the resync flag (ticks were missed before it), the enable and
the first tick after a reset go into the input file. The harness zeroes the state at a
reset to the state ``tick_init`` gives for the first tick's ADC counts (the IR's first-tick
rule: the previous samples are the first tick's, the rest zero), calls ``tick`` and outputs
u_0 while disabled.

**Measured span** (per tick): ADC counts to floating point, the CasADi call, the copy of the
carried state, the DAC counts (clip, u_0 while disabled). **Not in it**: the sequencer, the
table lookup and the missed-tick bookkeeping, which the fixed-point core's span
(``hamr_ctrl_missed`` + ``hamr_ctrl_step``) includes, as well as its ADC saturation and
telemetry (and its first-tick rule, here the reset's ``tick_init``): this favours CasADi.

**Correctness** (a failure fails the run): the host build (double) must give the float
core's DAC counts, stepped in Python on the same streams, on every tick but rare rounding
ties (:data:`HOST_MAX_DIFF_COUNTS`, :data:`HOST_MAX_DIFF_FRACTION`). On the targets the
largest |DAC_casadi - DAC_fixed| against the fixed-point core is reported (a sanity figure,
not a gate: the fixed-point and float arithmetic differ).
"""

from __future__ import annotations

import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from hamrgen.codegen.casadi_tick import casadi_first_state, casadi_tick, ref_size, state_size, table_inputs
from hamrgen.codegen.floatloop import FloatCore
from hamrgen.errors import UserError
from hamrgen.targets.cortex_m import pil
from hamrgen.robot.shape import N_CHANNELS, N_LEGS
from hamrgen.targets.cortex_m.pil import OP_COMMAND, OP_MISSED, Stream
from hamrgen.targets.streams import REC_BYTES, REC_V, REC_VM

HARNESS = Path(__file__).with_name("casadi_pil.c")
PRECISIONS = ("float", "double")
TARGETS = ("cortex-m3", "cortex-m4")
OPT = "-O2"
FIRST, ENABLED, RESYNC, INTEGRATE = 1, 2, 4, 8   # flags of an input record (casadi_pil.c)
#: the host double build against the float core: ticks may differ by a rounding tie (a
#: DAC command within ~1e-12 of a half count), one count, on at most this fraction of ticks
HOST_MAX_DIFF_COUNTS = 1
HOST_MAX_DIFF_FRACTION = 1e-4
FPU = {"cortex-m3": "soft-float", "cortex-m4": "hard-float FPv4-SP"}
MEASURED_SPAN = ("ADC counts to floating point, the CasADi tick, the copy of the carried state, "
                 "DAC clip and u_0 while disabled; the sequencer, reference/feed-forward table "
                 "lookup and missed-tick bookkeeping are done in Python, and the reset state "
                 "(first-tick rule, tick_init) outside the span: not measured, while the "
                 "fixed-point core's span includes them (and its ADC saturation and telemetry): "
                 "this favours CasADi")


@dataclass(frozen=True)
class Inputs:
    """Per stepped tick of the concatenated streams: record ``flags`` (N,), ADC counts
    ``vm``, ``v`` (N, 8), reference inputs ``ref`` (N, legs x 6) and the float core's DAC
    counts ``float_dac`` (N, 8)."""

    flags: np.ndarray
    vm: np.ndarray
    v: np.ndarray
    ref: np.ndarray
    float_dac: np.ndarray

    def records(self) -> bytes:
        """casadi_pil.c's input records."""
        n, n_ref = self.ref.shape
        # the PIL's record (streams.py: REC_*) with the flags for the op, then the references
        rec = np.zeros((n, REC_BYTES + 8 * n_ref), np.uint8)
        rec[:, 0] = self.flags
        rec[:, REC_VM:REC_V] = np.ascontiguousarray(self.vm, "<u2").view(np.uint8).reshape(n, -1)
        rec[:, REC_V:REC_BYTES] = np.ascontiguousarray(self.v, "<u2").view(np.uint8).reshape(n, -1)
        rec[:, REC_BYTES:] = np.ascontiguousarray(self.ref, "<f8").view(np.uint8).reshape(n, 8 * n_ref)
        return rec.tobytes()


def reference_inputs(des, core, streams: list[Stream]) -> Inputs:
    """Replay every stream's ops through :class:`FloatCore` (all streams as one batch,
    stream b's k-th stepped tick at iteration k: missed ticks are not stepped, they are
    reported before the next step as the harness reports them to the core). ADC counts
    are saturated at the ADC full scale first, as the core does (a no-op on recorded
    streams, whose counts come from the rig's 12-bit ADC)."""
    progs = core.programs
    steps = np.array([s.steps for s in streams])
    offset = np.concatenate([[0], np.cumsum(steps)])
    n, length, b_all = int(offset[-1]), int(steps.max()), len(streams)
    vm = np.zeros((length, b_all, N_CHANNELS), np.uint16)
    v = np.zeros((length, b_all, N_CHANNELS), np.uint16)
    missed = np.zeros((length, b_all), np.uint64)
    command = np.zeros((length, b_all), bool)
    for b, s in enumerate(streams):
        at = np.flatnonzero(s.ops != OP_MISSED)
        vm[:len(at), b] = np.minimum(s.vm[at], core.adc_max)
        v[:len(at), b] = np.minimum(s.v[at], core.adc_max)
        missed[:len(at), b] = np.diff(np.concatenate([[-1], at])) - 1
        command[:len(at), b] = s.ops[at] == OP_COMMAND
    fc = FloatCore(des, core, b_all)
    flags = np.zeros(n, np.uint8)
    xr = np.zeros((n, N_LEGS, 4))
    uf = np.zeros((n, N_LEGS, 2))
    ath = np.zeros((n, N_LEGS))
    sgon = np.zeros(n)
    lrn: dict[str, np.ndarray] = {name: np.zeros((n, N_LEGS)) for name in table_inputs(progs[0])
                                  if name in progs[0].c_inputs or name == "lz"}
    dac = np.zeros((n, N_CHANNELS), np.int32)
    for k in range(length):
        for b in np.flatnonzero(command[k]):
            fc.integral(streams[b].integral, which=[b])
            if fc.command(streams[b].ref, bool(streams[b].enable), which=[b]) != 0:
                raise UserError(f"CasADi PIL: {streams[b].name}: reference {streams[b].ref} is "
                                f"not one of the design's {len(core.refs)}")
        if missed[k].any():
            fc.seq.missed(missed[k])
        d = fc.step(vm[k], v[k])
        live = np.flatnonzero(k < steps)
        rows = offset[live] + k
        dac[rows] = d[live]
        xr[rows], uf[rows] = fc.x_ref[live], fc.u_f_V[live]
        ath[rows] = fc.anchor_m[live]
        if fc.guard_table is not None:
            sgon[rows] = fc.guard_table[fc.seq.ref[live]]
        if fc.learn is not None:
            for name, col in lrn.items():
                col[rows] = (np.repeat(fc.learn_zeroed[live, None], N_LEGS, axis=1) if name == "lz"
                             else np.broadcast_to(fc.learn_in[name], (b_all, N_LEGS))[live])
        flags[rows] = ((FIRST if k == 0 else 0) | np.where(fc.seq.enabled[live], ENABLED, 0)
                       | np.where(fc.seq.resync[live], RESYNC, 0)
                       | np.where(fc.seq.run[live], INTEGRATE, 0))
    cols = []   # the CasADi function's ref vector: per leg, the IR's table inputs in order
    for leg, p in enumerate(progs):
        for name in p.inputs:
            if name[:2] == "xr":
                cols.append(xr[:, leg, int(name[2:])])
            elif name[:2] == "uf":
                cols.append(uf[:, leg, int(name[2:])])
            elif name == "ath":
                cols.append(ath[:, leg])
            elif name == "sgon":
                cols.append(sgon)
        for name in table_inputs(p):
            if name in lrn:
                cols.append(lrn[name][:, leg])
    ref = np.stack(cols, axis=1)
    assert ref.shape[1] == ref_size(progs)
    return Inputs(flags, np.concatenate([vm[:k, b] for b, k in enumerate(steps)]),
                  np.concatenate([v[:k, b] for b, k in enumerate(steps)]), ref, dac)


def generate(core, out: Path, precision: str) -> Path:
    """CasADi's C of ``tick`` and ``tick_init`` (two files, each with its own internal
    symbols) in ``precision``, in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for fn in (casadi_tick(core.programs), casadi_first_state(core.programs)):
        cg = ca.CodeGenerator(f"{fn.name()}.c", {"casadi_real": precision, "with_header": True,
                                                 "casadi_int": "int"})
        cg.add(fn)
        cg.generate(str(out) + "/")
    return out


def _defines(core) -> list[str]:
    p = core.programs[0]
    return [f"-DCPIL_N_STATE={state_size(core.programs)}", f"-DCPIL_N_REF={ref_size(core.programs)}",
            f"-DCPIL_DAC_MAX={int(p.dac_max)}", f"-DCPIL_U0={int(core.u0_counts)}"]


def build_host(core, src: Path, fw: Path) -> Path:
    """The harness with the double code for the host (gcc -O2; the harness warning-clean
    under the project's flags, CasADi's generated C compiled as it comes); ``fw``: the
    firmware folder, whose hamr_ctrl.h gives the harness the channel count."""
    exe = src / "cpil_host"
    objs = []
    for name in ("tick", "tick_init"):
        objs.append(src / f"{name}_host.o")
        pil._run(["gcc", "-O2", "-c", "-o", str(objs[-1]), str(src / f"{name}.c")])
    pil._run(["gcc", *pil.WARN, "-O2", *_defines(core), f"-I{src}", f"-I{fw}", "-o", str(exe),
              str(HARNESS), *map(str, objs), "-lm"])
    return exe


def build_image(core, src: Path, fw: Path, target: str) -> tuple[Path, dict]:
    """The harness with ``src``'s CasADi code for ``target`` at -O2 (semihosting: newlib's
    rdimon); returns (ELF, sizes of the tick's objects {tick: (flash, RAM), tick_init: ...})."""
    flags = pil.CPU_FLAGS[target]
    objs, sizes = [], {}
    for name in ("tick", "tick_init"):
        obj = src / f"{name}_{target}.o"
        pil._run(["arm-none-eabi-gcc", OPT, *flags, "-c", "-o", str(obj), str(src / f"{name}.c")])
        text, data, bss = (int(x) for x in
                           pil._run(["arm-none-eabi-size", str(obj)]).splitlines()[1].split()[:3])
        sizes[name] = (text + data, data + bss)
        objs.append(obj)
    elf = src / f"cpil_{target}.elf"
    pil._run(["arm-none-eabi-gcc", *pil.WARN, OPT, *flags, *_defines(core), f"-I{src}",
              f"-I{fw}", f"-I{fw}/cortex_m", "-o", str(elf), str(HARNESS), *map(str, objs),
              str(fw / "cortex_m/startup.c"), "-T", str(fw / "cortex_m/link.ld"),
              "--specs=rdimon.specs", "-lc", "-lrdimon", "-lm"])
    return elf, sizes


def fixed_sizes(fw: Path, target: str, work: Path) -> tuple[int, int, int]:
    """(flash, RAM, table flash) bytes of the fixed-point core's objects at -O2, as the
    CasADi rows are sized (code and tables apart)."""
    out = []
    for src in pil._core_sources(fw):
        obj = work / f"{src.stem}_{target}.o"
        pil._run(["arm-none-eabi-gcc", *pil.WARN, OPT, *pil.CPU_FLAGS[target], f"-I{fw}", "-c",
                  "-o", str(obj), str(src)])
        text, data, bss = (int(x) for x in
                           pil._run(["arm-none-eabi-size", str(obj)]).splitlines()[1].split()[:3])
        out.append((text + data, data + bss))
    (code_fl, code_ram), (tab_fl, tab_ram) = out
    return code_fl, code_ram + tab_ram, tab_fl


@dataclass(frozen=True)
class Row:
    """One implementation on one target: per-tick emulated instructions on the streams."""

    name: str
    precision: str             # "fixed", "float", "double"
    target: str
    fpu: str
    mean: float
    median: float
    p99: float
    max: int
    worst_tick: str
    flash_bytes: int           # the tick's code (+ constants); tables apart
    ram_bytes: int             # static data of those objects
    tables_bytes: int = 0      # the fixed-point core's reference/feed-forward tables
    init_flash_bytes: int = 0  # CasADi's tick_init (the reset's state; not in the span)
    max_abs_vs_fixed: int = 0         # largest |DAC - fixed-point core's DAC|, counts
    ticks_differ_fixed: int = 0
    max_abs_vs_float64: int = 0       # largest |DAC - the float core's (Python, double)|
    qemu_seconds: float = 0.0

    def document(self) -> dict:
        return {k: (round(v, 1) if isinstance(v, float) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class CasadiResult:
    streams: tuple[tuple[str, str, int], ...]    # (name, kind, stepped ticks)
    subsample: str
    host_ticks_differ: int       # host double build vs the float core
    host_max_abs_diff: int
    host_first_diff: str | None
    rows: tuple[Row, ...]
    seconds: float
    instructions: dict = field(default_factory=dict, repr=False, compare=False)  # name/target -> (N,)

    @property
    def ticks(self) -> int:
        return sum(s[2] for s in self.streams)

    @property
    def ok(self) -> bool:
        return (self.host_max_abs_diff <= HOST_MAX_DIFF_COUNTS
                and self.host_ticks_differ <= HOST_MAX_DIFF_FRACTION * self.ticks)

    def first_failure(self) -> str | None:
        if self.ok:
            return None
        return (f"CasADi's double C on the host differs from the float core on "
                f"{self.host_ticks_differ} of {self.ticks} ticks (at most "
                f"{HOST_MAX_DIFF_FRACTION * self.ticks:.0f} may, by {HOST_MAX_DIFF_COUNTS} count), "
                f"by up to {self.host_max_abs_diff} counts; first at {self.host_first_diff}")

    def row(self, precision: str, target: str) -> Row | None:
        return next((r for r in self.rows if r.precision == precision and r.target == target), None)

    def ratios(self) -> dict:
        """M3: CasADi float / hamrgen; M4: hamrgen / CasADi float (mean instructions)."""
        out = {}
        m3f, m3x = self.row("float", "cortex-m3"), self.row("fixed", "cortex-m3")
        m4f, m4x = self.row("float", "cortex-m4"), self.row("fixed", "cortex-m4")
        if m3f and m3x:
            out["cortex-m3 CasADi float / hamrgen"] = round(m3f.mean / m3x.mean, 2)
        if m4f and m4x:
            out["cortex-m4 hamrgen / CasADi float"] = round(m4x.mean / m4f.mean, 2)
        return out

    def document(self) -> dict:
        return {"ticks": self.ticks, "streams": len(self.streams),
                "nominal_streams": sum(s[1] == "nominal" for s in self.streams),
                "fault_streams": sum(s[1] == "fault" for s in self.streams),
                "subsample": self.subsample, "opt": OPT, "icount_shift": pil.ICOUNT_SHIFT,
                "measured_span": MEASURED_SPAN,
                "host_check": {"ticks_differ": self.host_ticks_differ,
                               "max_abs_diff_counts": self.host_max_abs_diff,
                               "first_difference": self.host_first_diff,
                               "tolerance": {"max_abs_diff_counts": HOST_MAX_DIFF_COUNTS,
                                             "max_fraction_of_ticks": HOST_MAX_DIFF_FRACTION},
                               "ok": self.ok},
                "rows": [r.document() for r in self.rows], "ratios": self.ratios(),
                "seconds": round(self.seconds, 1)}


def _stats(ins: np.ndarray, streams: list[Stream]) -> dict:
    w = int(np.argmax(ins))
    return dict(mean=float(ins.mean()), median=float(np.median(ins)),
                p99=float(np.percentile(ins, 99)), max=int(ins.max()),
                worst_tick=pil._locate(streams, w))


def _compare(streams: list[Stream], a: np.ndarray, b: np.ndarray) -> tuple[int, int, str | None]:
    """(ticks that differ, max |a - b|, the first difference named)."""
    d = np.abs(a.astype(np.int64) - b.astype(np.int64))
    bad = np.any(d != 0, axis=1)
    if not bad.any():
        return 0, 0, None
    i = int(np.argmax(bad))
    c = int(np.argmax(d[i]))
    return int(bad.sum()), int(d.max()), f"{pil._locate(streams, i)}: DAC channel {c}: {a[i, c]} vs {b[i, c]}"


#: ``hamrgen build``'s subset of the PIL streams (soft-float CasADi costs ~40-60k
#: instructions a tick: every stream on 4 images would not fit the build's time budget;
#: ``hamrgen pil --casadi`` and benchmarks/cortex_m_bench.py replay them all)
BUILD_REPLICAS = 1              # noise realisations of each nominal experiment
BUILD_FAULT_AFTER_S = 0.2       # fault runs: up to this long after the fault window


def build_subset(streams: list[Stream], loop_hz: float) -> list[tuple[int, int]]:
    """(stream index, ticks kept from its start) of the build's subset: realisation #0 of
    each nominal experiment at the highest reference frequency, whole, and every fault run
    from its start to :data:`BUILD_FAULT_AFTER_S` after its fault window (a prefix: the very
    ticks the fixed-point PIL replayed)."""
    nominal = [s.freq_Hz for s in streams if s.kind == "nominal"]
    f_top = max(nominal) if nominal else None
    after = int(round(BUILD_FAULT_AFTER_S * loop_hz))
    out = []
    for i, s in enumerate(streams):
        if s.kind == "nominal" and s.replica < BUILD_REPLICAS and s.freq_Hz == f_top:
            out.append((i, len(s.ops)))
        elif s.kind != "nominal":
            out.append((i, min(len(s.ops), s.fault_end + after)))
    return out


def build_subset_text() -> str:
    return (f"noise realisation #0 of each SIL experiment at the highest reference frequency, "
            f"and every fault-campaign run up to {BUILD_FAULT_AFTER_S:g} s after its fault window "
            f"(prefixes of the PIL's streams: the same ticks)")


def take(streams: list[Stream], subset: list[tuple[int, int]]) -> list[Stream]:
    return [streams[i].prefix(n) for i, n in subset]


def positions(streams: list[Stream], subset: list[tuple[int, int]]) -> np.ndarray:
    """Positions of the ``subset``'s stepped ticks in the concatenation of ``streams`` (to
    take the fixed-point PIL's per-tick arrays on the same ticks)."""
    offset = np.concatenate([[0], np.cumsum([s.steps for s in streams])])
    return np.concatenate([offset[i] + np.arange(streams[i].prefix(n).steps) for i, n in subset])


def run(des, core, fw: Path, streams: list[Stream], fixed: dict[str, np.ndarray] | None = None,
        targets: tuple[str, ...] = TARGETS, precisions: tuple[str, ...] = PRECISIONS,
        subsample: str = "", progress: Callable[[str], None] | None = None) -> CasadiResult:
    """The CasADi tick on ``streams``: host check, then every (precision, target) image under
    QEMU. ``fixed``: the fixed-point PIL's per-tick instructions on the same ticks, by
    target ("cortex-m3" -> (N,)), for its rows beside CasADi's."""
    say = progress or (lambda s: None)
    t_start = time.perf_counter()
    fw = Path(fw)
    if not streams:
        raise UserError("CasADi PIL: no input streams to replay")
    fixed_dac = np.concatenate([s.sil_dac for s in streams])
    rows: list[Row] = []
    arrays: dict[str, np.ndarray] = {}
    # the soft-double images take longest under QEMU: they go first
    jobs = sorted(((p, t) for p in precisions for t in targets),
                  key=lambda j: (j[0] != "double", j[1] != "cortex-m4"))
    with tempfile.TemporaryDirectory(prefix="hamr-casadi-pil-") as tmp, \
            ThreadPoolExecutor(max_workers=2) as ex:
        work = Path(tmp)
        say(f"CasADi PIL: code-generating {'/'.join(precisions)} C, building the host harness and "
            f"{len(jobs)} Cortex-M images; the float core's sequencer on {len(streams)} streams")
        src = {p: generate(core, work / f"casadi_{p}", p) for p in set(precisions) | {"double"}}
        host_exe = ex.submit(build_host, core, src["double"], fw)
        built = {j: ex.submit(build_image, core, src[j[0]], fw, j[1]) for j in jobs}
        sizes = {t: ex.submit(fixed_sizes, fw, t, work) for t in targets if fixed and t in fixed}
        inputs = reference_inputs(des, core, streams)     # meanwhile, in this thread
        inp = work / "cpil_in.bin"
        inp.write_bytes(inputs.records())
        host = pil.run_host(host_exe.result(), inp, work / "host")
        if len(host.dac) != len(inputs.flags):
            raise RuntimeError(f"CasADi PIL host harness stepped {len(host.dac)} of {len(inputs.flags)} ticks")
        n_host, max_host, first_host = _compare(streams, host.dac, inputs.float_dac)
        say(f"CasADi PIL: host double vs float core: {n_host} ticks differ (max {max_host} counts); "
            f"{len(host.dac)} ticks through " + ", ".join(f"{p} {t}" for p, t in jobs) + " under QEMU")

        def one(job):
            p, t = job
            elf, objs = built[job].result()
            t0 = time.perf_counter()
            out = pil.run_qemu(elf, pil.BOARDS[t], inp, work / f"q_{p}_{t}")
            secs = time.perf_counter() - t0
            (work / f"q_{p}_{t}" / "pil_out.bin").unlink()
            return job, objs, out, secs

        for (p, t), objs, out, secs in ex.map(one, jobs):
            if len(out.dac) != len(inputs.flags):
                raise RuntimeError(f"CasADi PIL {p} {t}: {len(out.dac)} of {len(inputs.flags)} ticks")
            ins = pil.instructions(out)
            n_fix, max_fix, _ = _compare(streams, out.dac, fixed_dac)
            _, max_f64, _ = _compare(streams, out.dac, inputs.float_dac)
            (fl, ram), (fl_init, _) = objs["tick"], objs["tick_init"]
            fpu = FPU[t] if (p == "float" or t == "cortex-m3") else "double in software"
            rows.append(Row(f"CasADi {p}", p, t, fpu, flash_bytes=fl, ram_bytes=ram,
                            init_flash_bytes=fl_init, max_abs_vs_fixed=max_fix,
                            ticks_differ_fixed=n_fix, max_abs_vs_float64=max_f64,
                            qemu_seconds=secs, **_stats(ins, streams)))
            arrays[f"CasADi {p} {t}"] = ins
        for t in targets:
            if fixed and t in fixed:
                ins = np.asarray(fixed[t])
                if len(ins) != len(inputs.flags):
                    raise RuntimeError(f"fixed-point instructions for {t}: {len(ins)} ticks, "
                                       f"the streams have {len(inputs.flags)}")
                fl, ram, tab = sizes[t].result()
                rows.append(Row("hamrgen fixed-point", "fixed", t, "integer", flash_bytes=fl,
                                ram_bytes=ram, tables_bytes=tab, **_stats(ins, streams)))
                arrays[f"hamrgen fixed-point {t}"] = ins
    order = {"fixed": 0, "float": 1, "double": 2}
    rows.sort(key=lambda r: (r.target, order[r.precision]))
    return CasadiResult(tuple((s.name, s.kind, s.steps) for s in streams), subsample, n_host, max_host,
                        first_host, tuple(rows), time.perf_counter() - t_start, arrays)


def format_table(res: CasadiResult) -> str:
    lines = [f"# CasADi comparison: {res.ticks} stepped ticks of {len(res.streams)} recorded streams "
             f"({res.subsample}); {OPT}; emulated instructions per tick (QEMU -icount, not cycles)",
             f"# host double build vs the float core: {res.host_ticks_differ} ticks differ, "
             f"max {res.host_max_abs_diff} counts",
             f"{'implementation':20} {'target':10} {'FPU':20} {'mean':>8} {'median':>7} {'p99':>7} "
             f"{'max':>7} {'flash B':>8} {'RAM B':>6} {'|dDAC| vs fixed':>15}"]
    for r in res.rows:
        lines.append(f"{r.name:20} {r.target:10} {r.fpu:20} {r.mean:8.0f} {r.median:7.0f} {r.p99:7.0f} "
                     f"{r.max:7d} {r.flash_bytes:8d} {r.ram_bytes:6d} "
                     f"{'-' if r.precision == 'fixed' else r.max_abs_vs_fixed:>15}")
    for k, v in res.ratios().items():
        lines.append(f"# {k} = {v:.2f}")
    return "\n".join(lines)
