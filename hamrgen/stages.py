"""``hamrgen build``: robot description -> validated firmware, with the evidence beside it.

Stages (each reuses an up-to-date artefact of a previous run in the same folder):

1. **design** (``design.json``): record, calibrate, identify, design estimator, LQR,
   references and feed-forward. The identification is reused when the robot description
   and the identification options (record length, seed) are unchanged; the gains when the
   design options are, the references and feed-forward when the reference set is.
2. **codegen** (``firmware/``): the fixed-point core and the firmware support files;
   regenerated only when the design changed (``firmware/core.json`` records its hash).
3. **compile**: the host library (``make``, itself incremental).
4. **SIL** (``sil.json``, ``sil-traces.npz``): the paper's experiments with the compiled
   core in the loop, the twin check of every tick, and the float loop on the same plant
   and noise seed (:mod:`hamrgen.sil.validation`).
5. **benchmarks** (``bench.json``): the firmware's flash/RAM (``arm-none-eabi-size``);
   skipped with a note when the cross tools are not installed.
6. **PIL** (``pil.json``, ``pil_instructions.png``): the SIL's input streams (the SIL
   stage's own when it ran, the fault campaign's recorded here) replayed through Cortex-M3/M4 images at -O2 and -Os under QEMU, every DAC count and
   telemetry byte compared with the host, per-tick instruction counts
   (:mod:`hamrgen.targets.cortex_m.pil`); a mismatch fails the build (exit 1), naming the first. Then
   the CasADi comparison on a documented subset of the same streams
   (:mod:`hamrgen.targets.cortex_m.casadi_pil`: CasADi's float/double C of the same tick on M3/M4,
   beside the fixed-point core's counts on the same ticks); its host double build must
   match the float core (else exit 1).
7. **report**: ``report.json``, ``report.md`` and the PNG figures.

Everything is built in a staging folder beside DIR that replaces DIR only when every stage
succeeded: a failed or interrupted run leaves DIR as it was.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen._version import __version__
from hamrgen.atomic import check_folder, replace_folder, write_json
from hamrgen.codegen.render import core_sources, sources_hash
from hamrgen.design.pipeline import Design, DesignOptions, ReferenceSet, check_guarded_references
from hamrgen.errors import UserError
from hamrgen.ident.identification import IdentOptions
from hamrgen.plant.standing import check_standing
from hamrgen.report.build import measured_frequency_response, needs_frequency_response, write_report
from hamrgen.robot.ground import ground_range
from hamrgen.robot.load import Robot, load
from hamrgen.report.whole import FIGURE as FIGURE_WHOLE
from hamrgen.report.whole import fig_whole
from hamrgen.targets.cortex_m import casadi_pil, pil
# the compile, bench and PIL stages run the firmware through its targets (targets/README.md)
from hamrgen.targets.cortex_m.target import CORTEX_M_TARGET
from hamrgen.targets.host.target import HOST_TARGET
from hamrgen.whole import validation as whole_validation
from hamrgen import workspace
from hamrgen.sil.validation import REPLICAS, SEED, Validation, validate

MARKER = "build.json"   # identifies a folder written by `hamrgen build`
SIL_SEED = SEED


@dataclass(frozen=True)
class BuildPaths:
    root: Path

    @property
    def design(self) -> Path:
        return self.root / "design.json"

    @property
    def firmware(self) -> Path:
        return self.root / "firmware"

    @property
    def sil(self) -> Path:
        return self.root / "sil.json"

    @property
    def traces(self) -> Path:
        return self.root / "sil-traces.npz"

    @property
    def bench(self) -> Path:
        return self.root / "bench.json"

    @property
    def pil(self) -> Path:
        return self.root / "pil.json"

    @property
    def pil_figure(self) -> Path:
        return self.root / "pil_instructions.png"

    @property
    def whole(self) -> Path:
        return self.root / "whole.json"


def check_out_dir(out: Path) -> None:
    """DIR must be new, empty, or a previous build's folder."""
    check_folder(out)
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise UserError(f"{out}: is a non-empty folder that `hamrgen build` did not "
                        "write; choose a new or empty folder (a build folder is updated in place)")


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def stage_design(robot: Robot, ident_options: IdentOptions, options: DesignOptions,
                 reference_set: ReferenceSet, paths: BuildPaths, say) -> tuple[Design, dict, str]:
    """Returns (design, identification report, how: 'reused' | 'redesigned' | 'designed');
    see :func:`hamrgen.workspace.build_design`."""
    return workspace.build_design(robot, ident_options, options, reference_set, paths.design,
                                  say)


def stage_codegen(des, paths: BuildPaths, say):
    return workspace.build_firmware(des, paths.firmware, say)


def _sil_key(core, replicas: int) -> dict:
    return {"design_sha256": core.design_hash, "sources_sha256": sources_hash(),
            "replicas": replicas, "seed": SIL_SEED}


def stage_sil(des, core, lib: Path, paths: BuildPaths, say, replicas: int
              ) -> tuple[dict, str, Validation | None]:
    """SIL results (JSON-able) and traces (saved beside), and the validation itself when it
    ran (the PIL stage replays the streams it kept)."""
    key = _sil_key(core, replicas)
    prev = _read_json(paths.sil)
    if prev and prev.get("key") == key and paths.traces.exists():
        say("SIL: up to date (sil.json)")
        return prev, "reused", None
    t0 = time.perf_counter()
    v = validate(des, core, lib, seed=SIL_SEED, replicas=replicas, progress=say)
    doc = {"key": key, **v.document(), "replicas": replicas,
           "seconds": round(time.perf_counter() - t0, 1)}
    arrays = {}
    for name, r in v.traces.items():
        arrays[f"{name}/t_s"] = r.t_s
        arrays[f"{name}/freq_Hz"] = np.array(r.trial.freq_Hz)
        for kind in ("fixed", "float"):
            arrays[f"{name}/{kind}/q"] = r.q[kind]
            arrays[f"{name}/{kind}/q_hat"] = r.q_hat[kind]
            arrays[f"{name}/{kind}/q_ref"] = r.q_ref[kind]
    np.savez_compressed(paths.traces, **arrays)
    write_json(paths.sil, doc)
    say(f"SIL: {v.ticks} robot-ticks in {doc['seconds']} s, "
        f"{'bit-exact' if v.bit_exact else f'{v.mismatched_ticks} ticks differ from the twin'}")
    return doc, "ran", v


def _tool(name: str) -> bool:
    return shutil.which(name) is not None


BENCH_FORMAT = 2   # 2: sizes only (the instruction counts and the CasADi comparison: pil.json)


def stage_bench(des, core, paths: BuildPaths, say) -> tuple[dict, str]:
    """The firmware's flash/RAM on Cortex-M4 (arm-none-eabi-size). Instructions per tick
    and the CasADi comparison come from the PIL stage's recorded streams (pil.json)."""
    prev = _read_json(paths.bench)
    if (prev and prev.get("design_sha256") == core.design_hash
            and prev.get("format") == BENCH_FORMAT and prev.get("sources_sha256") == sources_hash()):
        say("benchmarks: up to date (bench.json)")
        return prev, "reused"
    doc: dict = {"format": BENCH_FORMAT, "design_sha256": core.design_hash,
                 "sources_sha256": sources_hash(), "instructions_per_tick": {},
                 "instructions": "pil.json: per-tick counts and the CasADi comparison on the "
                                 "recorded streams",
                 "flash_bytes": None, "ram_bytes": None, "notes": []}
    fw = paths.firmware
    if not _tool("arm-none-eabi-gcc"):
        doc["notes"].append("arm-none-eabi-gcc not installed: no Cortex-M figures")
        write_json(paths.bench, doc)
        return doc, "skipped"
    say("benchmarks: flash/RAM for Cortex-M4")
    tables_c = core_sources(fw)[1].name
    try:
        sizes = CORTEX_M_TARGET.sizes(fw, "cortex-m4")
    except RuntimeError as exc:
        raise UserError(f"cross-compiling the firmware failed: {exc}") from None
    doc["flash_bytes"] = sum(s["text"] + s["data"] for s in sizes.values())
    doc["ram_bytes"] = sum(s["data"] + s["bss"] for s in sizes.values())
    doc["flash_tables_bytes"] = sizes[tables_c]["text"] + sizes[tables_c]["data"]
    doc["flash_code_bytes"] = doc["flash_bytes"] - doc["flash_tables_bytes"]
    doc["sizes"] = sizes
    write_json(paths.bench, doc)
    return doc, "ran"


def stage_pil(des, core, lib: Path, paths: BuildPaths, say,
              sil: Validation | None = None) -> tuple[dict, str]:
    """Processor-in-the-loop on the SIL's streams (see :mod:`hamrgen.targets.cortex_m.pil`):
    the nominal ones taken from ``sil``, the SIL stage's run, when it has them (else
    recorded again, the same ticks), the fault campaign's recorded here."""
    key = {"design_sha256": core.design_hash, "sources_sha256": sources_hash(), "seed": SIL_SEED,
           "icount_shift": pil.ICOUNT_SHIFT, "casadi_subset": casadi_pil.build_subset_text(),
           "adversarial": [pil.ADV_SEED, pil.ADV_TICKS]}
    prev = _read_json(paths.pil)
    if prev and prev.get("key") == key and (not prev.get("images") or paths.pil_figure.exists()):
        say("PIL: up to date (pil.json)")
        return prev, "reused"
    missing = CORTEX_M_TARGET.tools_missing()
    if missing:
        doc = {"key": key, "images": [], "notes": [f"{', '.join(missing)} not installed: no PIL run"]}
        write_json(paths.pil, doc)
        return doc, "skipped"
    reproduce = f"`hamrgen pil --casadi --design {paths.design} --firmware {paths.firmware}`"
    try:
        nominal = pil.sil_streams(des, core, sil) if sil is not None else None
        res = CORTEX_M_TARGET.run_pil(des, core, lib, paths.firmware, progress=say, nominal=nominal)
        streams = list(res.inputs)     # the SIL's streams, recorded there
        if not res.ok:
            raise pil.PilMismatch(f"processor-in-the-loop: {res.first_failure()}; reproduce with "
                                  f"{reproduce}")
        say(f"PIL: {res.ticks} ticks on {len(res.images)} images, 0 mismatches, {res.seconds:.0f} s")
        # the CasADi comparison on the build's subset; the fixed-point rows on the same ticks
        subset = casadi_pil.build_subset(streams, des.robot.loop_hz)
        at = casadi_pil.positions(streams, subset)
        cas = CORTEX_M_TARGET.casadi(des, core, paths.firmware, casadi_pil.take(streams, subset),
                             fixed={t: res.recorded(f"{t} -O2")[at] for t in casadi_pil.TARGETS},
                             subsample=casadi_pil.build_subset_text(), progress=say)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        raise UserError(f"the PIL run failed: {exc}") from None
    if not cas.ok:
        raise pil.PilMismatch(f"CasADi comparison: {cas.first_failure()}; reproduce with {reproduce}")
    say(f"PIL: CasADi comparison on {cas.ticks} ticks of {len(cas.streams)} streams, "
        f"{cas.seconds:.0f} s")
    pil.figure(res, paths.pil_figure)
    doc = {"key": key, **res.document(), "figure": paths.pil_figure.name,
           "casadi": cas.document(), "notes": []}
    write_json(paths.pil, doc)
    return doc, "ran"


def stage_whole(des, core, lib: Path, paths: BuildPaths, say) -> tuple[dict, str]:
    """The firmware in charge of the whole robot (:mod:`hamrgen.whole.validation`)."""
    key = {"design_sha256": core.design_hash, "sources_sha256": sources_hash(),
           "seed": whole_validation.SEED,
           "ground_range": ground_range(des.robot).document() if "arena" in des.robot.data else None}
    prev = _read_json(paths.whole)
    if prev and prev.get("key") == key and (paths.root / FIGURE_WHOLE).exists():
        say("whole robot: up to date (whole.json)")
        return prev, "reused"
    if "body" not in des.robot.data:
        doc = {"key": key, "runs": [], "notes": ["the robot description has no [body]"]}
        write_json(paths.whole, doc)
        return doc, "skipped"
    v = whole_validation.validate_whole(des, core, lib, progress=say)
    doc = {"key": key, **v.document()}
    fig_whole(doc, paths.root / FIGURE_WHOLE)
    write_json(paths.whole, doc)
    say(f"whole robot: {doc['ticks']} ticks in {doc['seconds']:g} s, "
        + ("bit-exact" if v.bit_exact else "MISMATCH against the twin"))
    if not v.bit_exact:
        bad = next(r for r in v.checked if not r["bit_exact"])
        seconds = f" --seconds {bad['seconds']:g}" if bad.get("seconds") else ""
        raise WholeMismatch(f"whole-robot run {bad['gait']} {bad['freq_Hz']:g} Hz: the firmware "
                            f"differs from its twin at {bad['first_mismatch']}; reproduce with "
                            f"`hamrgen run --design {paths.design} --gait {bad['gait']} --freq "
                            f"{bad['freq_Hz']:g}{seconds} --out run.npz`")
    return doc, "ran"


class WholeMismatch(UserError):
    exit_code = 1


def run(robot: Robot | str | None, out: Path | None, options: DesignOptions = DesignOptions(),
        ident_options: IdentOptions = IdentOptions(),
        reference_set: ReferenceSet = ReferenceSet(), replicas: int | None = None,
        log: Callable[[str], None] | None = None) -> Path:
    """The whole build into ``out`` (default ``build/<robot>``); returns the folder.

    Everything is built in a staging folder beside ``out`` that replaces it only when
    every stage succeeded."""
    t_start = time.perf_counter()
    robot = robot if isinstance(robot, Robot) else load(robot)
    check_standing(robot)   # before anything is written: a body that cannot stand is refused
    check_guarded_references(options, [s.key for s in reference_set.specs()])
    out = Path(out) if out is not None else Path("build") / robot.name
    check_out_dir(out)
    replicas = replicas or REPLICAS
    say = log or (lambda s: None)
    with replace_folder(out, copy_existing=True, tag="build-") as stage:
        paths = BuildPaths(stage)
        timings: dict[str, float] = {}
        how: dict[str, str] = {}

        def timed(name, fn, *a):
            t = time.perf_counter()
            res = fn(*a)
            timings[name] = round(time.perf_counter() - t, 1)
            return res

        des, ident, how["design"] = timed("design", stage_design, robot, ident_options, options,
                                          reference_set, paths, say)
        core, how["codegen"] = timed("codegen", stage_codegen, des, paths, say)
        say("compile: host library (make)")
        lib = timed("compile", HOST_TARGET.library, paths.firmware)
        sil_doc, how["sil"], sil_run = timed("sil", stage_sil, des, core, lib, paths, say, replicas)
        bench, how["bench"] = timed("bench", stage_bench, des, core, paths, say)
        # the report's frequency-response measurement reads only the description: a process
        # of its own beside the PIL stage, whose QEMU and gcc runs leave a core part idle
        side = ProcessPoolExecutor(max_workers=1) if needs_frequency_response(paths, how) else None
        try:
            fr = side.submit(measured_frequency_response, des.robot) if side else None
            pil_doc, how["pil"] = timed("pil", stage_pil, des, core, lib, paths, say, sil_run)
            del sil_run   # its kept streams (tens of MB) are not needed past the PIL
            whole_doc, how["whole"] = timed("whole", stage_whole, des, core, lib, paths, say)
            bench = {**bench, "pil": pil_doc, "whole": whole_doc}
            say("report: report.json, report.md, figures")
            timed("report", write_report, des, core, ident, sil_doc, bench, paths, how,
                  fr.result if fr else None)
        finally:
            if side:
                side.shutdown(wait=False, cancel_futures=True)
        doc = json.loads((stage / "report.json").read_text())
        doc["stages"] = {k: {"seconds": timings[k], "status": how.get(k, "ran")} for k in timings}
        doc["build_seconds"] = round(time.perf_counter() - t_start, 1)
        write_json(stage / "report.json", doc)
        write_json(stage / MARKER, {"generator": f"hamrgen {__version__}", "robot": robot.name,
                                    "options": {**asdict(ident_options), **asdict(options),
                                                **asdict(reference_set)}})
    return out
