"""`hamrgen run`: the generated firmware in charge of the whole robot (issue 13, item 4)."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import hamrgen.api
from conftest import set_key
from hamrgen.codegen.firmware import LIBRARY, generate
from hamrgen.robot.load import embedded_text, load
from hamrgen.checks.fuzz import TEST_DESIGN, load_design
from hamrgen.whole.locomotion import kinematic_step_length_m, locomotion
import hamrgen.sil.twin_check as twin_check_mod
from hamrgen.sil.snapshot import CoreState
from hamrgen.whole.run import (RunError, RunSpec, build_folder_firmware, hard_stop_hold,
                                    matched_sinusoids, run, twin_check)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def des():
    return load_design(TEST_DESIGN)


@pytest.fixture(scope="module")
def trot(des, tmp_path_factory):
    """A short closed-loop trot at 30 Hz (settle, then 2 strides)."""
    return run(des, RunSpec("trot", 30.0, seconds=0.27),
               cache=tmp_path_factory.mktemp("fw"))


def test_closed_loop_trot_moves_forward_bit_exact(trot):
    m = trot.metrics
    assert m["bit_exact"] and m["mismatched_ticks"] == 0 and m["dac_in_range"]
    assert m["ticks"] == 675
    loc = m["locomotion"]
    assert loc["v_mm_per_s"] > 20.0                 # forward, along the initial heading
    assert 0.0 < loc["sigma"] <= 1.0
    assert loc["strides"] == 2 and len(loc["stride_speeds_mm_per_s"]) == 2
    assert m["E_est_leg_tip_max"] < 15.0
    assert "E_cont" in m and set(m["E_cont"]) == {f"{l}.{a}" for l in ("FL", "FR", "RL", "RR")
                                                   for a in ("swing", "lift")}
    # the paper's statistic: the mean over the four transmissions, per actuator kind
    for kind in ("swing", "lift"):
        vals = [v for k, v in m["E_cont"].items() if k.endswith(kind)]
        assert m["E_cont_by_actuator"][kind] == pytest.approx(np.mean(vals), abs=0.01)
        assert m["E_cont_by_actuator"][kind] <= m["E_cont_max"]
    t = trot.trajectory
    assert t["qpos"].shape[0] == t["q_m"].shape[0] == 675
    # the firmware's own reference: the design holds trot-30Hz, so no extra core was made
    assert m["firmware"]["own_reference"] is False


def test_open_loop_sinusoids_match_the_closed_loop_rms(trot):
    t = trot.trajectory
    n = 500
    volts, rec = matched_sinusoids(t, "trot", 30.0, "decoupled", n, 4e-4, 100.0, 112.5 / 2048)
    a, b = t["window"]
    u = t["dac_counts"][a:b] * (112.5 / 2048) - 100.0
    rms = np.sqrt(np.mean(u ** 2, axis=0))
    # per actuator kind, the sinusoid's RMS (amplitude / sqrt 2) is the closed loop's mean
    assert np.allclose(np.asarray(rec["amplitude_V"])[0::2] / math.sqrt(2), rms[0::2].mean(), atol=2e-3)
    assert np.allclose(np.asarray(rec["amplitude_V"])[1::2] / math.sqrt(2), rms[1::2].mean(), atol=2e-3)
    # trot: FL and RR in phase, FR and RL half a stride later
    assert np.allclose(volts[:, 0], volts[:, 6]) and np.allclose(volts[:, 2], volts[:, 4])
    assert not np.allclose(volts[:, 0], volts[:, 2])
    _, coupled = matched_sinusoids(t, "trot", 30.0, "coupled", n, 4e-4, 100.0, 112.5 / 2048)
    assert len(set(coupled["amplitude_V"])) == 1


def test_matched_sinusoids_keep_each_legs_phase_and_take_a_given_lift_phase(des, monkeypatch):
    """A synthetic closed-loop drive of a four-beat gait (leg offsets 0, 1/4, 1/2, 3/4: trot's
    0 / 0.5 cannot tell the offset's sign): every matched sinusoid keeps its channel's
    fundamental phase; a given lift phase replaces the drive's."""
    from hamrgen.design import references
    monkeypatch.setitem(references.PHASE_OFFSETS, "walk4", (0.0, 0.25, 0.5, 0.75))
    f, dt, u0, lsb = 20.0, 4e-4, 112.5, 225.0 / 4095
    n = 1501
    t = np.arange(n) * dt
    off = np.repeat([0.0, 0.25, 0.5, 0.75], 2)
    # leg i at stride phase f t + offset_i (the reference tables' and the sequencer's sense)
    ph = 0.3 + 2 * np.pi * off + np.where(np.arange(8) % 2 == 1, math.radians(-70.0), 0.0)
    amp = np.where(np.arange(8) % 2 == 0, 55.0, 38.0)
    drive = u0 + amp * np.cos(2 * np.pi * f * t[:, None] + ph)
    closed = {"t_s": t, "dac_counts": np.floor(drive / lsb + 0.5).astype(np.int32),
              "window": np.array([125, 1376])}       # 10 whole strides
    volts, rec = matched_sinusoids(closed, "walk4", f, "decoupled", n, dt, u0, lsb)

    def phases(v):
        return np.angle(np.exp(-2j * np.pi * f * t[125:1375]) @ (v[125:1375] - u0))

    err = np.degrees(np.angle(np.exp(1j * (phases(volts) - ph))))
    assert np.all(np.abs(err) < 0.5), err
    assert np.allclose(rec["amplitude_V"], amp, atol=0.05)
    assert rec["lift_phase_vs_swing_deg"] == pytest.approx(-70.0, abs=0.5)
    volts, rec = matched_sinusoids(closed, "walk4", f, "coupled", n, dt, u0, lsb,
                                   lift_phase_deg=-150.0)
    d = np.degrees(np.angle(np.exp(1j * (phases(volts)[1::2] - phases(volts)[0::2]))))
    assert np.allclose(d, -150.0, atol=0.5) and rec["lift_phase_from"] == "given"
    with pytest.raises(RunError, match="only an open-loop"):
        run(des, RunSpec("trot", 30.0), lift_phase_deg=-90.0)


def test_locomotion_metrics_of_a_known_motion():
    """A body moving at 100 mm/s whose feet each slip back 0.5 mm per stride."""
    robot = load()
    L = kinematic_step_length_m(robot)
    assert 4.5e-3 < L < 5.5e-3                 # HAMR's kinematic step length (paper: 4.7 mm)
    f, dt, n = 20.0, 4e-4, 2500
    t = np.arange(n) * dt
    pos = np.zeros((n, 3))
    pos[:, 0] = 0.1 * t
    quat = np.tile([1.0, 0, 0, 0], (n, 1))
    feet_v = np.zeros((n, 4, 3))
    stride = int(round(1 / f / dt))
    feet_v[:, :, 0] = np.where((np.arange(n) % stride) < stride // 2, 0.4, -0.5e-3 * f * 2)[:, None]
    i_m = np.full((n, 8), 1e-6)
    vm = np.full((n, 8), 100.0)
    loc = locomotion(t, pos, quat, feet_v, i_m, vm, "trot", f, L, 1.5e-3, 0.045, (0, n))
    assert loc.v_mm_per_s == pytest.approx(100.0, rel=1e-3)
    assert loc.nu == pytest.approx(0.1 / (L * 2 * f), rel=1e-3)
    assert loc.sigma == pytest.approx(1 - 0.5e-3 / L, rel=1e-2)
    assert loc.power_W == pytest.approx(8e-4)
    assert loc.epsilon == pytest.approx(1.5e-3 * 9.81 * 0.1 / 8e-4, rel=1e-3)
    assert loc.stride_speed_cv < 1e-6 and loc.heading_drift_deg_per_s == pytest.approx(0.0, abs=1e-9)


def test_hard_stop_holds_are_measured():
    """The record of a run with --allow-hard-stop: the longest hold, its channel and start
    (the loop itself stops a run at a hold over 10 ms: tests/test_whole_lockstep.py and the
    CLI test below)."""
    q = np.zeros((100, 8))
    q[40:70, 3] = 2.1e-4          # FR.lift past a 200 um stop for 30 ticks = 12 ms
    h = hard_stop_hold(q, np.full(8, 2e-4), 4e-4)
    assert h == {"channel": 3, "start_s": pytest.approx(0.016), "held_s": pytest.approx(0.012),
                 "ticks_past": 30}
    q[60:70, 3] = 0.0             # 8 ms: a touch, not a jam
    q[80:85, 6] = -2.5e-4
    h = hard_stop_hold(q, np.full(8, 2e-4), 4e-4)
    assert h == {"channel": 3, "start_s": pytest.approx(0.016), "held_s": pytest.approx(0.008),
                 "ticks_past": 25}
    assert hard_stop_hold(np.zeros((10, 8)), np.full(8, 2e-4), 4e-4) is None


@pytest.mark.parametrize("kw, match", [
    (dict(gait="walk", freq_Hz=30.0), "--gait walk"),
    (dict(gait="trot", freq_Hz=0.0), "--freq 0"),
    (dict(gait="trot", freq_Hz=30.0, s3=40.0), "--s3 is the pronk"),
    (dict(gait="pronk", freq_Hz=30.0, s2=10.0), "--s2 is the trot"),
    (dict(gait="trot", freq_Hz=30.0, seconds=0.05), "too short"),
    # 5 strides of ticks counted from t = 0 end one tick short of the fifth stride's end
    (dict(gait="pronk", freq_Hz=20.0, seconds=0.25), r"too short.*at least 0\.2504 s"),
    (dict(gait="sine", freq_Hz=30.0, open_loop="coupled"), "open loop already"),
])
def test_bad_specs_are_named(kw, match):
    with pytest.raises(RunError, match=match):
        RunSpec(**kw).check(2500.0)


def run_cli(*args, cwd=None):
    # elsewhere than the checkout, this checkout's package still (not an installed copy)
    env = None if cwd is None else {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True, text=True,
                          cwd=cwd, env=env)


def test_cli_bad_input_is_one_line_and_writes_nothing(tmp_path, write_robot, hamr_text):
    des = tmp_path / "d.json"
    out = tmp_path / "r.npz"
    p = run_cli("run", "--gait", "trot", "--freq", "30", "--out", str(tmp_path / "r.txt"))
    assert p.returncode == 2 and "must end in .npz" in p.stderr and "Traceback" not in p.stderr
    p = run_cli("run", "--gait", "pronk", "--freq", "30", "--s2", "10", "--s3", "20", "--out", str(out))
    assert p.returncode == 2 and "not allowed with argument" in p.stderr
    # a robot without [body]: one line naming the table
    text = hamr_text.split("[body]")[0] + "[arena]" + hamr_text.split("[arena]")[1]
    robot = write_robot(text)
    p = run_cli("run", "--robot", str(robot), "--design", str(des), "--gait", "trot", "--freq", "30",
                "--out", str(out))
    assert p.returncode == 2 and "[body]" in p.stderr and "Traceback" not in p.stderr
    # a spec too short to measure, with no design to reuse: refused before designing one
    p = run_cli("run", "--gait", "pronk", "--freq", "20", "--seconds", "0.25", "--out", str(out),
                cwd=tmp_path)
    assert p.returncode == 2 and "too short" in p.stderr and "Traceback" not in p.stderr
    assert "designing" not in p.stderr
    assert not out.exists() and not list(tmp_path.glob("r.*"))


def test_cli_run_writes_the_four_files(tmp_path):
    """With a generated firmware/ beside the design file (a `hamrgen build` folder), the
    run uses that folder's firmware, compiling its missing host library there."""
    design = tmp_path / "design.json"
    import gzip
    design.write_bytes(gzip.decompress(TEST_DESIGN.read_bytes()))
    generate(load_design(design), tmp_path / "firmware")
    out = tmp_path / "trot.npz"
    p = run_cli("run", "--design", str(design), "--gait", "trot", "--freq", "30", "--seconds", "0.24",
                "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    doc = json.loads(out.with_suffix(".json").read_text())
    assert doc["bit_exact"] and doc["locomotion"]["v_mm_per_s"] > 0
    assert doc["firmware"]["path"] == str(tmp_path / "firmware")
    assert (tmp_path / "firmware" / LIBRARY).is_file()
    assert out.with_suffix(".png").stat().st_size > 10_000
    z = np.load(out)
    assert str(z["format"]) == "hamrgen-whole-robot-run/1" and z["body_pos_m"].shape == (600, 3)
    assert out.with_suffix(".gif").exists() or doc["video_note"]


def test_the_variant_robot_runs_with_the_default_design(des, tmp_path):
    """tests/data/hamr_variant.toml as the plant: a robot the design was not made for."""
    variant = load(str(REPO / "tests" / "data" / "hamr_variant.toml"))
    r = run(des, RunSpec("trot", 30.0, seconds=0.24), robot=variant, cache=tmp_path)
    m = r.metrics
    assert m["robot"] == variant.name != m["design_robot"]
    assert m["bit_exact"] and m["dac_in_range"]
    assert np.isfinite(m["locomotion"]["v_mm_per_s"]) and m["E_est_leg_tip_max"] < 50


def test_open_loop_baseline_runs_matched_to_the_closed_loop(des, trot, tmp_path):
    r = run(des, RunSpec("trot", 30.0, open_loop="coupled", seconds=0.27), closed=trot.trajectory,
            cache=tmp_path)
    m = r.metrics
    assert m["mode"] == "open-loop coupled" and m["bit_exact"] and "E_cont" not in m
    a, b = r.trajectory["window"]
    u = r.trajectory["dac_counts"][a:b].astype(float)
    amp = np.asarray(m["matched"]["amplitude_V"])
    # the drive is the matched sinusoid (to a DAC count), not the firmware's output
    assert not np.array_equal(r.trajectory["dac_counts"], r.trajectory["fw_dac_counts"])
    assert np.allclose(np.ptp(u, axis=0), np.ptp(u, axis=0).mean(), rtol=0.05)
    assert len(set(amp.round(6))) == 1


def test_a_hard_stop_hold_stops_the_cli_run_and_writes_nothing(tmp_path, hamr_text, write_robot):
    """Pronk at 10 Hz on a robot whose lifts stop at 150 um (the default's 200 um less a
    quarter) lands them on their hard stops for > 10 ms: the run stops naming time and
    channel, exit 2."""
    design = tmp_path / "design.json"
    import gzip
    design.write_bytes(gzip.decompress(TEST_DESIGN.read_bytes()))
    text = hamr_text
    for leg in ("FL", "FR", "RL", "RR"):
        text = set_key(text, f"legs.{leg}.lift", "hard_stop_m", "1.5e-4")
    robot = write_robot(text)
    out = tmp_path / "p.npz"
    p = run_cli("run", "--robot", str(robot), "--design", str(design), "--gait", "pronk",
                "--freq", "10", "--seconds", "0.5", "--no-video", "--out", str(out), "--quiet")
    assert p.returncode == 2, p.stderr
    assert "hard stop" in p.stderr and "t = 0." in p.stderr and "--allow-hard-stop" in p.stderr
    assert "Traceback" not in p.stderr and not list(tmp_path.glob("p.*"))


def test_the_twin_check_names_a_corrupted_tick(des, trot, tmp_path):
    """The batched twin check of whole-robot runs can fail: one DAC count changed in one
    of two streams of different lengths is found, at its tick, and only there."""
    r = run(des, RunSpec("trot", 30.0, seconds=0.24), cache=tmp_path, check_twin=False)
    core, stream = r.stream
    fw = stream[2].copy()
    fw[123, 5] ^= 1
    short = (stream[0][:300], stream[1][:300], stream[2][:300], stream[3][:300], stream[4])
    checked = twin_check(core, [(stream[0], stream[1], fw, stream[3], stream[4]), short])
    assert checked[0][0] == 1 and checked[0][1].startswith("tick 123:")
    assert checked[1] == (0, None)


def test_the_segmented_twin_check_is_the_continuous_one(des, tmp_path, monkeypatch):
    """A stream checked in segments, each twin started from the compiled core's state, finds
    what the continuous check finds: nothing on the run, a changed DAC count at its tick,
    and a state the twin does not reach (one residual bit of the C's image at a segment's
    start) at the end of the segment before it."""
    r = run(des, RunSpec("trot", 30.0, seconds=0.24), cache=tmp_path, check_twin=False)
    core, stream = r.stream
    lib = next(tmp_path.rglob(LIBRARY))
    assert len(stream[0]) > 4 * 128
    assert twin_check(core, [stream], lib, segment_ticks=128) == [(0, None)]
    fw = stream[2].copy()
    fw[300, 2] ^= 1
    bad = twin_check(core, [(stream[0], stream[1], fw, stream[3], stream[4])], lib, segment_ticks=128)
    assert bad[0][0] == 1 and bad[0][1].startswith("tick 300:")
    real = twin_check_mod._c_images

    def corrupted(host, streams, at):
        out = real(host, streams, at)
        cs = CoreState(core, host, lib.parent / f"{host.prefix}_ctrl.h")
        field, idx = cs.r_at[0]
        off = getattr(cs.layout.tx, field).offset + 8 * idx
        out[at.index((0, 256)), off] ^= 1          # transmission 0's first residual, before tick 256
        return out

    monkeypatch.setattr(twin_check_mod, "_c_images", corrupted)
    bad = twin_check(core, [stream], lib, segment_ticks=128)
    assert bad[0][0] >= 1 and bad[0][1].startswith("tick 255: the twin's state after it differs"), bad
    assert "R" in bad[0][1]


def test_the_build_folders_firmware_is_taken_only_as_generated(des, tmp_path):
    """build/<robot>/firmware/ beside the design file serves the run when its manifest says
    this generator made it from this design and its files are unchanged; any mismatch
    (another design's hash, another generator, an edited or a missing file) is not taken,
    and the run falls back to the cache."""
    design = tmp_path / "design.json"
    design.write_text("{}")              # only its folder matters here
    folder = tmp_path / "firmware"
    generate(des, folder)
    got = build_folder_firmware(design, des)
    assert got is not None and got[1] == folder / LIBRARY and got[1].is_file()
    assert got[0].design_hash == json.loads((folder / "core.json").read_text())["design_sha256"]
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]   # nothing left aside
    built_ns = got[1].stat().st_mtime_ns
    assert build_folder_firmware(design, des) is not None
    assert got[1].stat().st_mtime_ns == built_ns                        # not rebuilt

    manifest = (folder / "core.json").read_text()
    tables = (folder / "hamr_tables.c").read_bytes()

    def edit_manifest(key: str, value: str) -> None:
        doc = json.loads(manifest)
        doc[key] = value
        (folder / "core.json").write_text(json.dumps(doc))

    mutations = {
        "design hash": lambda: edit_manifest("design_sha256", "0" * 64),
        "generator": lambda: edit_manifest("generator", "hamrgen 0.0.1"),
        "sources hash": lambda: edit_manifest("sources_sha256", "0" * 64),
        "edited file": lambda: (folder / "hamr_tables.c").write_bytes(tables + b"\n"),
        "missing file": lambda: (folder / "hamr_tables.c").unlink(),
    }
    for what, mutate in mutations.items():
        mutate()
        assert build_folder_firmware(design, des) is None, what
        (folder / "core.json").write_text(manifest)
        (folder / "hamr_tables.c").write_bytes(tables)
    assert build_folder_firmware(design, des) is not None               # restored: taken again
    # the Python API takes the folder the same way
    r = hamrgen.api.run(des, RunSpec("trot", 30.0, seconds=0.24), design_file=str(design))
    assert r.metrics["bit_exact"] and Path(r.metrics["firmware"]["path"]) == folder

    edit_manifest("design_sha256", "0" * 64)
    r = run(des, RunSpec("trot", 30.0, seconds=0.24), cache=tmp_path / "cache", design_file=design)
    assert r.metrics["bit_exact"]
    assert Path(r.metrics["firmware"]["path"]).parent == tmp_path / "cache"


def test_whole_validation_judges_the_worst_of_its_seeds(des):
    """The build's whole-robot stage runs each controller reference on every seed of
    CONTROLLER_SEEDS and reports the worst E_cont (with the median), the ticks and the
    twin check of all of them."""
    from hamrgen.whole.run import firmware
    from hamrgen.whole.validation import CONTROLLER_SEEDS, validate_whole
    core, lib = firmware(des)
    v = validate_whole(des, core, lib, freqs_Hz=(30.0,), gaits=("trot",), long_run_s=1.0)
    est, ctl = v.runs
    assert est["mode"] == "estimator" and "seeds" not in est
    seeds = ctl["seeds"]
    assert [s["seed"] for s in seeds] == list(CONTROLLER_SEEDS)
    e = [s["E_cont_max"] for s in seeds]
    assert len(set(e)) > 1                         # the seeds are different runs
    assert ctl["E_cont_max"] == max(e) and ctl["E_cont_median"] == sorted(e)[1]
    assert ctl["E_cont_by_actuator"]["lift"] == max(s["E_cont_by_actuator"]["lift"] for s in seeds)
    assert ctl["ticks"] == len(CONTROLLER_SEEDS) * est["ticks"]   # the same length each
    assert v.bit_exact and v.document()["E_cont_max"] == max(e)
    # the long run: the windows that fit (15 strides from 0.2 s, and from the end; mid-run
    # would not fit), its ticks twin-checked and counted
    lr = v.document()["long_run"]
    assert lr["freq_Hz"] == 30.0 and lr["bit_exact"]
    assert [w["from_s"] for w in lr["windows"]] == [0.2, 0.49]
    assert 0 < lr["windows"][0]["E_est_leg_tip_max"] < 100
    # the ground range: trot 30 Hz, seed 0, on both ends of the floor's range, twin-checked
    # and counted with the rest, judged (issue 23) with each end's worst channel; the nominal
    # column is the controller run's seed 0
    g = v.document()["ground_range"]
    (row,) = g["rows"]
    assert (row["gait"], row["freq_Hz"], g["seed"], g["judged"]) == ("trot", 30.0, 0, True)
    assert all(row[end]["E_cont_channel"].endswith((".swing", ".lift")) for end in ("low", "high"))
    assert row["nominal"]["E_cont_max"] == seeds[0]["E_cont_max"]
    assert row["nominal"]["v_mm_per_s"] == round(seeds[0]["v_mm_per_s"], 1)
    assert all(row[end]["bit_exact"] and row[end]["E_cont_max"] != row["nominal"]["E_cont_max"]
               for end in ("low", "high"))
    assert [r["ground"] for r in v.ground_runs] == ["hamr-ground-low", "hamr-ground-high"]
    # the running robot over the long run (issue 23): its windows, each with its worst
    # channel, twin-checked and counted
    (lrr,) = v.document()["long_running"]
    assert (lrr["gait"], lrr["freq_Hz"], lrr["bit_exact"]) == ("trot", 30.0, True)
    assert [w["from_s"] for w in lrr["windows"]] == [0.2, 0.49]
    assert all(w["E_cont_channel"].split(".")[1] in ("swing", "lift") and 0 < w["E_track_max"] < 100
               and 0 < w["E_est_max"] < 100 for w in lrr["windows"])
    assert (v.document()["ticks"] == sum(r["ticks"] for r in v.runs) + lr["ticks"] + lrr["ticks"]
            + sum(r["ticks"] for r in v.ground_runs) == 6 * est["ticks"] + 2 * 2500)
    # report.md: the long run's table, and its last window beside the verdict
    from hamrgen.report.whole import whole_lines, whole_verdict_lines
    md = "\n".join(whole_lines(v.document()))
    assert "Long run (part of the verdict: over the last window actuator E_est <= 8 %" in md and "| from | 0.2 s | 0.49 s |" in md
    assert "E_cont mean swing / lift" in md and "### Ground range" in md
    (verdict,) = whole_verdict_lines(v.document())
    assert "the long run's E_est from 0.49 s: actuator" in verdict and "leg tip" in verdict


def test_the_stages_runs_on_two_threads_are_the_runs_one_after_the_other(des):
    """The whole-robot stage spreads its runs over threads (their native loops release the
    GIL): every run has its own plant, core instance and seed, so the results are the
    sequential ones, in order; a failing item is raised."""
    from hamrgen.whole.run import firmware
    from hamrgen.whole.validation import parallel_map
    fw = firmware(des)
    specs = [RunSpec("trot", 30.0, seconds=0.3, seed=s) for s in (0, 1)] + [
        RunSpec("pronk", 20.0, seconds=0.3, seed=0)]
    one = lambda sp: run(des, sp, fw=fw, allow_hard_stop=True, check_twin=False)  # noqa: E731
    seen = []
    par = parallel_map(one, specs, 2, lambda k, x, r: seen.append((k, r.spec == x)))
    seq = [one(sp) for sp in specs]
    assert seen == [(1, True), (2, True), (3, True)]
    for a, b in zip(par, seq):
        assert a.spec == b.spec
        for name in ("q_m", "q_hat_m", "fw_dac_counts", "body_pos_m"):
            np.testing.assert_array_equal(a.trajectory[name], b.trajectory[name], err_msg=name)
    with pytest.raises(ZeroDivisionError):
        parallel_map(lambda x: 1 // x, [1, 0, 2], 2)


def test_a_run_is_a_pure_function_a_worker_process_can_call(des):
    """The sweep's unit of work (issue 13: `hamrgen run` as a pure function of robot,
    design, gait, frequency, shape and seed): the design and spec pickle to a fresh
    (spawned) worker process, and its result is the one this process computes, tick for
    tick; another seed is another run."""
    spec = RunSpec("pronk", 20.0, s1=70.0, seconds=0.3, seed=3)
    here = hamrgen.api.run(des, spec)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = pool.submit(hamrgen.api.run, des, spec).result()
    for name in ("q_m", "q_hat_m", "dac_counts", "vm_counts", "body_pos_m"):
        np.testing.assert_array_equal(here.trajectory[name], there.trajectory[name], err_msg=name)
    assert here.metrics == there.metrics
    other = hamrgen.api.run(des, RunSpec("pronk", 20.0, s1=70.0, seconds=0.3, seed=4))
    assert not np.array_equal(other.trajectory["vm_counts"], here.trajectory["vm_counts"])


@pytest.mark.parametrize("gait,freq", [("trot", 10.0), ("trot", 50.0), ("pronk", 10.0),
                                       ("pronk", 50.0)])
def test_the_energy_ledger_closes_on_the_running_robot(des, gait, freq, tmp_path_factory):
    """RUN.json's energy ledger: the electrical side closes to the quadratures' accuracy,
    the mechanical side (the piezos' work and the legs' kinematic drive against every sink
    and store) within 3 % of the piezos' work (docs/plant-model.md, "Energy ledger")."""
    r = run(des, RunSpec(gait, freq, seconds=0.5), cache=tmp_path_factory.mktemp("fw"),
            allow_hard_stop=True, check_twin=False)
    led = r.metrics["energy_ledger"]
    assert led["actuator_work_J"] > 0 and led["floor_normal_J"] > 0
    assert led["floor_tangential_J"] > 0 and led["transmission_damping_J"] > 0
    assert abs(led["electrical_imbalance_J"]) <= 1e-4 * led["electrical_in_J"]
    assert abs(led["imbalance"]) <= 0.03, led
    sinks = sum(led[k] for k in ("transmission_damping_J", "hard_stops_J", "floor_normal_J",
                                 "floor_tangential_J"))
    stores = sum(led[k] for k in ("transmission_store_change_J", "floor_store_change_J",
                                  "body_energy_change_J"))
    assert led["imbalance_J"] == pytest.approx(
        led["actuator_work_J"] + led["leg_drive_work_J"] - sinks - stores,
        abs=1e-4 * led["actuator_work_J"])       # RUN.json keeps 6 significant digits


def test_integral_action_on_the_lifts_brings_the_trot_within_its_bound(des):
    """Issue 23, item 2, a test of the mechanism: the running robot's trot at 10 Hz (seed 0,
    the build's window) under the paper's law leaves the lifts about 19 % off (the body's
    weight sags them); with the default's integral action on the lifts the same
    identification, gains and reference track within the 16 % bound (12 % measured)."""
    from dataclasses import replace

    from hamrgen.design.pipeline import ReferenceSet, design
    refs = ReferenceSet(gaits=("trot",), freqs_Hz=(10.0,))
    lift = design(des.identification, replace(des.options, k_i=None, integral="lift"), refs,
                  reuse=des)
    paper = design(des.identification, replace(lift.options, k_i=0.0), refs, reuse=lift)
    got = {}
    for name, d in (("paper", paper), ("lift", lift)):
        r = run(d, RunSpec("trot", 10.0, seed=0), allow_hard_stop=True, check_twin=False)
        got[name] = (r.metrics["E_cont_max"], r.metrics["E_track_max"],
                     r.metrics["firmware"]["integrated"])
    assert got["paper"][2] == [] and got["lift"][2] == ["lift"], got
    assert min(got["paper"][:2]) > 16.0, got
    assert max(got["lift"][:2]) <= 16.0, got


def test_the_velocity_weight_at_the_body_mode_lets_the_lift_integral_track_the_trot(des):
    """Issue 23, a test of the mechanism: with the lift integral holding the stance load's
    mean, the trot at 30 Hz (seed 0, the build's window) on the checked-in design misses
    its bound by 7 points when the velocity weight is the earlier quarter-tick rule
    (k_d = k_p (h / 4)^2: the legs then feed the body's modes; 23.1 / 23.5 % measured).
    Bryson's rule at the body's slowest floating-base mode (derived_k_d, 6e6 on the default
    robot) damps them: 18.3 / 18.4 % here, and 14.3 % on the default build's own design
    (docs/design.md, "The velocity weight")."""
    from dataclasses import replace

    from hamrgen.design.pipeline import ReferenceSet, derived_k_d, design, slowest_body_mode_Hz
    refs = ReferenceSet(gaits=("trot",), freqs_Hz=(30.0,))
    o = replace(des.options, k_i=None, integral="lift")
    old = design(des.identification, replace(o, k_d=o.k_p * (des.robot.period_s / 4) ** 2),
                 refs, reuse=des)
    new = design(des.identification, replace(o, k_d=None), refs, reuse=des)
    assert new.options.k_d == pytest.approx(
        o.k_p / (2 * np.pi * slowest_body_mode_Hz(des.robot)) ** 2)
    assert new.options.k_d == pytest.approx(derived_k_d(o.k_p, des.robot))
    got = {}
    for name, d in (("old", old), ("new", new)):
        r = run(d, RunSpec("trot", 30.0, seed=0), allow_hard_stop=True, check_twin=False)
        got[name] = (r.metrics["E_cont_max"], r.metrics["E_track_max"])
    assert min(got["old"]) > 16.0, got
    assert all(n <= o - 3.0 for n, o in zip(got["new"], got["old"])), got


def test_the_anchor_window_on_the_lift_position_keeps_the_damped_trots_estimate(default_ident):
    """Issue 23, a test of the mechanism: the anchor's window is on the lift's predicted
    position, not on its drive voltage. Under the derived velocity weight (the body's
    damping) the drive carries a velocity term that leads the leg's phase; the window on
    the drive (net of the integral's) then opened with the rear feet still down at trot
    50 Hz: anchored in contact on 166 of 196 window ticks, and the rear lifts' E_est 10.6 /
    9.7 % from 0.2 s and 11.8 % at 15.5 s (the default robot's gains, the build's search
    result, given; seed 0). On the position: no anchored tick in contact and 4.5 / 3.4 %
    (docs/design.md, "Anchoring")."""
    from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
    from hamrgen.whole.locomotion import window_cycle_metric
    from hamrgen.whole.run import MEASURE_STRIDES
    lift = design(default_ident, DesignOptions(k_p=1e11, process_noise_scale=1e8, k_i=None),
                  ReferenceSet(gaits=("trot",), freqs_Hz=(50.0,)))
    r = run(lift, RunSpec("trot", 50.0, seconds=16.0, seed=0), allow_hard_stop=True,
            check_twin=False)
    tr = r.trajectory
    e = [float(window_cycle_metric(tr["q_hat_m"], tr["q_m"], tr["q_m"], tr["t_s"], 50.0, t0,
                                   int(MEASURE_STRIDES)).max()) for t0 in (0.2, 15.5)]
    assert e[1] <= 8.0 and e[1] - e[0] <= 2.0, e


def _pitched(deg: float, n: int) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) of the chassis pitched nose-up by ``deg``."""
    a = math.radians(-deg) / 2          # about +y a positive angle dips the nose
    return np.tile([math.cos(a), 0.0, math.sin(a), 0.0], (n, 1))


def test_a_tip_over_is_the_centre_of_mass_past_the_feet_held_for_three_tipping_times():
    """docs/sil.md, "Tip-over": the default robot's rest geometry tips over its rear feet at
    46.0 deg; a pose past that on average over 3 sqrt(h / g) (106 ms) is a tip-over, a lean
    past it for less (a body in flight) is not, nor is any pose short of it."""
    from hamrgen.plant.tipping import support, tipped_over
    sup = support(load())
    assert sup.hold_s == pytest.approx(3 * math.sqrt(sup.height_m / 9.81)) == pytest.approx(0.106, abs=0.001)
    t = np.arange(2500) * 4e-4
    upright = _pitched(0.0, 2500)
    assert tipped_over(sup, t, upright) is None
    assert tipped_over(sup, t, _pitched(44.0, 2500)) is None          # short of the edge
    lean = upright.copy()
    lean[1000:1000 + 200] = _pitched(50.0, 200)                         # 80 ms past it
    assert tipped_over(sup, t, lean) is None
    fallen = upright.copy()
    fallen[1000:] = _pitched(48.0, 1500)                               # past it, to the end
    tip = tipped_over(sup, t, fallen)
    assert tip["edge"] == "rear" and tip["t_s"] == pytest.approx(0.4, abs=0.01)
    assert tip["tilt_deg"] == pytest.approx(48.0, abs=0.1) and not tip["upright_at_end"]
    nose = upright.copy()
    nose[1000:1400] = _pitched(-50.0, 400)                             # over the front, and back
    tip = tipped_over(sup, t, nose)
    assert tip["edge"] == "front" and tip["upright_at_end"]


def test_a_run_records_its_tip_over(des, trot, tmp_path):
    """The whole robot with its chassis' centre of mass 14 mm back: it stands (the whole
    robot's is 6 deg inside its rear feet), and the trot rears it up over them at once.
    The default robot's trot keeps its feet."""
    assert trot.metrics["tipped_over"] is None
    text = set_key(embedded_text("hamr"), "body", "chassis_com_m", "[-14.0e-3, 0.0, -0.38e-3]")
    p = tmp_path / "tail_heavy.toml"
    p.write_text(text)
    r = run(des, RunSpec("trot", 30.0, seconds=0.5), robot=load(str(p)), cache=tmp_path,
            allow_hard_stop=True, check_twin=False)
    tip = r.metrics["tipped_over"]
    assert tip is not None and tip["edge"] == "rear" and tip["t_s"] < 0.2, tip
    assert tip["limit_deg"] == pytest.approx(6.1, abs=0.1) and tip["tilt_deg"] > tip["limit_deg"]


def test_the_stop_guard_pushes_a_landed_lift_back_from_its_stop(default_ident):
    """Issue 23, a test of the mechanism: on the pronk at 10 Hz the rear feet land while
    their lifts are still raised, and the floor pushes a lift past its hard stop; under the
    paper's law it stays there for about the 10 ms the verdict allows. With the stop guard
    (``stop_guard="lift"``: outside the references' envelope, the whole drive range at the
    nearer stop) the same gains let go in half the time, and the lifts track closer
    (docs/design.md, "The stop guard")."""
    from hamrgen.design.guard import stop_guards
    from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
    refs = ReferenceSet(gaits=("pronk",), freqs_Hz=(10.0,))
    paper = design(default_ident, DesignOptions(), refs)
    guarded = design(default_ident, DesignOptions(stop_guard="lift"), refs, reuse=paper)
    (g,) = stop_guards(guarded, 3)
    assert g.actuator == 1 and g.hi_m < g.stop_m and -g.lo_m < g.stop_m
    assert g.gain_V_per_m == pytest.approx(
        (paper.board.v_max_V - paper.board.v_min_V) / (g.stop_m - max(g.hi_m, -g.lo_m)))
    assert stop_guards(paper, 3) == ()          # off by default
    got = {}
    for name, d in (("paper", paper), ("guarded", guarded)):
        r = run(d, RunSpec("pronk", 10.0, seconds=0.6, seed=2), allow_hard_stop=True)
        hold = r.metrics["hard_stop"]
        got[name] = (hold["held_s"] if hold else 0.0, r.metrics["E_track_max"], r.metrics["bit_exact"])
    # measured: held 8.8 -> 4.0 ms, E_track 24.2 -> 14.9 % (the build's tuned design, seed 2:
    # 14.8 ms under the law)
    assert got["guarded"][0] <= 0.010 and got["paper"][0] >= 2 * got["guarded"][0] > 0, got
    assert got["guarded"][1] < got["paper"][1] - 5.0 and got["guarded"][2] and got["paper"][2], got


def test_the_stop_guard_acts_on_the_references_it_names_alone(default_ident):
    """``stop_guard_refs``: the guard on the named references, the paper's law on the others,
    from one core (a per-reference table). Each reference's run is, DAC count for DAC count,
    the run of the design that guards every reference or none (the envelope is the same:
    every reference's), and the compiled core equals its twin on every tick."""
    from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
    refs = ReferenceSet(gaits=("pronk",), freqs_Hz=(10.0, 30.0))
    law = design(default_ident, DesignOptions(), refs)
    every = design(default_ident, DesignOptions(stop_guard="lift"), refs, reuse=law)
    one = design(default_ident, DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-10Hz",)),
                 refs, reuse=law)
    assert one.stop_guard_on("pronk-10Hz") and not one.stop_guard_on("pronk-30Hz")
    assert one.stop_guard_per_reference and not every.stop_guard_per_reference

    def dac(d, f):
        r = run(d, RunSpec("pronk", f, seconds=0.45, seed=2), allow_hard_stop=True)
        assert r.metrics["bit_exact"]
        return r.trajectory["fw_dac_counts"]
    guarded, lawful = dac(one, 10.0), dac(one, 30.0)
    assert np.array_equal(guarded, dac(every, 10.0))
    assert np.array_equal(lawful, dac(law, 30.0))
    # and the guard does act there: the law's own pronk at 10 Hz is another run
    assert not np.array_equal(guarded, dac(law, 10.0))


def test_the_default_guards_the_references_its_runs_show_need_it_and_it_helps(default_ident):
    """``stop_guard = "auto"`` (the default; hamrgen.whole.guard_choice): each flying
    reference runs under the law, and the one that holds a lift past its stop over 10 ms
    gets the guard on its lifts, because the guarded run holds no stop that long and
    tracks better (measured: pronk 10 Hz held 12.8 ms at 26.6 % -> 4.0 ms at 9.5 %;
    pronk 30 Hz held none: the law). On a design the guard makes chatter (a hand-set
    velocity weight, k_d 1e3: docs/design.md, "What the chatter is") the guarded run holds
    less but tracks far worse (19.7 -> 57.1 %), and the choice keeps the law."""
    from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
    from hamrgen.whole.guard_choice import choose_stop_guard
    refs = ReferenceSet(gaits=("pronk",), freqs_Hz=(10.0, 30.0))
    law = design(default_ident, DesignOptions(), refs)
    assert law.requested.stop_guard == "auto" and law.options.stop_guard == "off"  # the law, unchosen
    chosen = choose_stop_guard(law, seeds=(0,))      # (the build's: the verdict's 3 seeds)
    rec = chosen.tuning["stop_guard_choice"]
    assert chosen.options.stop_guard == "lift" and chosen.options.stop_guard_refs == ("pronk-10Hz",)
    assert chosen.stop_guard_on("pronk-10Hz") and not chosen.stop_guard_on("pronk-30Hz")
    assert chosen.requested.stop_guard == "auto" and rec["references"] == ["pronk-10Hz"]
    t10, t30 = rec["trials"]["pronk-10Hz"], rec["trials"]["pronk-30Hz"]
    assert t10["law_hold_ms"] > 10 >= t10["guard_hold_ms"] and t10["guard_E_track"] < t10["law_E_track"]
    assert t30["law_hold_ms"] <= 10 and "guard_hold_ms" not in t30
    chatter = choose_stop_guard(design(default_ident, DesignOptions(k_d=1e3, process_noise_scale=1e6),
                                       refs, reuse=law), seeds=(0,))
    t10 = chatter.tuning["stop_guard_choice"]["trials"]["pronk-10Hz"]
    assert t10["law_hold_ms"] > 10 and t10["guard_E_track"] > t10["law_E_track"], t10
    assert chatter.options.stop_guard == "off" and not t10["guarded"]
    # a design asked for the law, or for a guard by name, or chosen already, is left as it is
    named = design(default_ident, DesignOptions(stop_guard="off"), refs, reuse=law)
    assert choose_stop_guard(named) is named and choose_stop_guard(chosen) is chosen


def test_guarded_references_are_checked(default_ident, tmp_path):
    from hamrgen.design import artifact
    from hamrgen.design.pipeline import DesignOptions, ReferenceSet, check_guarded_references, design
    from hamrgen.errors import DesignError
    with pytest.raises(DesignError, match="the stop guard is off"):
        DesignOptions(stop_guard="off", stop_guard_refs=("pronk-10Hz",))
    with pytest.raises(DesignError, match="'auto' chooses the references from the robot's runs"):
        DesignOptions(stop_guard_refs=("pronk-10Hz",))      # the default is auto
    with pytest.raises(DesignError, match="list of reference keys"):
        DesignOptions(stop_guard="lift", stop_guard_refs="pronk-10Hz")
    assert DesignOptions(stop_guard="lift", stop_guard_refs=["pronk-10Hz"]).stop_guard_refs == ("pronk-10Hz",)
    with pytest.raises(DesignError, match="list of reference keys"):
        DesignOptions(stop_guard="lift", stop_guard_refs=None)
    # one spelling per choice: order and repeats do not make another design
    assert (DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-20Hz", "pronk-10Hz", "pronk-20Hz"))
            == DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-10Hz", "pronk-20Hz")))
    check_guarded_references(DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-15Hz",)), [])  # no refs yet
    refs = ReferenceSet(gaits=("pronk",), freqs_Hz=(10.0,))
    law = design(default_ident, DesignOptions(), refs)
    with pytest.raises(DesignError, match="pronk-15Hz, not a reference of this design: give some of pronk-10Hz"):
        design(default_ident, DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-15Hz",)), refs, reuse=law)
    # a design file keeps the choice (a JSON list, read back as the tuple)
    one = design(default_ident, DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-10Hz",)), refs, reuse=law)
    artifact.save(one, tmp_path / "d.json", {})
    back, _ = artifact.load(tmp_path / "d.json")
    assert back.options.stop_guard_refs == ("pronk-10Hz",) and back.stop_guard_on("pronk-10Hz")
    # naming every reference is the guard on all of them: no table, no select
    every = design(default_ident, DesignOptions(stop_guard="lift", stop_guard_refs=("pronk-10Hz",)),
                   refs, reuse=law)
    assert not every.stop_guard_per_reference      # pronk-10Hz is this design's only reference
    # a hand-edited key that names no reference is refused when the file is read
    text = (tmp_path / "d.json").read_text().replace('"pronk-10Hz"]', '"pronk-10"]')
    (tmp_path / "e.json").write_text(text)
    with pytest.raises(artifact.DesignFileError, match="e.json: design option stop_guard_refs names pronk-10,"):
        artifact.load(tmp_path / "e.json")
