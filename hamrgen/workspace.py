"""Find, reuse or build a design and its firmware: the one place `hamrgen build`, `run`,
`sil` and `pil` (and the API's ``load_design`` / ``save_design``) take them from.

A design lives in a design file (``design.json``, :mod:`hamrgen.design.artifact`); its
generated firmware in a folder whose ``core.json`` names the design's hash. Each function
here reuses what is on disk exactly when it was made from the same inputs, and otherwise
makes it afresh; the messages on ``say`` tell which. The compiled-firmware store the
whole-robot run shares is :mod:`hamrgen.sil.store` (a layer below: the run generates
firmware for a reference its design lacks).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Callable

from hamrgen.codegen.firmware import Firmware, generate, open_folder
from hamrgen.codegen.render import Core, as_generated, build_core, sources_hash, write
from hamrgen.design import artifact
from hamrgen.design.pipeline import Design, DesignOptions, ReferenceSet, drive_limit, estimation_floor
from hamrgen.errors import UserError
from hamrgen.ident.fits import identification_report, sensing_limit
from hamrgen.ident.identification import IdentOptions, identify
from hamrgen.ident.records import simulated_records
from hamrgen.robot.load import Robot
from hamrgen.tuning import tuned_design
from hamrgen.whole.guard_choice import choose_stop_guard

Say = Callable[[str], None]


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def load_design(path: str | Path) -> Design:
    """The design in design file ``path`` (as `hamrgen design` and `hamrgen build` write
    it); a file that is not one raises :class:`~hamrgen.design.artifact.DesignFileError`."""
    return artifact.load(path)[0]


def save_design(des: Design, path: str | Path, report: dict | None = None) -> None:
    """Write ``des`` to design file ``path`` (written aside, then renamed into place), with
    ``report`` (JSON-able: the identification and validation tables) beside it."""
    artifact.save(des, path, report)


def limits(des: Design) -> list[dict]:
    """The physical limits a design works against (report.md, Verdict): the sensing's
    signal to noise at the slowest stride, the optimal filter's own steady-state error at
    that noise (its DARE: what the sensing allows), and the drive range the feed-forward
    uses."""
    out = [sensing_limit(des.identification, des.reference_set.freqs_Hz or (10.0,)),
           estimation_floor(des)]
    drive = drive_limit(des)
    return out + ([drive] if drive else [])


def simulated_identification(robot: Robot, say: Say | None = None,
                             ident_options: IdentOptions = IdentOptions()):
    """(records, identification) of simulated rig sessions of ``robot``."""
    records = simulated_records(robot, ident_options.ident_seconds, ident_options.seed)
    return records, identify(robot, ident_options, records, progress=say)


def tuned_guarded_design(ident, options: DesignOptions, reference_set: ReferenceSet,
                         say: Say | None = None, reuse: Design | None = None) -> Design:
    """The design every front end makes: the tuning search's (:func:`tuned_design`), then
    ``stop_guard = "auto"``'s references from the robot's runs (:func:`choose_stop_guard`)."""
    return choose_stop_guard(tuned_design(ident, options, reference_set, say, reuse), say)


def changed_options(prev: Design, options: DesignOptions, reference_set: ReferenceSet) -> str:
    """What differs between a stored design's request and this one, for the build's
    progress: each changed option and reference-set field with its old and new value
    (a default that changed since the design was made shows up here too)."""
    diffs = []
    for label, old, new in (("", prev.requested, options), ("references: ", prev.reference_set,
                                                             reference_set)):
        if old is None:
            diffs.append(f"{label}the stored design records no request")
            continue
        for f in dataclasses.fields(new):
            a, b = getattr(old, f.name, None), getattr(new, f.name)
            if a != b:
                diffs.append(f"{label}{f.name} {a!r} -> {b!r}")
    return "design options changed (" + ", ".join(diffs or ["none named"]) + ")"


def build_design(robot: Robot, ident_options: IdentOptions, options: DesignOptions,
                 reference_set: ReferenceSet, path: Path, say: Say) -> tuple[Design, dict, str]:
    """The design of a build folder's design file ``path``: (design, identification report,
    how: 'reused' | 'redesigned' | 'designed').

    Each part is reused exactly when what it reads is unchanged: the identification on the
    robot description and ``ident_options``; the gains on ``options``; the references and
    feed-forward on ``reference_set``."""
    if path.exists():
        try:
            prev, prev_report = artifact.load(path)
        except UserError as exc:
            raise UserError(f"{exc}\n  ({path} belongs to this build folder: delete it "
                            "to design afresh)") from None
        ident = prev.identification
        if (prev.robot.text == robot.text and ident.options == ident_options
                and prev_report.get("identification")):
            if prev.requested == options and prev.reference_set == reference_set:
                say("design: up to date (design.json)")
                return prev, prev_report["identification"], "reused"
            say(f"design: {changed_options(prev, options, reference_set)}; redesigning on the "
                "stored identification")
            des = tuned_guarded_design(ident, options, reference_set, say, reuse=prev)
            artifact.save(des, path, {"identification": prev_report["identification"],
                                      "limits": limits(des)})
            return des, prev_report["identification"], "redesigned"
    say("design: recording rest, identification and validation runs on the simulated robot")
    records, ident = simulated_identification(robot, say, ident_options)
    des = tuned_guarded_design(ident, options, reference_set, say)
    report = identification_report(ident, records, freqs_Hz=reference_set.freqs_Hz)
    artifact.save(des, path, {"identification": report, "limits": limits(des)})
    return des, report, "designed"


def stored_identification(path: Path, robot: Robot) -> tuple[Design, dict] | None:
    """(design, report) of design file ``path`` when it exists and was made from this very
    robot description (its identification can be reused), else None."""
    if not path.exists():
        return None
    try:
        prev, prev_report = artifact.load(path)
    except artifact.DesignFileError as exc:
        raise UserError(f"{exc}\n  (delete it, or choose another --out, to design afresh)") from None
    return (prev, prev_report) if prev.robot.text == robot.text else None


def design_for_run(robot: Robot, say: Say | None) -> tuple[Design, Path | None]:
    """A design for ``robot`` and the file it was read from: a build folder's
    (build/<robot>/design.json) when it was made from this very description, else designed
    now (as `hamrgen design` does; no file)."""
    cached = Path("build") / robot.name / "design.json"
    if cached.is_file():
        try:
            des = load_design(cached)
        except UserError:
            des = None
        if des is not None and des.robot.text == robot.text:
            if say:
                say(f"run: using the design of {cached}")
            return des, cached
    if say:
        say(f"run: no --design given and no build of {robot.name}: designing it now (about 2 "
            "min; pass --design DESIGN.json, or run `hamrgen build` once, to skip this)")
    _, ident = simulated_identification(robot, say)
    return tuned_guarded_design(ident, DesignOptions(), ReferenceSet(), say), None


def build_firmware(des: Design, folder: Path, say: Say) -> tuple[Core, str]:
    """The generated core of ``des`` in a build folder's ``folder``: (core, 'reused' |
    'generated'), reused when the folder is as this generator made it from ``des``
    (``core.json`` names this design and generator, and no file listed there was edited
    or removed: :func:`hamrgen.codegen.render.as_generated`)."""
    core = build_core(des)
    if as_generated(folder, core):
        say("codegen: up to date (firmware/)")
        return core, "reused"
    meta = _read_json(folder / "core.json") or {}
    if meta.get("design_sha256") == core.design_hash and meta.get("sources_sha256") == sources_hash():
        # the build folder is the generator's output (each file says "Do not edit"): a file
        # edited or removed since is written again, so the stages that follow (and the
        # twin check, which reads the core's state through the header) see what was validated
        say("codegen: firmware/ was edited or a file removed since it was generated; "
            "regenerating it (a lab's own changes belong in a copy)")
    say("codegen: fixed-point core -> firmware/")
    write(core, des, folder)
    return core, "generated"


def compiled_firmware(des: Design, folder: str | Path | None, scratch: Path) -> Firmware:
    """``des``'s compiled firmware: the generated ``folder`` given (checked against the
    design), else generated into ``scratch``/firmware (the caller's temporary folder)."""
    fw = (open_folder(Path(folder), des) if folder
          else generate(des, Path(scratch) / "firmware"))
    return fw.compile()


__all__ = ["load_design", "save_design", "limits", "simulated_identification",
           "tuned_guarded_design", "build_design",
           "stored_identification", "design_for_run", "build_firmware", "compiled_firmware"]
