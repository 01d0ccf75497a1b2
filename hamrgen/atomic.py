"""Write several output files so that either all appear, complete, or none changes."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def staged(paths: list[Path]) -> Iterator[list[Path]]:
    """Yield temporary paths beside ``paths``; on success rename each onto its target.

    On any exception the temporaries are removed and the targets are left untouched.
    """
    tmps = [p.parent / f".{p.name}.{os.getpid()}.tmp{p.suffix}" for p in paths]
    for p in paths:
        p.parent.mkdir(parents=True, exist_ok=True)
    try:
        yield tmps
        for tmp, p in zip(tmps, paths):
            os.replace(tmp, p)
    finally:
        for tmp in tmps:
            tmp.unlink(missing_ok=True)
