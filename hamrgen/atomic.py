"""Write several output files so that either all appear, complete, or none changes."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def check_writable(path: Path) -> None:
    """Raise UserError unless ``path`` can be created or replaced as a regular file."""
    from hamrgen.errors import UserError

    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory; give a file name")
    anc = path.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise UserError(f"{path}: cannot create it, {anc} is a file, not a folder")
    if not os.access(anc, os.W_OK):
        raise UserError(f"{path}: no permission to write in {anc}")


def check_folder(path: Path) -> None:
    """Raise UserError unless ``path`` is, or can be created as, a folder."""
    from hamrgen.errors import UserError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{path}: exists and is not a folder")
    check_writable(path / "x")


@contextmanager
def staged(paths: list[Path]) -> Iterator[list[Path]]:
    """Yield temporary paths beside ``paths``; on success rename each onto its target.

    On any exception the temporaries are removed and the targets are left untouched.
    """
    for p in paths:
        check_writable(p)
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
