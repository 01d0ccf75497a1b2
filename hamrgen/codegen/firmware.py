"""A generated firmware folder as an object: its sources, its compiled host library and
the design it was generated from (it refuses to pair with any other)."""

from __future__ import annotations

import dataclasses
import subprocess
from dataclasses import dataclass
from pathlib import Path

from hamrgen.codegen.render import Core, build_core, design_hash, read_manifest, write
from hamrgen.design.pipeline import Design
from hamrgen.errors import CodegenError

LIBRARY = "libhamr_ctrl.so"


def build_host(fw_dir: Path, extra_cflags: str = "") -> Path:
    """``make`` the shared library in a generated firmware folder; returns its path."""
    fw_dir = Path(fw_dir)
    cmd = ["make", "-s", "-C", str(fw_dir), LIBRARY]
    if extra_cflags:
        cmd.append(f"CFLAGS=-O2 {extra_cflags}")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CodegenError(f"building {fw_dir} failed:\n{proc.stdout}{proc.stderr}")
    return fw_dir / LIBRARY


@dataclass(frozen=True)
class Firmware:
    """A generated firmware folder of one design.

    ``sources``: file name -> text of the generated core; ``library``: the compiled host
    library (None until :meth:`compile`); ``design_hash``: SHA-256 of the design document
    the core was generated from.
    """

    folder: Path
    core: Core
    sources: dict[str, str]
    design_hash: str
    library: Path | None = None

    def compile(self) -> "Firmware":
        """The same firmware with its host library built (``make``, incremental)."""
        return dataclasses.replace(self, library=build_host(self.folder))

    def check(self, des: Design) -> None:
        """Raise CodegenError unless this firmware was generated from ``des``."""
        mine = design_hash(des)
        if mine != self.design_hash:
            raise CodegenError(f"firmware folder {self.folder}: generated from another design "
                               f"({self.design_hash[:16]}, not {mine[:16]}); regenerate it "
                               "from this design")


def generate(des: Design, out: Path, gaits: tuple[str, ...] | None = None,
             prefix: str | None = None) -> Firmware:
    """Generate the fixed-point core of ``des`` (all its references, or only ``gaits``)
    with the firmware support files into folder ``out``. ``prefix``: of every generated
    symbol and file (default: from the robot's name, ``hamr`` for the default robot).
    Only files hamrgen generated in ``out`` before are replaced; others are kept."""
    core = build_core(des, gaits, prefix)
    paths = write(core, des, Path(out))
    return Firmware(Path(out), core, {p.name: p.read_text() for p in paths}, core.design_hash)


def open_folder(folder: Path, des: Design) -> Firmware:
    """A generated folder of ``des`` (checked against its ``core.json``)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CodegenError(f"firmware folder {folder}: no such folder")
    meta = read_manifest(folder)
    if not meta:
        raise CodegenError(f"firmware folder {folder}: not a generated firmware folder (no "
                           "readable core.json); generate one from the design")
    core = build_core(des, tuple(sorted({k.split("-")[0] for k in meta.get("refs", [])})) or None,
                      meta.get("prefix"))
    fw = Firmware(folder, core, {}, meta.get("design_sha256", ""))
    fw.check(des)
    return fw
