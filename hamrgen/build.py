"""``hamrgen build``: robot description -> validated firmware, with the evidence beside it.

Stages (each reuses an up-to-date artefact of a previous run in the same folder):

1. **design** (``design.json``): record, calibrate, identify, design estimator, LQR,
   references and feed-forward. Reused when the robot description and the design options
   are unchanged; a changed option (a gain) redesigns on the stored identification.
2. **codegen** (``firmware/``): the fixed-point core and the firmware support files;
   regenerated only when the design changed (``firmware/core.json`` records its hash).
3. **compile**: the host library (``make``, itself incremental).
4. **SIL** (``sil.json``, ``sil-traces.npz``): the paper's experiments with the compiled
   core in the loop, the twin check of every tick, and the float loop on the same plant
   and noise seed (:mod:`sil.validation`).
5. **benchmarks** (``bench.json``): Cortex-M3/M4 instructions per tick under QEMU and the
   firmware's flash/RAM (``arm-none-eabi-size``); skipped with a note when the cross
   tools are not installed.
6. **report**: ``report.json``, ``report.md`` and the PNG figures.

Everything is built in a staging folder beside DIR that replaces DIR only when every stage
succeeded: a failed or interrupted run leaves DIR as it was.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hamrgen import __version__
from hamrgen.errors import UserError

MARKER = "build.json"   # identifies a folder written by `hamrgen build`
SIL_SEED = 11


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


def check_out_dir(out: Path) -> None:
    """DIR must be new, empty, or a previous build's folder."""
    from hamrgen.atomic import check_folder

    check_folder(out)
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise UserError(f"--out {out}: is a non-empty folder that `hamrgen build` did not "
                        "write; choose a new or empty folder (a build folder is updated in place)")


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _write_json(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n")


def stage_design(robot, options, paths: BuildPaths, say) -> tuple[object, dict, str]:
    """Returns (design, identification report, how: 'reused' | 'redesigned' | 'designed')."""
    from hamrgen.design import artifact
    from hamrgen.design.pipeline import design, redesign, simulated_records
    from hamrgen.design.report import identification_report

    if paths.design.exists():
        try:
            prev, prev_report = artifact.load(paths.design)
        except (artifact.DesignFileError, UserError) as exc:
            raise UserError(f"{exc}\n  ({paths.design} belongs to this build folder: delete it "
                            "to design afresh)") from None
        if prev.robot.text == robot.text and prev_report.get("identification"):
            if prev.options == options:
                say("design: up to date (design.json)")
                return prev, prev_report["identification"], "reused"
            say("design: options changed; redesigning on the stored identification")
            des = redesign(prev, options, progress=say)
            artifact.save(des, paths.design, {"identification": prev_report["identification"]})
            return des, prev_report["identification"], "redesigned"
    say("design: recording rest, identification and validation runs on the simulated robot")
    records = simulated_records(robot, options)
    des = design(robot, options, records, progress=say)
    ident = identification_report(des, records)
    artifact.save(des, paths.design, {"identification": ident})
    return des, ident, "designed"


def stage_codegen(des, paths: BuildPaths, say):
    from hamrgen.codegen.render import build_core, sources_hash, write

    core = build_core(des)
    meta = _read_json(paths.firmware / "core.json") or {}
    if (meta.get("design_sha256") == core.design_hash
            and meta.get("sources_sha256") == sources_hash()
            and (paths.firmware / "hamr_ctrl.c").exists()):
        say("codegen: up to date (firmware/)")
        return core, "reused"
    say("codegen: fixed-point core -> firmware/")
    write(core, des, paths.firmware)
    return core, "generated"


def _sil_key(core, replicas: int) -> dict:
    from hamrgen.codegen.render import sources_hash

    return {"design_sha256": core.design_hash, "sources_sha256": sources_hash(),
            "replicas": replicas, "seed": SIL_SEED}


def stage_sil(des, core, lib: Path, paths: BuildPaths, say, replicas: int) -> tuple[dict, str]:
    """SIL results (JSON-able) and traces (saved beside)."""
    from sil.validation import validate

    key = _sil_key(core, replicas)
    prev = _read_json(paths.sil)
    if prev and prev.get("key") == key and paths.traces.exists():
        say("SIL: up to date (sil.json)")
        return prev, "reused"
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
    _write_json(paths.sil, doc)
    say(f"SIL: {v.ticks} robot-ticks in {doc['seconds']} s, "
        f"{'bit-exact' if v.bit_exact else f'{v.mismatched_ticks} ticks differ from the twin'}")
    return doc, "ran"


def _tool(name: str) -> bool:
    return shutil.which(name) is not None


def stage_bench(des, core, paths: BuildPaths, say) -> tuple[dict, str]:
    """Cortex-M instructions per tick (QEMU) and flash/RAM (arm-none-eabi-size)."""
    prev = _read_json(paths.bench)
    from hamrgen.codegen.render import sources_hash

    if (prev and prev.get("design_sha256") == core.design_hash and prev.get("rows")
            and prev.get("sources_sha256") == sources_hash()):
        say("benchmarks: up to date (bench.json)")
        return prev, "reused"
    doc: dict = {"design_sha256": core.design_hash, "sources_sha256": sources_hash(),
                 "instructions_per_tick": {},
                 "flash_bytes": None, "ram_bytes": None, "notes": []}
    fw = paths.firmware
    if not _tool("arm-none-eabi-gcc"):
        doc["notes"].append("arm-none-eabi-gcc not installed: no Cortex-M figures")
        _write_json(paths.bench, doc)
        return doc, "skipped"
    from hamrgen.codegen.cortexm import TARGETS, run as run_tool, size_of

    say("benchmarks: flash/RAM for Cortex-M4")
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        for src in ("hamr_ctrl.c", "hamr_tables.c", "hamr_fw.c"):
            obj = Path(tmp, src + ".o")
            try:
                run_tool(["arm-none-eabi-gcc", "-std=c99", "-O2", *TARGETS["cortex-m4"][0], "-c",
                          str(fw / src), "-o", str(obj)])
            except RuntimeError as exc:
                raise UserError(f"cross-compiling {src} failed: {exc}") from None
            sizes[src] = size_of(obj)
    doc["flash_bytes"] = sum(s["text"] + s["data"] for s in sizes.values())
    doc["ram_bytes"] = sum(s["data"] + s["bss"] for s in sizes.values())
    doc["flash_tables_bytes"] = sizes["hamr_tables.c"]["text"] + sizes["hamr_tables.c"]["data"]
    doc["flash_code_bytes"] = doc["flash_bytes"] - doc["flash_tables_bytes"]
    doc["sizes"] = sizes
    if not _tool("qemu-system-arm"):
        doc["notes"].append("qemu-system-arm not installed: no instruction counts")
    else:
        from hamrgen.codegen.cortexm import benchmark

        say("benchmarks: fixed-point core and CasADi float/double C of the same tick on "
            "Cortex-M3 and M4 under QEMU")
        try:
            rows = benchmark(des, fw)
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            raise UserError(f"the Cortex-M benchmark failed: {exc}") from None
        doc["rows"] = rows
        for r in rows:
            if r["name"] == "hamrgen fixed-point":
                doc["instructions_per_tick"][r["target"]] = r["instructions_per_tick"]
    _write_json(paths.bench, doc)
    return doc, "ran"


def run(robot_arg: str | None, out: Path | None, options=None, quiet: bool = False,
        replicas: int | None = None, log: Callable[[str], None] | None = None) -> Path:
    """The whole build into ``out`` (default ``build/<robot>``); returns the folder."""
    from hamrgen.buildreport import write_report
    from hamrgen.codegen.host import build_host
    from hamrgen.design.pipeline import DesignOptions
    from hamrgen.robot.load import load
    from sil.validation import REPLICAS

    t_start = time.perf_counter()
    robot = load(robot_arg)
    out = Path(out) if out is not None else Path("build") / robot.name
    check_out_dir(out)
    options = options or DesignOptions()
    replicas = replicas or REPLICAS
    say = log or (lambda s: None)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.build-"))
    try:
        if out.is_dir():
            shutil.copytree(out, stage, dirs_exist_ok=True, symlinks=True)
        paths = BuildPaths(stage)
        timings: dict[str, float] = {}
        how: dict[str, str] = {}

        def timed(name, fn, *a):
            t = time.perf_counter()
            res = fn(*a)
            timings[name] = round(time.perf_counter() - t, 1)
            return res

        des, ident, how["design"] = timed("design", stage_design, robot, options, paths, say)
        core, how["codegen"] = timed("codegen", stage_codegen, des, paths, say)
        say("compile: host library (make)")
        lib = timed("compile", build_host, paths.firmware)
        sil_doc, how["sil"] = timed("sil", stage_sil, des, core, lib, paths, say, replicas)
        bench, how["bench"] = timed("bench", stage_bench, des, core, paths, say)
        say("report: report.json, report.md, figures")
        timed("report", write_report, des, core, ident, sil_doc, bench, paths, how)
        doc = json.loads((stage / "report.json").read_text())
        doc["stages"] = {k: {"seconds": timings[k], "status": how.get(k, "ran")} for k in timings}
        doc["build_seconds"] = round(time.perf_counter() - t_start, 1)
        _write_json(stage / "report.json", doc)
        _write_json(stage / MARKER, {"generator": f"hamrgen {__version__}", "robot": robot.name,
                                     "options": asdict(options)})
        os.chmod(stage, 0o755)
        if out.exists():
            old = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, old)
            os.replace(stage, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return out
