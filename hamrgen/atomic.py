"""Writing outputs so that either they appear whole or nothing changes.

One helper per shape of output: :func:`write_atomic` (a file, through a writer callback),
:func:`write_json`, :func:`staged` (several files that appear together) and
:func:`replace_folder` (a folder built in a staging folder beside it).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Callable, Iterator

from hamrgen.errors import UserError


def _existing_parent(path: Path) -> Path:
    """The nearest existing ancestor of ``path``; UserError if it is a file."""
    anc = path.parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise UserError(f"{path}: cannot create it, {anc} is a file, not a folder")
    return anc


def check_writable(path: Path) -> None:
    """Raise UserError unless ``path`` can be created or replaced as a regular file."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory; give a file name")
    anc = _existing_parent(path)
    if not os.access(anc, os.W_OK):
        raise UserError(f"{path}: no permission to write in {anc}")


def check_folder(path: Path) -> None:
    """Raise UserError unless ``path`` is, or can be created as, a folder that can be
    written in and replaced as a whole (a staging folder beside it, :func:`replace_folder`)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{path}: exists and is not a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise UserError(f"{path}: no permission to write in this folder")
    anc = _existing_parent(path)
    if not os.access(anc, os.W_OK | os.X_OK):
        what = "replace" if path.exists() else "create"
        raise UserError(f"{path}: no permission to {what} this folder in {anc}")


def write_atomic(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    """Create ``path`` through ``write(fh)`` on a temporary file in the same folder, then
    rename it onto ``path`` (permissions as for a plain new file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    write_atomic(path, lambda fh: fh.write(text.encode()))


def write_json(path: Path, doc: dict) -> None:
    """Deterministic JSON (sorted keys, one space indent, no NaN), written atomically."""
    write_text(path, json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n")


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


@contextmanager
def replace_folder(out: Path, copy_existing: bool = False, tag: str = "") -> Iterator[Path]:
    """Yield a staging folder beside ``out``; on success it replaces ``out`` as a whole.

    ``copy_existing``: the staging folder starts as a copy of ``out`` (incremental builds).
    On any exception (Ctrl-C included) the staging folder goes and ``out`` is untouched.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.{tag}"))
    try:
        if copy_existing and out.is_dir():
            shutil.copytree(out, stage, dirs_exist_ok=True, symlinks=True)
        yield stage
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
