"""Shared fixtures: the embedded default robot's text and a writer for edited copies, the
default robot's identification (one per session), and the CLI run in-process."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path
from types import SimpleNamespace

import pytest

from hamrgen.robot.load import embedded_text


@pytest.fixture(scope="session")
def default_ident():
    """``identify(load())`` of the embedded robot, once per session: test_codegen, test_sil,
    test_design, test_tuning and the PIL fixture each designed on their own copy (~5-10 s
    each); an Identification is a frozen dataclass that no test modifies."""
    from hamrgen.ident.identification import identify
    from hamrgen.robot.load import load
    return identify(load())


def run_main(*args: str) -> SimpleNamespace:
    """``hamrgen ARGS`` through ``hamrgen.cli.main`` in this process: (returncode, stdout,
    stderr) like ``subprocess.run``, without the ~2-4 s a fresh interpreter spends importing
    hamrgen's dependencies. An exception main does not turn into an exit status propagates
    (the test fails, as "Traceback" in a subprocess's stderr would). Each test file that
    uses it keeps one subprocess test of the same command."""
    from hamrgen.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:          # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else 1
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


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


def adc_counts(rng, k: int, n: int):
    """Tick ``k``'s ADC counts (V^m, V: (n, 8)) of the twin-against-C streams: in blocks of
    50 ticks, uniform 12-bit counts, railed and alternating channels, counts about
    mid-scale with a small V^m - V, or any 16-bit count (saturated by the core)."""
    import numpy as np
    kind = (k // 50) % 4
    if kind == 3:   # any 16-bit count: saturated at the ADC full scale, counted
        return rng.integers(0, 2 ** 16, (n, 8)), rng.integers(0, 2 ** 16, (n, 8))
    if kind == 0:
        return rng.integers(0, 4096, (n, 8)), rng.integers(0, 4096, (n, 8))
    if kind == 1:
        vm = np.where((np.arange(8) + k) % 2, 4095, 0) * np.ones((n, 1), int)
        return vm, 4095 - vm
    vm = 1843 + rng.integers(-400, 400, (n, 8))
    return vm, np.clip(vm + rng.integers(-30, 30, (n, 8)), 0, 4095)
