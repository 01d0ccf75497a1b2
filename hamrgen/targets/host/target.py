"""The host library as a :class:`~hamrgen.targets.base.Target`."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from hamrgen.codegen.firmware import LIBRARY, build_host
from hamrgen.codegen.render import Core
from hamrgen.codegen.sources import HOST, SourceSet
from hamrgen.robot.shape import N_CHANNELS
from hamrgen.sil.host import HostCore
from hamrgen.targets.base import Image, Replay
from hamrgen.targets.streams import OP_COMMAND, OP_MISSED, Stream


@dataclass(frozen=True)
class HostTarget:
    """``make libhamr_ctrl.so`` in the folder (incremental, the SIL's own library) and a
    replay through ctypes that plays a stream as ``cortex_m/pil_main.c`` does: a missed
    tick is reported before the next step, a command applies before its step."""

    name: str = "host"
    sources: SourceSet = HOST

    def tools_missing(self) -> list[str]:
        return [t for t in ("make", "gcc") if shutil.which(t) is None]

    def library(self, folder: Path, extra_cflags: str = "") -> Path:
        """The folder's host library (what the SIL, the PIL's recorder and the whole robot load)."""
        return build_host(folder, extra_cflags)

    def build(self, folder: Path, core: Core, work: Path) -> tuple[Image, ...]:
        # built in the folder, not in work: it is the library the SIL and the build use
        return (Image(self.name, self.name, self.library(folder)),)

    def replay(self, image: Image, streams: Sequence[Stream], work: Path) -> Replay:
        host = HostCore(image.path, 1)
        dac, tel = [], []
        for s in streams:
            host.init()   # a fresh core per stream, like pil_main.c's OP_RESET
            pending = 0
            for k, op in enumerate(s.ops):
                if op == OP_MISSED:
                    pending += 1
                    continue
                if op == OP_COMMAND:
                    host.integral(s.integral)
                    if host.command(s.ref, bool(s.enable)) != 0:
                        raise RuntimeError(f"{s.name}: command {s.ref} rejected by the core")
                if pending:
                    host.missed(pending)
                    pending = 0
                dac.append(host.step(s.vm[k][None], s.v[k][None])[0])
                tel.append(host.telemetry()[0])
        return Replay(image, np.array(dac, np.uint16).reshape(-1, N_CHANNELS),
                      np.array(tel, np.uint8).reshape(len(tel), host.tel_size))


HOST_TARGET = HostTarget()

__all__ = ["HostTarget", "HOST_TARGET", "LIBRARY"]
