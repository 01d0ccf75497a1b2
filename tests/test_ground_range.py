"""The ground as a stated uncertainty (issue 20, item 3): the floor's plausible range
(`hamrgen.robot.ground`), its optional description keys, the build's whole-robot stage
reuse, and report.md's "Ground range" table (synthetic stage documents: no simulation)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from conftest import run_main
from hamrgen.report.build import _without_key
from hamrgen.report.whole import ground_lines, whole_lines
from hamrgen.robot.ground import COLUMNS, ENDS, HELD, ground_range
from hamrgen.robot.load import Robot, load, parse


def test_the_default_range_of_the_embedded_robot():
    r = load()
    g = ground_range(r)
    assert ENDS == ("low", "high") and COLUMNS == ("low", "nominal", "high")
    assert [(k.key, k.low, k.nominal, k.high) for k in g.keys] == [
        ("friction_coefficient", 0.3, 0.5, 0.9),
        ("normal_stiffness_N_per_m", 125.0, 500.0, 2000.0),
        ("normal_damping_Ns_per_m", 0.0125, 0.05, 0.2),
        ("tangential_stiffness_N_per_m", 125.0, 500.0, 2000.0),
        ("tangential_damping_Ns_per_m", 0.0125, 0.05, 0.2)]
    assert g["friction_coefficient"].basis.startswith("card stock")
    assert set(HELD) == {"slope_deg"}
    doc = g.document()
    assert json.loads(json.dumps(doc)) == doc and set(doc["keys"]) == {k.key for k in g.keys}
    with pytest.raises(ValueError, match="no end 'soft'"):
        g.arena_at("soft")


@pytest.mark.parametrize("end", ENDS)
def test_a_robot_at_an_end_is_the_description_with_its_floor_moved(end):
    r = load()
    g = ground_range(r)
    e = g.robot_at(r, end)
    assert e.name == f"hamr-ground-{end}" and f"(ground {end})" in e.source
    assert {k: e.data["arena"][k] for k in g.arena_at(end)} == g.arena_at(end)
    for held in HELD:                                       # held at the nominal
        assert e.data["arena"][held] == r.data["arena"][held]
    for table in set(r.data) - {"arena", "name", "loop"}:   # nothing else moves
        assert e.data[table] == r.data[table], table
    steps = {"low": 8, "high": 32}[end]                     # but the step, on a stiffer floor
    assert e.data["loop"] == {**r.data["loop"], "whole_robot_substeps": steps}
    assert parse(e.text, "again").data == e.data            # its text states what runs
    assert "# [E] card stock" in e.text                     # comments kept
    assert g.robot_at(r, "nominal") is r


def test_a_description_not_written_key_by_key_gets_the_end_in_its_data():
    r = load()
    bare = Robot(data=r.data, source="bare", text="")
    e = ground_range(bare).robot_at(bare, "high")
    assert e.data["arena"]["normal_stiffness_N_per_m"] == 2000.0 and e.text == ""
    assert bare.data["arena"]["normal_stiffness_N_per_m"] == 500.0     # not mutated
    assert e.data["loop"]["whole_robot_substeps"] == 32 and bare.data["loop"]["whole_robot_substeps"] == 8


def test_a_stiffer_floor_runs_on_a_step_refined_for_its_fastest_contact_motion():
    """docs/plant-model.md, "The whole robot's step": the description's step is converged
    on its own floor. At the high end (stiffness and damping x4) the pronk at 30 Hz moved
    its E_cont 3.7 points from 8 to 16 substeps and 6.2 from 16 to 32 (0.8 from 32 to 64),
    so an end runs at the description's step times the larger of sqrt(stiffness ratio)
    (a spring's period) and the damping ratio (a damper's time constant). A softer floor
    keeps the description's step, and no floor asks past the schema's 256."""
    from hamrgen.robot.ground import converged_substeps
    r = load()
    a = r.data["arena"]
    k, b = a["normal_stiffness_N_per_m"], a["normal_damping_Ns_per_m"]
    assert converged_substeps(r, {"normal_stiffness_N_per_m": 4 * k}) == 16
    assert converged_substeps(r, {"normal_stiffness_N_per_m": 4 * k, "normal_damping_Ns_per_m": 4 * b}) == 32
    assert converged_substeps(r, {"tangential_damping_Ns_per_m": 3 * a["tangential_damping_Ns_per_m"]}) == 24
    assert converged_substeps(r, {"normal_stiffness_N_per_m": k / 4, "normal_damping_Ns_per_m": b / 4}) == 8
    assert converged_substeps(r, {"normal_stiffness_N_per_m": 1e6 * k}) == 256


def test_the_description_can_state_its_own_range(hamr_text):
    text = hamr_text.replace("[arena]\n", "[arena]\nnormal_stiffness_range_N_per_m = [400, 800.0]\n"
                             "friction_coefficient_range = [0.5, 0.5]\n", 1)
    r = parse(text, "own range")
    assert r.data["arena"]["normal_stiffness_range_N_per_m"] == [400.0, 800.0]
    g = ground_range(r)
    k = g["normal_stiffness_N_per_m"]
    assert (k.low, k.high) == (400.0, 800.0) and k.basis.startswith("description")
    assert g["friction_coefficient"].low == g["friction_coefficient"].high == 0.5
    assert g["normal_damping_Ns_per_m"].high == 0.2                      # the default elsewhere
    assert "normal_stiffness_range_N_per_m" not in load().data["arena"]   # optional: absent
    e = g.robot_at(r, "low")
    assert e.data["arena"]["normal_stiffness_N_per_m"] == 400.0
    assert e.data["arena"]["normal_stiffness_range_N_per_m"] == [400.0, 800.0]


def test_a_bad_range_fails_the_build_with_one_line_and_writes_nothing(hamr_text, write_robot,
                                                                    tmp_path):
    bad = write_robot(hamr_text.replace("[arena]\n", "[arena]\nnormal_damping_range_Ns_per_m = "
                                        "[0.1, 0.2]\n", 1))
    out = tmp_path / "build"
    proc = run_main("build", "--robot", str(bad), "--out", str(out), "--quiet")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    problems = [ln for ln in proc.stderr.splitlines() if str(bad) in ln]
    assert len(problems) == 1 and "arena.normal_damping_range_Ns_per_m" in problems[0]
    assert "nominal normal_damping_Ns_per_m = 0.05" in problems[0]
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == [bad.name]


def _ground_doc() -> dict:
    """The ``ground_range`` part of a whole-robot stage document, as
    `hamrgen.whole.validation` writes it."""
    cell = lambda v, e, t, s: {"v_mm_per_s": v, "E_cont_max": e, "E_track_max": t,  # noqa: E731
                               "sigma": s}
    return {"range": ground_range(load()).document(), "columns": list(COLUMNS),
            "metrics": ["v_mm_per_s", "E_cont_max", "E_track_max", "sigma"], "seed": 0,
            "judged": False, "rows": [
                {"gait": "trot", "freq_Hz": 30.0, "seed": 0, "low": cell(209.5, 26.54, 25.84, 0.899),
                 "nominal": cell(182.0, 28.36, 27.41, 0.83), "high": cell(147.0, 34.61, 33.97, 0.799)},
                {"gait": "pronk", "freq_Hz": 50.0, "seed": 0,
                 "low": {"stopped": "t = 0.31 s: the chassis went through the floor"},
                 "nominal": cell(191.0, 14.87, 16.4, 0.67), "high": cell(144.9, 35.1, 35.91, 0.631)}]}


def test_the_whole_robot_report_carries_the_ground_range_table():
    whole = {"key": {"design_sha256": "x"}, "runs": [
        {"mode": "estimator", "freq_Hz": 30.0, "E_est_leg_tip_max": 9.0, "E_est_max": 5.0},
        {"mode": "closed-loop", "gait": "trot", "freq_Hz": 30.0, "E_cont_max": 29.1,
         "E_cont_median": 28.4, "E_track_max": 27.4, "E_est_leg_tip_max": 20.0,
         "step_length_m": 5.03e-3, "v_mm_per_s": 182.0, "v_bl_per_s": 4.0, "nu": 0.6,
         "sigma": 0.83, "epsilon": 0.1, "cot": 10.0, "stride_speed_cv": 0.05,
         "heading_drift_deg_per_s": 1.0, "E_cont_by_actuator": {"swing": 20.0, "lift": 22.0}}],
        "bounds": {"E_est_leg_tip": 15.0, "E_cont": 16.0}, "ticks": 100, "seconds": 1.0,
        "bit_exact": True, "dac_in_range": True, "E_cont_max": 29.1, "E_est_leg_tip_max": 9.0,
        "paper_ranges": {g: {"v_mm_per_s": (0, 1), "sigma": (0, 1), "epsilon": (0, 1)}
                         for g in ("trot", "pronk")},
        "long_run": None, "ground_range": _ground_doc()}
    assert _without_key(whole)["ground_range"] == whole["ground_range"]   # report.json
    md = whole_lines(whole)
    at = md.index("### Ground range")
    assert md.index("| gait | f Hz | v mm/s | E_cont max % | E_track max % | sigma |") > at
    assert "| trot | 30 | 210 / 182 / 147 | 26.5 / 28.4 / 34.6 | 25.8 / 27.4 / 34.0 | 0.90 / 0.83 / 0.80 |" in md
    assert "| pronk | 50 | stopped / 191 / 145 | stopped / 14.9 / 35.1 | stopped / 16.4 / 35.9 | stopped / 0.67 / 0.63 |" in md
    assert "* pronk 50 Hz, low end: stopped: t = 0.31 s: the chassis went through the floor" in md
    text = "\n".join(md)
    assert "Reported, not part of the verdict" in text
    assert "low: mu 0.3, k 125 N/m, b 0.0125 N s/m" in text and "high: mu 0.9, k 2000 N/m" in text
    assert "k_t 125 N/m, b_t 0.0125 N s/m" in text and "held at the nominal: `slope_deg`" in text
    assert ground_lines(None) == [] and ground_lines({"rows": []}) == []
    del whole["ground_range"]                       # a whole.json from before the range
    assert "### Ground range" not in whole_lines(whole)


def test_the_ground_ranges_ends_are_part_of_the_verdict():
    """Issue 23: the running robot's bounds hold at the floor's plausible ends too. Each end
    that is over a bound fails the verdict with its channel, seed and end; a run that went
    unstable fails as stopped; a hold past a hard stop fails like the nominal floor's; and
    the figures carry the reference, so the verdict's limits group them with it."""
    from hamrgen.report.build import limits_met
    from hamrgen.whole.validation import hard_stop_over_limit, running_robot_over_bound
    g = _ground_doc()
    g["judged"] = True
    g["rows"][0]["low"].update(E_cont_channel="RL.lift", E_track_channel="RR.lift")
    g["rows"][0]["high"].update(E_cont_channel="FL.lift", E_track_channel="FL.lift",
                                hard_stop={"channel": "FL.lift", "start_s": 0.8,
                                           "held_s": 0.012})
    g["rows"][1]["high"].update(E_cont_channel="FR.lift", E_track_channel="FR.lift")
    doc = {"runs": [], "bounds": {"E_cont": 16.0, "E_track": 16.0}, "ground_range": g}
    lines = running_robot_over_bound(doc)
    assert lines == [
        "E_cont.whole.trot.30Hz.ground_low.lift = 26.54 % > 16 % (by 10.54 points; RL.lift, "
        "seed 0, the floor's low end)",
        "E_track.whole.trot.30Hz.ground_low.lift = 25.84 % > 16 % (by 9.84 points; RR.lift, "
        "seed 0, the floor's low end)",
        "E_cont.whole.trot.30Hz.ground_high.lift = 34.61 % > 16 % (by 18.61 points; FL.lift, "
        "seed 0, the floor's high end)",
        "E_track.whole.trot.30Hz.ground_high.lift = 33.97 % > 16 % (by 17.97 points; FL.lift, "
        "seed 0, the floor's high end)",
        "E_cont.whole.pronk.50Hz.ground_low = stopped (seed 0, the floor's low end: t = 0.31 s: "
        "the chassis went through the floor)",
        "E_cont.whole.pronk.50Hz.ground_high.lift = 35.10 % > 16 % (by 19.10 points; FR.lift, "
        "seed 0, the floor's high end)",
        "E_track.whole.pronk.50Hz.ground_high.lift = 35.91 % > 16 % (by 19.91 points; FR.lift, "
        "seed 0, the floor's high end)"]
    assert hard_stop_over_limit(doc) == [
        "hard_stop.whole.trot.30Hz.ground_high = 12.0 ms > 10 ms (FL.lift held past its hard "
        "stop from t = 0.800 s, seed 0)"]
    c = {"over_bounds": lines}
    named = limits_met(c, [])
    assert len(named) == 3 and all("a shortfall of the controller" in x for x in named)
    assert named[0].startswith("E_cont.whole.trot.30Hz.ground_low.lift, E_track.whole.trot.30Hz.")
    assert "Part of the verdict" in "\n".join(ground_lines(g))
    g["judged"] = False                             # a whole.json from before: reported only
    assert running_robot_over_bound(doc) == [] and hard_stop_over_limit(doc) == []


def test_the_whole_stage_is_reused_only_for_the_same_ground_range(tmp_path, monkeypatch,
                                                                  hamr_text):
    """stages.py's up-to-date check: the whole stage's key holds the range, so a description
    that states another range runs the stage again (the design hash would change too; the
    key does not rely on it)."""
    from hamrgen import stages
    from hamrgen.codegen.render import sources_hash
    from hamrgen.report.whole import FIGURE
    paths = stages.BuildPaths(tmp_path)
    core = SimpleNamespace(design_hash="d" * 64)
    des = SimpleNamespace(robot=load())
    key = {"design_sha256": core.design_hash, "sources_sha256": sources_hash(), "seed": 0,
           "ground_range": ground_range(des.robot).document()}
    (tmp_path / "whole.json").write_text(json.dumps({"key": key, "runs": []}))
    (tmp_path / FIGURE).write_bytes(b"png")

    def ran(*a, **k):
        raise RuntimeError("ran")
    monkeypatch.setattr(stages.whole_validation, "validate_whole", ran)
    doc, how = stages.stage_whole(des, core, tmp_path / "lib.so", paths, lambda s: None)
    assert how == "reused" and doc["key"] == key
    other = SimpleNamespace(robot=parse(hamr_text.replace(
        "[arena]\n", "[arena]\nfriction_coefficient_range = [0.2, 0.8]\n", 1), "other"))
    with pytest.raises(RuntimeError, match="ran"):
        stages.stage_whole(other, core, tmp_path / "lib.so", paths, lambda s: None)
