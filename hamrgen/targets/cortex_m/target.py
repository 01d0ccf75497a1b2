"""Cortex-M3/M4 as a :class:`~hamrgen.targets.base.Target`, and the target's own tools.

:meth:`CortexMTarget.build` cross-compiles the PIL harness (``cortex_m/pil_main.c``) with
the core for every cpu and optimisation level, :meth:`~CortexMTarget.replay` runs one image
under ``qemu-system-arm -icount`` (instructions per tick measured). Beyond the common
interface the target offers what only it has: the whole PIL stage (:meth:`~CortexMTarget.run_pil`),
the CasADi comparison on the same streams (:meth:`~CortexMTarget.casadi`), the skeleton
firmware (:meth:`~CortexMTarget.skeleton`) and the flash/RAM sizes (:meth:`~CortexMTarget.sizes`).
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from hamrgen.codegen.render import Core, core_sources
from hamrgen.codegen.sources import CORTEX_M, SourceSet
from hamrgen.targets.base import Image, Replay
from hamrgen.targets.cortex_m import casadi_pil, link, pil, size
from hamrgen.targets.streams import Stream


@dataclass(frozen=True)
class CortexMTarget:
    """``cpus`` (keys of :data:`pil.BOARDS`) x ``opts`` images, each on its QEMU mps2 board."""

    name: str = "cortex-m"
    sources: SourceSet = CORTEX_M
    cpus: tuple[str, ...] = ("cortex-m3", "cortex-m4")
    opts: tuple[str, ...] = pil.OPT_LEVELS

    def tools_missing(self) -> list[str]:
        return pil.tools_missing()

    def build(self, folder: Path, core: Core, work: Path) -> tuple[Image, ...]:
        jobs = [(c, o) for c in self.cpus for o in self.opts]
        # two at a time: the machines this runs on share two cores
        with ThreadPoolExecutor(max_workers=2) as ex:
            elfs = list(ex.map(lambda j: pil.build_image(Path(folder), core, j[0], j[1], Path(work)),
                               jobs))
        return tuple(Image(self.name, f"{c} {o}", e, (c, o)) for (c, o), e in zip(jobs, elfs))

    def replay(self, image: Image, streams: Sequence[Stream], work: Path) -> Replay:
        cpu, opt = image.variant
        run_dir = Path(work) / f"q_{cpu}{opt}"
        run_dir.mkdir(parents=True, exist_ok=True)
        inp = run_dir / "streams.bin"
        inp.write_bytes(b"".join(s.records() for s in streams))
        out = pil.run_qemu(image.path, pil.BOARDS[cpu], inp, run_dir)
        return Replay(image, out.dac, out.tel, pil.instructions(out))

    # what only this target has --------------------------------------------------------

    def run_pil(self, des, core: Core, lib: Path, folder: Path, streams: list[Stream] | None = None,
            progress=None, nominal: list[Stream] | None = None) -> pil.PilResult:
        """The build's PIL: ``streams`` (None: the SIL's, recorded while the images build;
        ``nominal``: its nominal streams, taken from the SIL stage's runs) on the host
        harness and every image, compared (:func:`hamrgen.targets.cortex_m.pil.run`)."""
        return pil.run(des, core, lib, folder, streams=streams, targets=self.cpus,
                       opts=self.opts, progress=progress, nominal=nominal)

    def casadi(self, des, core: Core, folder: Path, streams: list[Stream], **kw
               ) -> casadi_pil.CasadiResult:
        """CasADi-generated float and double C on the same streams (:mod:`.casadi_pil`)."""
        return casadi_pil.run(des, core, folder, streams, **kw)

    def skeleton(self, folder: Path, cpu: str, adc_table: Path | None = None, **kw) -> Path:
        """The drop-in skeleton firmware's ELF for ``cpu`` (:func:`.link.build_skeleton`)."""
        return link.build_skeleton(folder, cpu, adc_table, **kw)

    def sizes(self, folder: Path, cpu: str = "cortex-m4") -> dict[str, dict[str, int]]:
        """text/data/bss of the core's objects and the firmware tick at -O2 on ``cpu``."""
        ctrl_c, tables_c = (f.name for f in core_sources(Path(folder)))
        with tempfile.TemporaryDirectory() as tmp:
            return size.core_sizes(folder, ctrl_c, tables_c, Path(tmp), cpu)


CORTEX_M_TARGET = CortexMTarget()
