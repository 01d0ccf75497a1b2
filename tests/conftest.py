"""Shared fixtures: the embedded default robot's text and a writer for edited copies."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hamrgen.robot.load import embedded_text


@pytest.fixture
def hamr_text() -> str:
    return embedded_text("hamr")


def set_key(text: str, table: str, key: str, value: str) -> str:
    """Replace ``key = ...`` inside ``[table]`` of a TOML text (first occurrence)."""
    m = re.search(rf"(?m)^\[{re.escape(table)}\][^\n]*\n", text)
    assert m, table
    start = m.end()
    nxt = text.find("\n[", start)
    end = len(text) if nxt < 0 else nxt
    body, n = re.subn(rf"(?m)^{re.escape(key)} = [^#\n]*", f"{key} = {value} ", text[start:end], count=1)
    assert n == 1, (table, key)
    return text[:start] + body + text[end:]


@pytest.fixture
def write_robot(tmp_path: Path):
    def write(text: str, name: str = "robot.toml") -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p
    return write
