"""MISRA-style gate: cppcheck's MISRA addon finds nothing the deviation list does not cover.

The gate (hamrgen/sil/checks.py) runs cppcheck 2.10 --addon=misra over a freshly generated
folder (the core and the hand-written support) and matches every finding against
misra-deviations.txt; a finding no entry covers fails. docs/firmware-checks.md.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hamrgen.codegen.render import build_core, write
from hamrgen.errors import UserError
from hamrgen.sil.checks import (TEST_DESIGN, Deviation, Finding, gate, load_deviations,
                                load_design, misra_findings, per_rule)

REPO = Path(__file__).resolve().parents[1]
DEVIATIONS = REPO / "misra-deviations.txt"

pytestmark = pytest.mark.skipif(shutil.which("cppcheck") is None,
                                reason="cppcheck not installed (Debian: apt-get install cppcheck)")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    des = load_design(TEST_DESIGN)
    out = tmp_path_factory.mktemp("misra") / "firmware"
    write(build_core(des), des, out)
    return out


def test_no_finding_outside_the_deviation_list(folder):
    res = gate(misra_findings(folder), load_deviations(DEVIATIONS))
    print(f"MISRA: {len(res.findings)} findings, {len(res.deviated)} deviated: {per_rule(res.findings)}")
    for d in res.unused:
        print(f"stale deviation {DEVIATIONS.name}:{d.line_no}: {d.rule} {d.file} {d.code}")
    assert res.ok, "findings not in misra-deviations.txt (fix the code, or add a deviation " \
        "with its reason):\n" + "\n".join(map(str, res.new))
    assert res.findings, "cppcheck reported nothing at all: is the addon running?"
    # every entry is permanent and still needed: a stale one would hide a later finding
    assert not res.unused, "stale deviations (remove them):\n" + "\n".join(
        f"{DEVIATIONS.name}:{d.line_no}: {d.rule} | {d.file} | {d.code}" for d in res.unused)
    assert not any("PENDING" in d.reason for d in load_deviations(DEVIATIONS))


def test_gate_reports_a_new_finding_and_honours_a_deviation(tmp_path):
    (tmp_path / "a.c").write_text("#include <stdint.h>\nint32_t f(int32_t x);\n"
                                  "int32_t f(int32_t x) { return x << 2; }\n")
    fs = misra_findings(tmp_path, ["a.c"])
    assert any(f.rule == "10.1" and f.line == 3 for f in fs), fs
    assert not gate(fs, []).ok
    dev = Deviation("10.1", "a.c", "*return x << 2;*", "test", 1)
    res = gate(fs, [dev] + [Deviation(f.rule, "*", "*", "rest", 2) for f in fs if f.rule != "10.1"])
    assert res.ok and any(d is dev for _, d in res.deviated)


def test_deviation_list_entries_have_a_reason_and_bad_lines_are_named(tmp_path):
    devs = load_deviations(DEVIATIONS)
    assert devs and all(len(d.reason) > 10 for d in devs)
    bad = tmp_path / "dev.txt"
    bad.write_text("# comment\n10.1 | *.c | no reason here\n")
    with pytest.raises(UserError, match=r"dev.txt:2: a deviation is 'rule \| file glob"):
        load_deviations(bad)


def test_cli_exits_1_on_a_new_finding_with_one_line_per_finding(folder, tmp_path):
    empty = tmp_path / "none.txt"
    empty.write_text("# no deviations\n")
    proc = subprocess.run([sys.executable, "-m", "hamrgen.sil.checks", "misra", str(folder),
                           "--deviations", str(empty), "--sources", "replay.c"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 1, proc.stderr
    assert "NEW  replay.c:" in proc.stdout   # its deviated <stdio.h>, undeviated here
    proc = subprocess.run([sys.executable, "-m", "hamrgen.sil.checks", "misra", str(tmp_path / "nope")],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and "no such folder" in proc.stderr and "Traceback" not in proc.stderr
