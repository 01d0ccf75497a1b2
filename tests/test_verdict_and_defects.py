"""Issue 11: a failed verdict is a failed build (exit 3), Ctrl-C during the feed-forward
solves, and the small defects (empty description, v_max_V above the bias, the
no-permission message, the two kinds of modes)."""

from __future__ import annotations

import copy
import json
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import pytest

from conftest import set_key
from hamrgen import atomic
from hamrgen.api import BuildResult
from hamrgen.cli import build_parser, verdict_exit_code
from hamrgen.design.pipeline import DesignOptions
from hamrgen.errors import RobotError, UserError
from hamrgen.report.build import (BOUNDS, checks, design_limits, failed_metric_lines,
                                  identification_lines, markdown, report_document)
from hamrgen.report.design import format_tables
from hamrgen.report.robot import derived_comments
from hamrgen.robot.load import load, parse
from hamrgen.whole.validation import hard_stop_over_limit

REPO = Path(__file__).resolve().parents[1]
FREQS = ("10", "20", "30", "40", "50")
GAITS = ("trot", "pronk")


def _pair(v: float) -> dict:
    return {"swing": v, "lift": v}


def synthetic_sil(est: float = 5.0, cont: float = 8.0, diff: float = 0.2) -> dict:
    """A SIL document of the shape `hamrgen.sil.validation` writes, every metric equal."""
    e_est = {env: {f: _pair(est) for f in FREQS} for env in ("air", "contact")}
    e_cont = {env: {g: {f: _pair(cont) for f in FREQS} for g in GAITS} for env in ("air", "contact")}
    d_est = {env: {f: _pair(diff) for f in FREQS} for env in ("air", "contact")}
    d_cont = {env: {g: {f: _pair(diff) for f in FREQS} for g in GAITS} for env in ("air", "contact")}
    fixed = {"E_est": e_est, "E_cont": e_cont, "E_track": copy.deepcopy(e_cont)}
    return {"fixed": fixed, "float": copy.deepcopy(fixed),
            "fixed_minus_float": {"E_est": d_est, "E_cont": d_cont, "E_track": copy.deepcopy(d_cont)},
            "bit_exact": True, "dac_in_range": True, "max_dq_percent_p2p": 0.001,
            "ticks_simulated": 1000, "replicas": 8, "mismatched_ticks": 0, "seconds": 1.0,
            "gated_ticks": 0}


def failing_sil() -> dict:
    sil = synthetic_sil()
    sil["fixed"]["E_cont"]["contact"]["pronk"]["50"]["lift"] = 16.3
    sil["fixed_minus_float"]["E_est"]["air"]["10"]["swing"] = -1.25
    return sil


# ---------------------------------------------------------------------------- verdict


def _whole(tip: float = 5.0, cont: float = 8.0, dac: bool = True, track: float | None = None) -> dict:
    """A whole-robot stage document of the shape `hamrgen.whole.validation` writes."""
    runs = [{"mode": "estimator", "freq_Hz": f, "E_est_leg_tip_max": tip} for f in (10.0, 30.0)]
    seeds = [{"seed": s, "E_cont_max": cont - s, "E_cont_channel": "FR.lift",
              "E_track_max": (cont if track is None else track) - s, "E_track_channel": "RL.swing"}
             for s in (2, 0, 1)]
    runs += [{"mode": "closed-loop", "gait": "pronk", "freq_Hz": 10.0, "E_cont_max": cont,
              "E_track_max": cont if track is None else track, "seeds": seeds}]
    return {"runs": runs, "bounds": {"E_est_leg_tip": 15.0, "E_cont": 16.0, "E_track": 16.0},
            "dac_in_range": dac, "bit_exact": True}


def test_the_whole_robots_estimator_is_part_of_the_verdict():
    """Leg-tip E_est of the full-robot estimator experiment and the DAC range are judged."""
    assert checks(synthetic_sil(), _whole())["within_bounds"]
    c = checks(synthetic_sil(), _whole(tip=15.4))
    assert not c["within_bounds"]
    assert c["over_bounds"] == ["E_est_leg_tip.whole.10 = 15.40 % > 15 % (by 0.40 points)",
                                "E_est_leg_tip.whole.30 = 15.40 % > 15 % (by 0.40 points)"]
    assert verdict_exit_code(c) == 3
    assert not checks(synthetic_sil(), _whole(dac=False))["dac_in_range"]
    assert checks(synthetic_sil(), None) == checks(synthetic_sil())    # no whole stage: the SIL's


def test_the_running_robots_e_cont_and_e_track_are_part_of_the_verdict():
    """Issue 23: the running robot's E_cont and E_track (worst channel, worst seed) fail the
    build past 16 %, each named with its channel and seed, and the verdict names the drive
    where the reference's feed-forward already uses all of it, else a shortfall of the
    controller (not a physical limit)."""
    from hamrgen.report.build import limits_met
    c = checks(synthetic_sil(), _whole(cont=25.0, track=15.9))
    assert c["over_bounds"] == ["E_cont.whole.pronk.10Hz.lift = 25.00 % > 16 % "
                                "(by 9.00 points; FR.lift, seed 0, the worst of 3)"]
    assert verdict_exit_code(c) == 3
    c = checks(synthetic_sil(), _whole(cont=12.0, track=16.5))      # the leg, not the estimate
    assert c["over_bounds"] == ["E_track.whole.pronk.10Hz.swing = 16.50 % > 16 % "
                                "(by 0.50 points; RL.swing, seed 0, the worst of 3)"]
    c = checks(synthetic_sil(), _whole(cont=25.0))
    drive = {"name": "drive used by the feed-forward (pronk-10Hz, FR.lift)", "value": 0.6,
             "per_reference": {"pronk-10Hz": {"use": 0.6, "channel": "FR.swing", "by_actuator": {
                 "swing": {"use": 0.6, "channel": "FR.swing"},
                 "lift": {"use": 0.99, "channel": "FR.lift"}}}}}
    hold = {"channel": "FR.lift", "start_s": 0.5, "held_s": 0.02, "seed": 1}
    c["over_bounds"] += hard_stop_over_limit({"runs": [{**_whole()["runs"][2], "hard_stop": hold}]})
    named = limits_met(c, [drive])      # per reference and kind: the lifts' drive is used up
    assert named[0] == ("E_cont.whole.pronk.10Hz.lift, hard_stop.whole.pronk.10Hz: limited by "
                        "the drive, the feed-forward of pronk-10Hz drives FR.lift to 99 % of the "
                        "range about u_0: no drive is left to carry the body's load and the landing")
    assert len(named) == 2 and named[1].startswith(
        "E_track.whole.pronk.10Hz.swing: no physical limit met (the feed-forward of pronk-10Hz "
        "uses 60 % of the drive range): a shortfall of the controller")
    drive["per_reference"]["pronk-10Hz"]["by_actuator"]["lift"]["use"] = 0.7
    named = limits_met(c, [drive])
    assert len(named) == 2 and all("shortfall of the controller" in x for x in named)
    # a document from before E_track was judged: E_cont alone
    old = _whole(cont=12.0, track=30.0)
    del old["bounds"]["E_track"]
    assert checks(synthetic_sil(), old)["within_bounds"]


def test_the_running_robots_estimate_over_its_long_run_is_part_of_the_verdict():
    """Issue 23: an estimate that walks away on the running robot (measured with the lift
    integral at trot 50 Hz: actuator E_est 4.0 % from 0.2 s, 20.4 % over the last 15
    strides of 60 s) fails like the estimator experiment's long run: over the last
    window's bound, and by its rise over the first; a held estimate, or a document from
    before the windows carried E_est, gives no line."""
    from hamrgen.whole.validation import running_robot_over_bound

    def w(start: float, est: float) -> dict:
        return {"from_s": start, "E_cont_max": 10.0, "E_cont_channel": "RR.lift",
                "E_track_max": 11.0, "E_track_channel": "RR.lift", "E_est_max": est,
                "E_est_channel": "FL.lift"}

    def doc(*windows) -> dict:
        return {"bounds": {"E_cont": 16.0, "E_track": 16.0,
                           "long_run": {"E_est": 8.0, "E_est_leg_tip": 10.0, "drift_pp": 2.0}},
                "runs": [], "long_running": [{"gait": "trot", "freq_Hz": 50.0, "seed": 0,
                                              "seconds": 30.0, "windows": list(windows)}]}

    assert running_robot_over_bound(doc(w(0.2, 4.0), w(15.0, 23.1), w(29.69, 20.4))) == [
        "E_est.whole.trot.50Hz.from_29.69s.lift = 20.40 % > 8 % (by 12.40 points; FL.lift, "
        "seed 0, the last 15 strides of 30 s)",
        "E_est.whole.trot.50Hz.from_29.69s.lift rose 16.40 points over the window from 0.2 s "
        "(> 2: the estimate drifts; FL.lift, seed 0, the last 15 strides of 30 s)"]
    assert running_robot_over_bound(doc(w(0.2, 2.0), w(29.69, 7.5)))[0].endswith(
        "(> 2: the estimate drifts; FL.lift, seed 0, the last 15 strides of 30 s)")
    assert running_robot_over_bound(doc(w(0.2, 3.1), w(15.0, 3.4), w(29.69, 3.1))) == []
    old = doc(w(0.2, 4.0), w(29.69, 20.4))
    for x in old["long_running"][0]["windows"]:
        del x["E_est_max"], x["E_est_channel"]
    assert running_robot_over_bound(old) == []


def test_a_hold_past_a_hard_stop_in_a_whole_robot_experiment_fails_the_verdict():
    """Issue 23: the estimator experiments, the long run and the running robot are judged on
    their holds (a lift pressed on its stop for over 10 ms is no experiment of the estimate,
    and no tracking); the estimator experiments' holds are named as the stroke's."""
    from hamrgen.report.build import limits_met
    hold = {"channel": "FL.lift", "start_s": 0.512, "held_s": 0.016, "ticks_past": 80}
    short = {**hold, "held_s": 0.0096}
    doc = _whole()
    doc["runs"][0]["hard_stop"] = short                                # within 10 ms: passes
    assert checks(synthetic_sil(), doc)["within_bounds"]
    doc["runs"][1]["hard_stop"] = hold
    doc["long_run"] = {"freq_Hz": 30.0, "windows": [], "hard_stop": hold}
    doc["runs"][2]["hard_stop"] = {**hold, "held_s": 0.035, "seed": 1}
    c = checks(synthetic_sil(), doc)
    assert c["over_bounds"] == [
        "hard_stop.whole.estimator.30Hz = 16.0 ms > 10 ms (FL.lift held past its hard stop "
        "from t = 0.512 s)",
        "hard_stop.whole.pronk.10Hz = 35.0 ms > 10 ms (FL.lift held past its hard stop "
        "from t = 0.512 s, seed 1)",
        "hard_stop.whole.long_run.30Hz = 16.0 ms > 10 ms (FL.lift held past its hard stop "
        "from t = 0.512 s)"]
    assert verdict_exit_code(c) == 3
    named = limits_met(c, [{"name": "drive", "value": 0.5}])
    assert len(named) == 3 and sum("limited by the stroke" in x for x in named) == 2
    assert any(x.startswith("hard_stop.whole.pronk.10Hz: no physical limit met") for x in named)


def test_a_robot_that_tips_over_fails_the_verdict_and_its_later_figures_say_so():
    """docs/sil.md, "Tip-over": a judged whole-robot run in which the robot tipped over
    (measured: the paper's law's pronk at 30 Hz rears up over its rear feet at 55.8 s of
    60 s, and its last window's E_est rises 4.5 points) fails with a line that names the
    time and the edge; a later window's E_est line says it comes after the tip-over, and
    the line is grouped with its reference's, not blamed on the drive."""
    from hamrgen.report.build import limits_met
    from hamrgen.whole.validation import running_robot_over_bound, tipped_over_lines
    tip = {"t_s": 55.8104, "edge": "rear", "tilt_deg": 46.9, "limit_deg": 45.96,
           "margin_mm": -0.48, "upright_at_end": False, "hold_s": 0.1064}
    doc = _whole()
    assert tipped_over_lines(doc) == [] and checks(synthetic_sil(), doc)["within_bounds"]
    w = lambda start, est: {"from_s": start, "E_cont_max": 10.0, "E_cont_channel": "RL.lift",  # noqa: E731
                            "E_track_max": 11.0, "E_track_channel": "RL.lift",
                            "E_est_max": est, "E_est_channel": "RL.lift"}
    doc["bounds"]["long_run"] = {"E_est": 8.0, "E_est_leg_tip": 10.0, "drift_pp": 2.0}
    doc["long_running"] = [{"gait": "pronk", "freq_Hz": 30.0, "seed": 0, "seconds": 60.0,
                            "windows": [w(0.2, 3.1), w(30.0, 3.1), w(59.46, 7.6)],
                            "tipped_over": tip}]
    doc["runs"][2]["tipped_over"] = {**tip, "t_s": 0.31, "upright_at_end": True, "seed": 2}
    c = checks(synthetic_sil(), doc)
    assert [x for x in c["over_bounds"] if x.startswith("tipped")] == [
        "tipped.whole.pronk.10Hz = at 0.31 s (seed 2: over its rear edge, tilted 46.9 deg "
        "against the 46.0 deg that takes its centre of mass past its feet)",
        "tipped.whole.pronk.30Hz.long_run = at 55.81 s (seed 0: over its rear edge, tilted "
        "46.9 deg against the 46.0 deg that takes its centre of mass past its feet; still "
        "over at the end)"]
    assert running_robot_over_bound(doc) == [
        "E_est.whole.pronk.30Hz.from_59.46s.lift rose 4.50 points over the window from 0.2 s "
        "(> 2: the estimate drifts; RL.lift, seed 0, the last 15 strides of 60 s, after the "
        "robot tipped over at 55.81 s)"]
    assert verdict_exit_code(c) == 3
    named = limits_met(c, [{"name": "drive", "value": 0.5}])
    assert any(x.startswith("tipped.whole.pronk.10Hz: no physical limit met") for x in named)
    del doc["long_running"][0]["tipped_over"]                       # drift it is, then
    assert running_robot_over_bound(doc)[0].endswith("the last 15 strides of 60 s)")


def test_checks_name_each_failing_metric_with_its_margin():
    ok = checks(synthetic_sil())
    assert ok["within_bounds"] and ok["fixed_minus_float_within_budget"]
    assert failed_metric_lines(ok) == []
    c = checks(failing_sil())
    assert not c["within_bounds"] and not c["fixed_minus_float_within_budget"]
    assert c["over_bounds"] == ["E_cont.contact.pronk.50.lift = 16.30 % > 16 % (by 0.30 points)"]
    assert len(c["over_budget"]) == 1 and "E_est.air.10.swing = -1.25 points" in c["over_budget"][0]
    assert "(by 0.25 points)" in c["over_budget"][0]
    assert failed_metric_lines(c) == c["over_bounds"] + c["over_budget"]
    # at the bound is within it
    sil = synthetic_sil()
    sil["fixed"]["E_est"]["contact"]["30"]["lift"] = BOUNDS["E_est"]["contact"]["lift"]
    assert checks(sil)["within_bounds"]
    # a report.json from before `over_budget` still gives a line
    old = {k: v for k, v in c.items() if k != "over_budget"}
    assert "largest |fixed - float| = 1.25 points" in failed_metric_lines(old)[-1]


@pytest.mark.parametrize("edit, allow, code", [
    ({}, False, 0),
    ({"within_bounds": False}, False, 3),
    ({"within_bounds": False}, True, 0),
    ({"fixed_minus_float_within_budget": False}, False, 3),
    ({"fixed_minus_float_within_budget": False}, True, 0),
    ({"bit_exact": False}, False, 1),
    ({"bit_exact": False, "within_bounds": False}, True, 1),
    ({"dac_in_range": False}, True, 1),
])
def test_verdict_exit_code(edit, allow, code):
    c = {"bit_exact": True, "dac_in_range": True, "within_bounds": True,
         "fixed_minus_float_within_budget": True, **edit}
    assert verdict_exit_code(c, allow) == code


def test_build_help_documents_exit_codes_and_the_flag():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = sub.choices["build"].format_help()
    assert "--allow-out-of-bounds" in text
    for code in ("0 ", "1 ", "2 ", "3 ", "130 "):
        assert f"\n  {code}" in text, code
    args = build_parser().parse_args(["build", "--allow-out-of-bounds"])
    assert args.allow_out_of_bounds
    doc = (REPO / "docs" / "sil.md").read_text()
    assert "--allow-out-of-bounds" in doc and "| 3 |" in doc and "| 130 |" in doc


def _report_doc(sil: dict, limits=None) -> dict:
    robot = SimpleNamespace(name="hamr", loop_hz=2500.0)
    des = SimpleNamespace(robot=robot, tuning={"sources": {}}, options=DesignOptions(
        k_p=1e11, k_d=1e3, process_noise_scale=1e8, innovation_gate_V=30.0, recovery_s=0.0264))
    core = SimpleNamespace(design_hash="0" * 64, refs=[{"key": "trot-10Hz"}])
    ident = {"FL": {"modes": [{"freq_Hz": 87.4, "damping": 0.035}],
                    "sine_fit_percent": {"10": {"q_s": 90.0, "q_l": 88.0}}}}
    return report_document(des, core, ident, sil, {}, {}, limits)


def test_report_md_verdict_lists_failing_metrics_and_physical_limits():
    limits = [{"name": "ADC LSB against the motional signal", "value": 0.061, "unit": "V",
               "against": "0.02 V", "verdict": "too coarse"}, "free text limit"]
    doc = _report_doc(failing_sil(), limits)
    assert doc["limits"] == limits
    json.dumps(doc, allow_nan=False)
    verdict = markdown(doc, [], {"design": "designed"}).split("## Verdict")[1].split("## Estimator")[0]
    assert "**Verdict: failed**" in verdict and "exit 3" in verdict
    assert "  * E_cont.contact.pronk.50.lift = 16.30 % > 16 % (by 0.30 points)" in verdict
    assert "E_est.air.10.swing = -1.25 points" in verdict
    assert "### Physical limits" in verdict
    assert ("* ADC LSB against the motional signal: 0.061 V against 0.02 V: **too coarse**"
            in verdict)
    assert "* free text limit" in verdict

    good = _report_doc(synthetic_sil())
    assert "limits" not in good
    text = markdown(good, [], {})
    assert "**Verdict: passed.**" in text and "Physical limits" not in text


def test_report_md_says_why_the_flash_was_not_measured():
    # the benchmarks stage without arm-none-eabi-gcc: no sizes, one note saying why
    doc = _report_doc(synthetic_sil())
    doc["firmware"].update(flash_bytes=None, ram_bytes=None, flash_tables_bytes=None,
                           flash_code_bytes=None,
                           notes=["arm-none-eabi-gcc not installed: no Cortex-M figures"])
    text = markdown(doc, [], {})
    assert "None B" not in text
    assert ("| flash, total (code + tables) | not measured (arm-none-eabi-gcc not installed: "
            "no Cortex-M figures) |") in text
    assert "| RAM (static) | not measured (" in text


def test_design_limits_come_from_the_design_files_report(tmp_path):
    f = tmp_path / "design.json"
    f.write_text(json.dumps({"report": {"identification": {}, "limits": ["x"]}}))
    assert design_limits(f) == ["x"]
    f.write_text(json.dumps({"report": {"identification": {}}}))
    assert design_limits(f) is None
    assert design_limits(tmp_path / "missing.json") is None


def test_build_result_failed_metrics():
    res = BuildResult(Path("build/x"), {"checks": checks(failing_sil())})
    assert res.failed_metrics[0] == "E_cont.contact.pronk.50.lift = 16.30 % > 16 % (by 0.30 points)"
    assert not res.ok
    assert BuildResult(Path("build/x"), {"checks": checks(synthetic_sil())}).failed_metrics == []


# ---------------------------------------------------------------------------- Ctrl-C


def _interrupt_in_feedforward(args: list[str], delay_s: float) -> tuple[int, str]:
    """Run ``hamrgen ARGS``, send SIGINT ``delay_s`` after its first "reference and
    feed-forward" progress line; (exit status, stderr)."""
    # SIGINT at its default in the child, as under a shell (a test runner may ignore it)
    proc = subprocess.Popen([sys.executable, "-m", "hamrgen", *args], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "reference and feed-forward" in line and delay_s is not None:
            time.sleep(delay_s)
            proc.send_signal(signal.SIGINT)
            delay_s = None
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, "".join(lines)


def test_ctrl_c_during_feedforward_is_an_interrupt_and_leaves_nothing(tmp_path):
    """Two runs side by side: `build` interrupted as the first reference starts (inside
    CasADi's kinematics, which catches the KeyboardInterrupt), `design` 0.8 s later (in
    IPOPT's solve). Both: exit 130, "interrupted", no traceback, nothing written."""
    out_build = tmp_path / "b" / "new"
    out_design = tmp_path / "d" / "D.json"
    out_build.parent.mkdir()
    out_design.parent.mkdir()
    jobs = [(["build", "--out", str(out_build)], 0.0), (["design", "--out", str(out_design)], 0.8)]
    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda job: _interrupt_in_feedforward(*job), jobs))
    for code, err in results:
        assert "reference and feed-forward" in err, err
        assert code == 130, err
        assert "hamrgen: interrupted" in err and "Traceback" not in err, err
        assert "hamrgen: error" not in err and "infeasible" not in err, err
    assert list(out_build.parent.iterdir()) == []      # neither DIR nor .new.build-*
    assert list(out_design.parent.iterdir()) == []     # neither D.json nor its temporary


# ---------------------------------------------------------------------------- defects


def _robot_error(text: str) -> str:
    with pytest.raises(RobotError) as exc:
        parse(text, "r.toml")
    return str(exc.value)


@pytest.mark.parametrize("value, word", [('""', "must not be empty"), ('"  "', "must not be blank")])
def test_empty_description_is_rejected(hamr_text, value, word):
    text = hamr_text.replace(
        'description = "HAMR quadruped (1.43 g, 8 piezo bimorphs), default hamrgen robot"',
        f"description = {value}")
    assert text != hamr_text
    msg = _robot_error(text)
    problems = [ln for ln in msg.splitlines() if "r.toml" in ln]
    assert problems == [f"  r.toml: description: {word}; allowed: a non-empty string"], msg


def test_empty_description_one_line_error_from_the_cli(hamr_text, write_robot):
    path = write_robot(hamr_text.replace(
        'description = "HAMR quadruped (1.43 g, 8 piezo bimorphs), default hamrgen robot"',
        'description = ""'))
    proc = subprocess.run([sys.executable, "-m", "hamrgen", "robot", "show", "--robot", str(path)],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stdout == ""
    problems = [ln for ln in proc.stderr.splitlines() if str(path) in ln]
    assert len(problems) == 1 and "description: must not be empty" in problems[0], proc.stderr


@pytest.mark.parametrize("key, value, blamed, words", [
    ("v_max_V", "240.0", "drive.v_max_V", ["240 V is above bias_V = 225 V", "v_max_V <= bias_V"]),
    ("v_min_V", "-5.0", "drive.v_min_V", ["-5 V is below 0", "0 <= v_min_V"]),
    ("v_min_V", "225.0", "drive.v_min_V", ["not below v_max_V = 225 V", "v_min_V < v_max_V"]),
])
def test_drive_limits_blame_the_key_at_fault(hamr_text, key, value, blamed, words):
    msg = _robot_error(set_key(hamr_text, "drive", key, value))
    problems = [ln for ln in msg.splitlines() if "r.toml" in ln]
    assert len(problems) == 1, msg
    assert problems[0].startswith(f"  r.toml: {blamed}: "), msg
    for w in words:
        assert w in problems[0], (w, msg)


def test_no_permission_message_names_the_folder(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    real = atomic.os.access
    monkeypatch.setattr(atomic.os, "access", lambda p, mode: Path(p) != ro and real(p, mode))
    with pytest.raises(UserError) as exc:          # an existing folder
        atomic.check_folder(ro)
    assert str(exc.value) == f"{ro}: no permission to write in this folder"
    with pytest.raises(UserError) as exc:          # a folder to create inside it
        atomic.check_folder(ro / "a" / "b")
    assert str(exc.value) == f"{ro / 'a' / 'b'}: no permission to create this folder in {ro}"
    with pytest.raises(UserError) as exc:          # replaced beside its siblings
        (ro / "c").mkdir()
        atomic.check_folder(ro / "c")
    assert str(exc.value) == f"{ro / 'c'}: no permission to replace this folder in {ro}"
    for e in (exc,):
        assert "/x" not in str(e.value)
    atomic.check_folder(tmp_path / "ok" / "new")   # writable: no error
    (tmp_path / "f").write_text("")
    with pytest.raises(UserError, match="is a file, not a folder"):
        atomic.check_folder(tmp_path / "f" / "sub")


def test_both_kinds_of_modes_are_labelled():
    ident = {"FL": {"modes": [{"freq_Hz": 87.4, "damping": 0.035}],
                    "validation_fit_percent": {"q_s": 93.0},
                    "sine_fit_percent": {"10": {"q_s": 90.0, "q_l": 88.0}}}}
    label = "modes of the identified V-input model (actuator voltage as input)"
    assert label in "\n".join(identification_lines(ident))
    assert label in format_tables(ident, {})
    comments = derived_comments(load())
    text = comments["legs.FL"][0]
    assert "modes of the plant linearised at u_0 with the drive circuit (DAC command as input)" in text


def test_a_failed_verdict_names_the_limit_it_met():
    from hamrgen.report.build import limits_met

    sensing = {"name": "sensing signal / noise per tick (10 Hz, FL.swing)", "value": 2.9,
               "text": "the motional signal is 2.4 V per tick against 0.8 V"}
    drive = {"name": "drive used by the feed-forward (pronk-50Hz, RL.lift)", "value": 1.0,
             "text": "the feed-forward drives RL.lift to 100 %", "headroom_V": 112.5,
             "per_reference": {"pronk-50Hz": {"use": 1.0, "channel": "RL.lift"},
                               "trot-20Hz": {"use": 0.6, "channel": "FL.swing"}}}
    c = {"over_bounds": ["E_est.air.10.swing = 13.60 % > 10 % (by 3.60 points)",
                         "E_cont.contact.pronk.50.lift = 16.7 % > 16 % (by 0.70 points)",
                         "E_cont.air.trot.20.swing = 15.2 % > 15 % (by 0.20 points)"]}
    got = limits_met(c, [sensing, drive])
    assert any("E_est" in x and "sensing" in x and "2.4 V" in x for x in got)
    # each E_cont failure is blamed on its own reference's drive use
    assert ("E_cont.contact.pronk.50.lift: limited by the drive, the feed-forward of pronk-50Hz "
            "drives RL.lift to 100 % of the 112.5 V range about u_0") in got
    assert any(x.startswith("E_cont.air.trot.20.swing: no physical limit met") and "60 %" in x
               for x in got)
    assert limits_met({"over_bounds": []}, [sensing, drive]) == []


# ---- verdict defects found on issue 23 ----

def test_a_drive_share_just_below_one_is_not_printed_as_one():
    from hamrgen.report.build import _limit_line
    line = _limit_line({"name": "drive used by the feed-forward (pronk-50Hz, RL.lift)",
                        "value": 0.99999, "unit": "of the range about u_0"})
    assert ": 0.99999 of the range" in line
    assert ": 1 of the range" in _limit_line({"name": "drive", "value": 1.0,
                                              "unit": "of the range"})


def test_a_failing_swing_metric_is_judged_on_the_swing_drive_not_the_lift():
    """The reference's most-driven channel is a lift at the rail; the failing metric is a
    swing's, whose drive is at half the range: no physical limit, a design shortfall."""
    from hamrgen.report.build import limits_met
    lim = [{"name": "drive used by the feed-forward (trot-30Hz, RL.lift)", "value": 1.0,
            "headroom_V": 112.5, "per_reference": {"trot-30Hz": {
                "use": 1.0, "channel": "RL.lift",
                "by_actuator": {"swing": {"use": 0.5, "channel": "FL.swing"},
                                "lift": {"use": 1.0, "channel": "RL.lift"}}}}}]
    swing, lift = limits_met({"over_bounds": [
        "E_cont.contact.trot.30.swing = 17.00 % > 16 % (by 1.00 points)",
        "E_cont.contact.trot.30.lift = 17.00 % > 16 % (by 1.00 points)"]}, lim)
    assert "no physical limit met" in swing and "50 %" in swing
    assert "limited by the drive" in lift and "RL.lift" in lift


def test_a_sensing_limit_on_E_est_is_claimed_only_where_the_optimal_filter_exceeds_the_bound():
    """The optimal filter's own steady-state error at the identified noise (its DARE) is
    what the sensing allows: an E_est over a bound that floor is below is the design's."""
    from hamrgen.report.build import limits_met
    sensing = {"name": "sensing signal / noise per tick (10 Hz, RL.swing)", "value": 2.0,
               "text": "signal / noise 2.0"}
    failed = {"over_bounds": ["E_est.air.10.swing = 13.20 % > 10 % (by 3.20 points)"]}
    for floor_pct, words in ((0.4, "a shortfall of the design"), (12.0, "limited by the sensing")):
        floor = {"name": "estimation floor (RL.swing)", "value": floor_pct,
                 "text": f"the optimal filter's ... is {floor_pct} %"}
        (line,) = limits_met(failed, [sensing, floor])
        assert words in line, line
    (line,) = limits_met(failed, [sensing])   # an older report without the floor
    assert "limited by the sensing" in line


def test_the_default_designs_estimation_floor_is_far_below_the_bound():
    from hamrgen.design.pipeline import estimation_floor
    from hamrgen.checks.fuzz import load_design
    floor = estimation_floor(load_design())
    assert 0.05 < floor["value"] < 2.0 and "DARE" in floor["text"]


def test_fixed_minus_float_is_judged_on_the_same_input_and_against_its_own_spread():
    """Issue 23's robot (11-bit ADC, 300 V bias) failed the budget with -1.32 points on one
    closed-loop metric while the two estimates agreed to 0.001 % on the same input: the
    closed-loop difference is now judged against the larger of the budget and 3 standard
    errors over the realisations, the arithmetic on the same input against the budget."""
    from hamrgen.report.build import checks

    def sil(closed: float, same: float, spread: float) -> dict:
        tree = lambda v: {"E_est": {"air": {"10": {"swing": 0.0, "lift": 0.0}}},  # noqa: E731
                          "E_cont": {"contact": {"trot": {"10": {"swing": 0.0, "lift": v}}}}}
        fixed = {"E_est": {"air": {"10": {"swing": 1.0, "lift": 1.0}}},
                 "E_cont": {"contact": {"trot": {"10": {"swing": 1.0, "lift": 1.0}}}}}
        return {"fixed": fixed, "fixed_minus_float": tree(closed),
                "fixed_minus_float_same_input": tree(same),
                "fixed_minus_float_spread_pp": tree(spread), "bit_exact": True,
                "dac_in_range": True}
    assert checks(sil(-1.32, 0.001, 2.0))["fixed_minus_float_within_budget"]
    c = checks(sil(-1.32, 0.001, 0.5))
    assert not c["fixed_minus_float_within_budget"] and "E_cont.contact.trot.10.lift" in c["over_budget"][0]
    c = checks(sil(0.2, 1.5, 2.0))
    assert not c["fixed_minus_float_within_budget"] and "same input" in c["over_budget"][0]


def test_the_report_shows_where_the_search_and_the_validation_disagree():
    """Issue 23: the search scores its candidates on fewer realisations than the
    validation; report.md puts both worst metrics side by side and says when they
    disagree on the bounds."""
    from hamrgen.report.build import search_vs_validation
    sil = synthetic_sil(cont=8.0)
    doc = {"E_est": sil["fixed"]["E_est"], "E_cont": sil["fixed"]["E_cont"], "sil": {"replicas": 8},
           "tuning": {"chosen_objective": 0.95, "chosen_worst": "E_cont.contact.pronk.50.lift = 15.2 %"}}
    line, = [x for x in search_vs_validation(doc) if x]
    assert "0.950" in line and "8 realisations" in line and "disagree" not in line
    doc["E_cont"]["contact"]["pronk"]["30"]["swing"] = 16.4        # over its 16 % bound
    line, = [x for x in search_vs_validation(doc) if x]
    assert "E_cont.contact.pronk.30.swing = 16.40 %" in line and "they disagree on the bounds" in line
    assert search_vs_validation({"tuning": {}}) == []


def test_a_hold_past_a_stop_names_the_opt_in_that_pushes_it_back():
    """The verdict's limits: a reference that held a lift past its hard stop, built without
    the stop guard, names ``--stop-guard lift`` on that reference alone (a swing: ``both``);
    one built with it, or one without a hold, does not."""
    from hamrgen.report.build import limits_met
    c = {"over_bounds": [
        "E_cont.whole.pronk.10Hz.lift = 26.15 % > 16 % (by 10.15 points; RL.lift, seed 2, the worst of 3)",
        "hard_stop.whole.pronk.10Hz = 14.0 ms > 10 ms (FR.lift held past its hard stop from t = 1.079 s, seed 2)",
        "E_cont.whole.pronk.20Hz.lift = 20.31 % > 16 % (by 4.31 points; RL.lift, seed 0, the worst of 3)"]}
    off = limits_met(c, [], "off")
    assert len(off) == 2
    assert "--stop-guard lift --stop-guard-refs pronk-10Hz" in off[0]
    assert off[0].startswith("E_cont.whole.pronk.10Hz.lift, hard_stop.")
    assert "--stop-guard" not in off[1]
    assert not any("--stop-guard" in x for x in limits_met(c, [], "lift") + limits_met(c, []))
    # the guard on other references: this one's hold still names it
    (held, _) = limits_met(c, [], "lift", ["pronk-20Hz"])
    assert "--stop-guard-refs pronk-20Hz,pronk-10Hz" in held
    assert not any("--stop-guard" in x for x in limits_met(c, [], "lift", ["pronk-10Hz"]))
    # a design that guards both actuators of another reference keeps "both"
    (held, _) = limits_met(c, [], "both", ["pronk-20Hz"])
    assert "--stop-guard both --stop-guard-refs pronk-20Hz,pronk-10Hz" in held
    assert "without touching the others" in held
    # the default (auto) says why its runs left the reference to the law
    from hamrgen.report.build import choice_line
    choice = {"seeds": [0, 1, 2], "limit_ms": 10.0, "references": [], "trials": {
        "pronk-10Hz": {"law_hold_ms": 3.6, "law_channel": "RR.lift", "law_E_track": 20.8},
        "pronk-20Hz": {"law_failed": "the chassis went below the floor"}}}
    (held, _) = limits_met(c, [], "off", None, choice)
    assert ("the default's choice (auto, seeds 0, 1, 2) left it to the law: its runs held a lift "
            "3.6 ms at most, within 10 ms") in held, held
    assert "pronk-10Hz held 3.6 ms, E_track 20.8 %; pronk-20Hz failed (the chassis" in choice_line(choice)
    choice["trials"]["pronk-10Hz"].update(guard_hold_ms=12.0, guard_any_hold_ms=12.0,
                                          guard_E_track=22.0, guarded=False)
    (held, _) = limits_met(c, [], "off", None, choice)
    assert "guarded, its runs held a stop 12 ms with E_track 22 % (the law: a lift 3.6 ms, 20.8 %)" in held
    c2 = {"over_bounds": [x.replace("10Hz", "20Hz") for x in c["over_bounds"][:2]]}
    (held, ) = limits_met(c2, [], "off", None, choice)
    assert "left it to the law: a run under the law went unstable (the chassis" in held
    assert "-> guarded held 12 ms, E_track 22 % (not kept)" in choice_line(choice)
    assert "Guarded: none." in choice_line(choice)
    # a swing held past its stop: "lift" does not guard it, "both" does
    swing = {"over_bounds": [
        "hard_stop.whole.trot.30Hz = 12.0 ms > 10 ms (FR.swing held past its hard stop from t = 0.5 s, seed 0)"]}
    (line,) = limits_met(swing, [], "off")
    assert "--stop-guard both" in line and "--stop-guard lift" not in line
