"""MISRA-style gate: cppcheck's MISRA addon finds nothing the deviation list does not cover.

The gate (hamrgen/checks/misra.py) runs cppcheck 2.10 --addon=misra over a freshly generated
folder (the core and the hand-written support) and matches every finding against
misra-deviations.txt; a finding no entry covers fails. docs/firmware-checks.md.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hamrgen.codegen.render import build_core, write
from hamrgen.errors import UserError
from hamrgen.checks.fuzz import TEST_DESIGN, load_design
from hamrgen.checks.misra import Deviation, Finding, gate, load_deviations, misra_findings, per_rule

REPO = Path(__file__).resolve().parents[1]
DEVIATIONS = REPO / "misra-deviations.txt"

pytestmark = pytest.mark.skipif(shutil.which("cppcheck") is None,
                                reason="cppcheck not installed (Debian: apt-get install cppcheck)")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    # the test design with the learning term on, integral action on the lifts and the
    # stop guard on them (the default core's parts; the test design predates them): the
    # templates only add them, so one folder covers every part and every deviation is used.
    # The integral gains are stand-ins (a hundredth of the position gain): the gate reads
    # the code's shape.
    des = load_design(TEST_DESIGN)
    ctls = tuple(dataclasses.replace(c, Li=np.array([[0.0, 0.0], [0.0, 0.01 * c.L[1, 2]]]))
                 for c in des.controllers)
    des = dataclasses.replace(des, controllers=ctls,
                              options=dataclasses.replace(des.options, learning="lift",
                                                          stop_guard="lift"))
    assert des.controllers[0].integrated == (1,)
    out = tmp_path_factory.mktemp("misra") / "firmware"
    core = build_core(des)
    assert "sgp1" in core.programs[0].signals    # the guard's 32-bit push is gated too
    write(core, des, out)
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
    proc = subprocess.run([sys.executable, "-m", "hamrgen.checks", "misra", str(folder),
                           "--deviations", str(empty), "--sources", "replay.c"],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 1, proc.stderr
    assert "NEW  replay.c:" in proc.stdout   # its deviated <stdio.h>, undeviated here
    proc = subprocess.run([sys.executable, "-m", "hamrgen.checks", "misra", str(tmp_path / "nope")],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and "no such folder" in proc.stderr and "Traceback" not in proc.stderr


def test_findings_do_not_depend_on_the_cppcheck_build_dir(folder):
    """The whole-folder rules (2.3, 2.5, 8.6: unused or defined twice across files) are
    found with and without --cppcheck-build-dir, the same findings either way."""
    with_dir = misra_findings(folder)
    without = misra_findings(folder, build_dir=False)
    assert with_dir == without
    assert {"2.3", "2.5", "8.6"} <= {f.rule for f in without}


def _planted(folder: Path, tmp_path: Path, file: str, text: str) -> Path:
    out = tmp_path / "planted"
    shutil.copytree(folder, out)
    with open(out / file, "a") as fh:
        fh.write(text)
    return out


def test_a_non_misra_cppcheck_error_fails_the_gate(folder, tmp_path):
    """cppcheck's own errors count: a planted comparison of pointers to two objects (undefined,
    C99 6.5.8p5) fails the gate, and no deviation, not even a catch-all, covers it."""
    planted = _planted(folder, tmp_path, "cortex_m/skel_startup.c",
                       "extern uint32_t skel_planted_a;\nextern uint32_t skel_planted_b;\n"
                       "int skel_planted(void);\n"
                       "int skel_planted(void) { return (&skel_planted_a < &skel_planted_b) ? 1 : 0; }\n")
    fs = misra_findings(planted, ["cortex_m/skel_startup.c"])
    bad = [f for f in fs if f.tool == "cppcheck" and f.rule == "comparePointers"]
    assert bad and "&skel_planted_a < &skel_planted_b" in bad[0].code, fs
    res = gate(fs, load_deviations(DEVIATIONS) + [Deviation("*", "*", "*", "catch-all", 999)])
    assert not res.ok and set(res.new) == set(bad)
    # the shipped skeleton has none left (it copies .data and zeroes .bss on a length)
    assert not [f for f in misra_findings(folder, ["cortex_m/skel_startup.c"]) if f.tool == "cppcheck"]


@pytest.mark.parametrize("file, text, blanket", [
    # an integer-to-pointer cast that is no register access, in a folder whose old entry
    # `11.4 | cortex_m/* | *` covered any line
    ("cortex_m/skel_main.c",
     "volatile uint32_t *skel_planted(void);\n"
     "volatile uint32_t *skel_planted(void) { return (volatile uint32_t *)0x20001000u; }\n",
     Deviation("11.4", "cortex_m/*", "*", "the old blanket entry", 998)),
    # an unused macro in the meta header that is no design metadata the entries name (the
    # old entry `2.5 | *_meta.h | #define *` covered any)
    ("hamr_meta.h", "#define HAMR_PLANTED_UNUSED 1u\n",
     Deviation("2.5", "*_meta.h", "#define *", "the old blanket entry", 998)),
])
def test_a_deviation_covers_only_what_its_reason_names(folder, tmp_path, file, text, blanket):
    src = "cortex_m/skel_main.c" if file.startswith("cortex_m") else "hamr_fw.c"
    planted = _planted(folder, tmp_path, file, text)
    fs = misra_findings(planted, [src])   # one file: fast (its whole-folder rules aside)
    ours = [f for f in fs if f.file == file and "PLANTED" in f.code.upper()]
    assert ours, fs
    assert set(ours) <= set(gate(fs, load_deviations(DEVIATIONS)).new)
    assert not set(ours) & set(gate(fs, [blanket] + load_deviations(DEVIATIONS)).new)   # the blanket hid it
    # every entry names a pattern, not any line of its file
    assert all(d.code.strip("* ") for d in load_deviations(DEVIATIONS))
