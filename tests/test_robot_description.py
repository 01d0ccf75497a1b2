"""Robot description files: the embedded default, validation errors, `robot show`."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import run_main, set_key
from hamrgen.robot.load import load, parse
from hamrgen.robot.schema import iter_fields
from hamrgen.report.robot import render

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True,
                          text=True, cwd=REPO)


def test_embedded_default_loads_with_four_differing_legs():
    r = load()
    assert r.name == "hamr" and r.loop_hz == 2500.0
    assert r.legs == ("FL", "FR", "RL", "RR") and len(r.channel_names) == 8
    k = [r.get(f"legs.{leg}.swing.stiffness_N_per_m") for leg in r.legs]
    assert len(set(k)) == 4 and max(k) / min(k) < 1.1


def test_show_output_is_loadable_and_equal(hamr_text):
    r = load()
    again = parse(render(r), "shown")
    assert again.data == r.data


# Each error class: (description, edit of the default text, words the message must hold)
BAD = {
    "unknown key": (lambda t: t.replace("[loop]\n", "[loop]\nrate_hz = 2500.0\n", 1),
                    ["loop.rate_hz", "unknown key", "rate_Hz"]),
    "unknown table": (lambda t: t + "\n[legs.XX]\nfoo = 1\n", ["legs.XX", "unknown key"]),
    "missing key": (lambda t: re.sub(r"(?m)^bias_V = .*\n", "", t, count=1),
                    ["drive.bias_V", "missing key", "(0, 1000] V"]),
    "missing leg": (lambda t: t[:t.index("[legs.RR]")], ["legs.RR", "missing key"]),
    "wrong type": (lambda t: set_key(t, "drive", "dac_bits", '"twelve"'),
                   ["drive.dac_bits", "expected a number", "integer in [4, 24]"]),
    "float for int": (lambda t: set_key(t, "drive", "dac_bits", "12.5"),
                      ["drive.dac_bits", "expected an integer"]),
    "bool for number": (lambda t: set_key(t, "adc", "bits", "true"),
                        ["adc.bits", "expected a number"]),
    "list length": (lambda t: set_key(t, "legs.FR", "foot_offset_m", "[0.0, 1e-3]"),
                    ["legs.FR.foot_offset_m", "expected 3 numbers"]),
    "out of range": (lambda t: set_key(t, "legs.RL.lift", "stiffness_N_per_m", "-5.0"),
                     ["legs.RL.lift.stiffness_N_per_m", "out of range", "(0, 100000] N/m"]),
    "zero where positive": (lambda t: set_key(t, "loop", "rate_Hz", "0.0"),
                            ["loop.rate_Hz", "out of range", "(0, 100000] Hz"]),
    "nan": (lambda t: set_key(t, "legs.FL.swing", "capacitance_F", "nan"),
            ["legs.FL.swing.capacitance_F", "not finite"]),
    "inf": (lambda t: set_key(t, "contact", "friction_coefficient", "inf"),
            ["contact.friction_coefficient", "not finite"]),
    "inconsistent limits": (lambda t: set_key(t, "drive", "v_min_V", "230.0"),
                            ["drive.v_min_V", "v_min_V < v_max_V"]),
    "bad name": (lambda t: t.replace('name = "hamr"', 'name = "my robot/1"'), ["name", "letters"]),
    "schema version": (lambda t: t.replace("schema_version = 1", "schema_version = 2"),
                       ["schema_version", "[1, 1]"]),
    "stiff circuit": (lambda t: set_key(t, "legs.RR.lift", "dielectric_capacitance_F", "1e-13"),
                      ["legs.RR.lift.dielectric_resistance_ohm", "plant_substeps"]),
    "toml syntax": (lambda t: t.replace("[loop]", "[loop", 1), ["not valid TOML", "line"]),
    "ground range misses nominal": (
        lambda t: t.replace("[arena]\n", "[arena]\nfriction_coefficient_range = [0.6, 0.9]\n", 1),
        ["arena.friction_coefficient_range", "nominal friction_coefficient = 0.5",
         "low <= nominal <= high"]),
    "ground range length": (
        lambda t: t.replace("[arena]\n", "[arena]\nnormal_stiffness_range_N_per_m = [100.0]\n", 1),
        ["arena.normal_stiffness_range_N_per_m", "expected 2 numbers", "(optional)"]),
    "ground range zero stiffness": (
        lambda t: t.replace("[arena]\n", "[arena]\nnormal_stiffness_range_N_per_m = [0.0, 2e3]\n", 1),
        ["arena.normal_stiffness_range_N_per_m", "element 0", "out of range"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_robot_file_gives_one_clear_error(case, hamr_text, write_robot):
    edit, words = BAD[case]
    path = write_robot(edit(hamr_text))
    proc = run_main("robot", "show", "--robot", str(path))   # in-process; a subprocess below
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert str(path) in proc.stderr
    for w in words:
        assert w in proc.stderr, (w, proc.stderr)
    problems = [ln for ln in proc.stderr.splitlines() if str(path) in ln]
    assert len(problems) == 1, proc.stderr  # one error per problem, no cascade


def test_several_problems_are_all_reported(hamr_text, write_robot):
    t = set_key(set_key(hamr_text, "adc", "bits", "99"), "legs.FL.lift", "shunt_ohm", "-1.0")
    proc = run_cli("robot", "show", "--robot", str(write_robot(t)))
    assert proc.returncode == 2
    assert "adc.bits" in proc.stderr and "legs.FL.lift.shunt_ohm" in proc.stderr


def test_missing_file_and_directory(tmp_path):
    for target in (str(tmp_path / "nope.toml"), str(tmp_path)):
        proc = run_cli("robot", "show", "--robot", target)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr and target in proc.stderr


def test_robot_show_prints_resolved_description_with_derived_values():
    proc = run_cli("robot", "show")
    assert proc.returncode == 0, proc.stderr
    assert "[legs.RR.lift]" in proc.stdout
    assert ("derived: in-air modes of the plant linearised at u_0 with the drive circuit "
            "(DAC command as input)") in proc.stdout


def test_docs_describe_every_key():
    doc = (REPO / "docs" / "robot-format.md").read_text()
    for key, _ in iter_fields():
        leaf = key.split(".")[-1]
        assert f"`{leaf}`" in doc, leaf


# ---- a body that cannot stand (issue 23): refused by `robot show` and `build` ----

CANNOT_STAND = {
    # the chassis 30 mm tall: its underside below the feet, legs at rest
    "feet do not reach the floor": (lambda t: set_key(t, "body", "chassis_size_m",
                                                      "[45.0e-3, 20.0e-3, 30.0e-3]"),
                                    "the feet do not reach the floor at u_0"),
    # six times the chassis: each lift asks for ~1.7 x the drive's headroom
    "lifts cannot hold it": (lambda t: set_key(t, "body", "chassis_mass_kg", "7.2e-3"),
                             "the lifts cannot hold the body"),
    # the chassis' centre of mass 18 mm back: the robot's is behind its rear feet (12.75 mm)
    "centre of mass past the feet": (lambda t: set_key(t, "body", "chassis_com_m",
                                                       "[-18.0e-3, 0.0, -0.38e-3]"),
                                     "its centre of mass is past its rear feet"),
}


@pytest.mark.parametrize("case", sorted(CANNOT_STAND))
def test_a_body_that_cannot_stand_is_refused_in_one_line(case, hamr_text, write_robot, tmp_path):
    edit, words = CANNOT_STAND[case]
    path = write_robot(edit(hamr_text))
    proc = run_main("robot", "show", "--robot", str(path))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stdout == ""
    lines = [ln for ln in proc.stderr.splitlines() if str(path) in ln]
    assert len(lines) == 1 and words in lines[0], proc.stderr
    out = tmp_path / "build"
    proc = run_main("build", "--robot", str(path), "--out", str(out), "--quiet")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert [ln for ln in proc.stderr.splitlines() if words in ln]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_the_default_body_stands_with_margin():
    from hamrgen.plant.standing import check_standing, standing_margins
    from hamrgen.plant.tipping import support
    r = load()
    check_standing(r)
    assert all(0.2 < v < 0.4 for v in standing_margins(r).values())
    # it tips over its front or rear feet at 45.9 deg, its side feet at 54.8 deg
    tip = support(r).tip_deg
    assert tip["front"] == pytest.approx(45.9, abs=0.1) and tip["rear"] == pytest.approx(46.0, abs=0.1)
    assert tip["left"] == pytest.approx(54.8, abs=0.1) == tip["right"]
