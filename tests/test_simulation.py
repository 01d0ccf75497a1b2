"""The batched simulator, its firmware-facing interface, trajectory files and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import run_main, set_key
from hamrgen import trajectory
from hamrgen.errors import TrajectoryError
from hamrgen.robot.load import load, parse
from hamrgen.plant.simulate import open_loop_sine
from hamrgen.plant.rig import RobotPlant

REPO = Path(__file__).resolve().parents[1]
ROBOT = load()


def drive(plant: RobotPlant, n: int, f: float = 25.0) -> list[np.ndarray]:
    el = plant.electronics
    out = []
    plant.reset()
    for k in range(n):
        v = 112.5 + 40.0 * np.sin(2 * np.pi * f * k * plant.period_s + np.arange(8))
        s = plant.step(el.volts_to_dac(np.broadcast_to(v, (plant.batch, 8))))
        out.append(np.stack([s.vm_counts, s.v_counts]))
    return out


def test_interface_is_integer_counts_in_and_out():
    plant = RobotPlant(ROBOT)
    s = plant.reset()
    assert s.vm_counts.shape == (1, 8) and s.vm_counts.dtype == np.int32
    s = plant.step(plant.rest_dac())
    assert s.v_counts.dtype == np.int32 and np.all(s.v_counts >= 0)
    with pytest.raises(TypeError):
        plant.step(plant.rest_dac().astype(float))
    with pytest.raises(ValueError):
        plant.step(np.full((1, 8), 4096, np.int32))
    with pytest.raises(ValueError):
        plant.step(np.zeros((2, 8), np.int32))


def test_same_seed_same_run_other_seed_other_noise():
    a = drive(RobotPlant(ROBOT, seed=7), 200)
    b = drive(RobotPlant(ROBOT, seed=7), 200)
    c = drive(RobotPlant(ROBOT, seed=8), 200)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    # reset restarts the noise too
    p = RobotPlant(ROBOT, seed=7)
    drive(p, 50)
    assert all(np.array_equal(x, y) for x, y in zip(drive(p, 200), a))


def test_batch_steps_independent_robots_in_lockstep(hamr_text):
    stiff = parse(set_key(hamr_text, "legs.FL.lift", "stiffness_N_per_m", "500.0"), "stiff")
    batch = RobotPlant([ROBOT, stiff, ROBOT], contact=[False, False, True], noise=False)
    runs = drive(batch, 150)
    alone = {
        0: drive(RobotPlant(ROBOT, noise=False), 150),
        1: drive(RobotPlant(stiff, noise=False), 150),
        2: drive(RobotPlant(ROBOT, contact=True, noise=False), 150),
    }
    for i, ref in alone.items():
        assert all(np.array_equal(r[:, i], a[:, 0]) for r, a in zip(runs, ref)), i
    assert not np.array_equal(runs[-1][:, 0], runs[-1][:, 1])  # parameters really differ


def test_contact_switches_mid_run():
    plant = RobotPlant(ROBOT, noise=False)
    plant.reset()
    low = plant.electronics.volts_to_dac(np.full((1, 8), 60.0))  # pushes every leg down
    for _ in range(100):
        plant.step(low)
    z_air = plant.truth().leg_xz_m[0, :, 1].min()
    plant.set_contact(True)
    for _ in range(100):
        plant.step(low)
    tr = plant.truth()
    assert z_air < -0.5e-3 and tr.leg_xz_m[0, :, 1].min() > -0.1e-3
    assert np.all(tr.contact_force_N[0, :, 2] > 0)


def test_the_native_rig_session_is_the_python_plants_tick_by_tick():
    """record_drive steps the plant in C (plant/openloop.py): its ADC counts and every
    truth signal are RobotPlant.step's and .truth's, tick by tick, with contact and noise,
    and the plant ends where the Python steps leave it."""
    from hamrgen.plant.factory import make_plant
    from hamrgen.plant.record import record_drive
    robot = load("hamr")
    n = 700
    drive = 60.0 + 45.0 * np.sin(np.arange(n)[:, None] / 40.0 + np.arange(8)[None, :])
    tj = record_drive(robot, drive, contact=True, seed=7)
    plant = make_plant(robot, "rig", contact=True, seed=7)
    s = plant.reset()
    for k in range(n):
        assert np.array_equal(tj.adc_vm_counts[k], s.vm_counts[0]), k
        assert np.array_equal(tj.adc_v_counts[k], s.v_counts[0]), k
        tr = plant.truth()
        for key, val in tj.truth.items():
            assert np.array_equal(val[k], getattr(tr, key)[0]), (k, key)
        s = plant.step(tj.dac_counts[k:k + 1])
    assert np.ptp(tj.truth["contact_force_N"][:, :, 2]) > 0     # the foot met the floor
    # the native run leaves the plant on the same tick: continuing in Python agrees
    from hamrgen.plant.openloop import run_open_loop
    p2 = make_plant(robot, "rig", contact=True, seed=7)
    p2.reset()
    run_open_loop(p2, tj.dac_counts[:, None])
    assert np.array_equal(p2.last_sample.vm_counts, s.vm_counts)
    assert np.array_equal(p2.truth().q_m, plant.truth().q_m)
    nxt = np.full((1, 8), int(tj.dac_counts[-1, 0]))
    assert np.array_equal(p2.step(nxt).v_counts, plant.step(nxt).v_counts)


def test_the_plant_compiled_for_this_cpu_is_the_generic_builds_bit_for_bit(tmp_path, monkeypatch):
    """The simulation's C is compiled for the machine's CPU (-march=native) because it runs
    faster; that must not change a bit: the rig's plant tick, compiled for the generic
    target, steps random states and drives to the same numbers (the other simulation
    libraries take the same flags). What -march=native means here is in the cache key; a
    bad HAMRGEN_MARCH is the user's error, named, with nothing written."""
    from hamrgen.errors import UserError
    from hamrgen.plant import compiled
    monkeypatch.setenv("HAMRGEN_CACHE", str(tmp_path))
    monkeypatch.delenv("HAMRGEN_MARCH", raising=False)
    flags, key = compiled.target_flags(compiled._cc())
    if not flags:
        pytest.skip("the C compiler does not say what -march=native means: generic builds only")
    assert flags == ("-march=native",) and key.startswith("native:") and len(key) > 10
    fast = compiled.CompiledPlant(ROBOT.period_s, 4)
    monkeypatch.setenv("HAMRGEN_MARCH", "generic")
    assert compiled.target_flags(compiled._cc()) == ((), "")
    generic = compiled.CompiledPlant(ROBOT.period_s, 4)
    assert len(list(tmp_path.glob("hamr_plant_*.so"))) == 2      # one build per target
    from hamrgen.plant.factory import make_plant
    tp = make_plant(ROBOT, "rig", contact=True, seed=1)._tp     # its transmissions' parameters
    rng = np.random.default_rng(3)
    x = tp.x0 * (1.0 + rng.normal(0.0, 1e-3, tp.x0.shape))
    for _ in range(50):
        v = rng.uniform(0.0, 225.0, (tp.n, 2))
        a, b = fast.step(x, v, tp.params), generic.step(x, v, tp.params)
        assert np.array_equal(a, b)
        assert np.array_equal(fast.outputs(a, tp.params), generic.outputs(b, tp.params))
        x = a
    assert not np.array_equal(x, tp.x0)
    monkeypatch.setenv("HAMRGEN_MARCH", "no-such-cpu")
    with pytest.raises(UserError, match="HAMRGEN_MARCH=no-such-cpu"):
        compiled.CompiledPlant(ROBOT.period_s, 4)
    assert len(list(tmp_path.glob("hamr_plant_*.so"))) == 2      # nothing half-written


def test_trajectory_roundtrip(tmp_path):
    traj = open_loop_sine(ROBOT, 30.0, 80e-6, seconds=0.05, seed=3)
    path = tmp_path / "run.npz"
    trajectory.save(traj, path)
    back = trajectory.load(path, require_truth=("q_m", "qdot_m_per_s"))
    assert back.n_ticks == traj.n_ticks == 125 and back.loop_hz == 2500.0
    assert np.array_equal(back.adc_vm_counts, traj.adc_vm_counts)
    assert np.array_equal(back.truth["foot_m"], traj.truth["foot_m"])
    assert back.meta["experiment"]["seed"] == 3
    assert parse(back.meta["robot_toml"], "embedded").data == ROBOT.data
    q = back.truth["q_m"][60:]  # nominal 80 um amplitude after start-up
    assert 100e-6 < np.ptp(q[:, 0]) < 200e-6


def _bad_file(tmp_path, **edit):
    traj = open_loop_sine(ROBOT, 30.0, 50e-6, seconds=0.02)
    arrays = {"t_s": traj.t_s, "dac_counts": traj.dac_counts, "adc_vm_counts": traj.adc_vm_counts,
              "adc_v_counts": traj.adc_v_counts,
              "meta": np.array(json.dumps({**traj.meta, "format": trajectory.FORMAT})),
              **traj.truth}
    for k, v in edit.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("edit, words", [
    ({"adc_vm_counts": None}, "missing array 'adc_vm_counts'"),
    ({"dac_counts": np.zeros((50, 8))}, "integer counts"),
    ({"adc_v_counts": np.zeros((49, 8), np.int32)}, "shape (50, 8)"),
    ({"t_s": np.arange(50) * 1e-3}, "uniformly spaced"),
    ({"q_m": np.full((50, 8), np.nan)}, "non-finite"),
    ({"meta": np.array("{not json")}, "not valid JSON"),
    ({"meta": np.array(json.dumps({"format": "other/9", "loop_hz": 2500}))}, "meta.format"),
    ({"t_s": np.zeros(1)}, "at least 2 ticks"),
])
def test_bad_trajectory_files_are_rejected_clearly(tmp_path, edit, words):
    with pytest.raises(TrajectoryError) as exc:
        trajectory.load(_bad_file(tmp_path, **edit))
    assert words in str(exc.value) and "bad.npz" in str(exc.value)


def test_not_an_npz_and_missing_truth(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello")
    with pytest.raises(TrajectoryError, match="not a readable NPZ"):
        trajectory.load(junk)
    with pytest.raises(TrajectoryError, match="qdot_m_per_s"):
        trajectory.load(_bad_file(tmp_path, qdot_m_per_s=None), require_truth=("qdot_m_per_s",))


def cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_cli_simulate_writes_trajectory_and_plot(tmp_path):
    out = tmp_path / "sub" / "run.npz"
    proc = cli("simulate", "--freq", "20", "--seconds", "0.1", "--contact", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    traj = trajectory.load(out)
    assert traj.meta["experiment"]["contact"] is True and traj.n_ticks == 250
    png = out.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in out.parent.iterdir()) == ["run.npz", "run.png"]


@pytest.mark.parametrize("args, words", [
    (["--freq", "0"], "freq_Hz = 0"),
    (["--freq", "2000"], "below half the loop rate"),
    (["--freq", "20", "--amplitude-um", "-3"], "amplitude -3 um"),
    (["--freq", "40", "--amplitude-um", "240"], None),  # feasible: reaches the stops
    (["--freq", "20", "--seconds", "0"], "seconds = 0"),
    (["--freq", "20", "--robot", "/nonexistent.toml"], "no such robot file"),
    (["--freq", "20", "--seed", "-1"], "--seed"),
])
def test_cli_simulate_bad_input_exits_2_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "run.npz"
    # in-process (conftest.run_main): the subprocess tests around this one run the same CLI
    proc = run_main("simulate", *args, "--seconds", "0.02", "--out", str(out)) if "--seconds" not in args \
        else run_main("simulate", *args, "--out", str(out))
    if words is None:
        assert proc.returncode == 0, proc.stderr
        return
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert words in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_simulate_rejects_infeasible_amplitude_and_bad_out(tmp_path):
    proc = cli("simulate", "--freq", "1000", "--amplitude-um", "100",
               "--seconds", "0.01", "--out", str(tmp_path / "x.npz"))
    assert proc.returncode == 2 and "use at most" in proc.stderr, proc.stderr
    proc = cli("simulate", "--freq", "10", "--out", str(tmp_path / "x.csv"))
    assert proc.returncode == 2 and ".npz" in proc.stderr
    existing = tmp_path / "keep.npz"
    existing.write_bytes(b"old")
    proc = cli("simulate", "--freq", "9999", "--out", str(existing))
    assert proc.returncode == 2 and existing.read_bytes() == b"old"


def test_cli_output_paths_are_checked_before_the_run(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = cli("simulate", "--freq", "20", "--out", str(blocker / "run.npz"))
    assert proc.returncode == 2 and "is a file" in proc.stderr and "Traceback" not in proc.stderr
    (tmp_path / "run.png").mkdir()
    proc = cli("simulate", "--freq", "20", "--seconds", "0.01", "--out", str(tmp_path / "run.npz"))
    assert proc.returncode == 2 and "is a directory" in proc.stderr
    assert not (tmp_path / "run.npz").exists()


def test_cli_help_lists_commands():
    proc = cli("--help")
    assert proc.returncode == 0 and "simulate" in proc.stdout and "robot" in proc.stdout


def test_built_package_ships_every_module_and_the_default_robot(tmp_path):
    import zipfile

    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                           "-w", str(tmp_path), str(REPO)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("hamrgen-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for src in [s for p in ("*.py", "*.c", "*.h") for s in REPO.joinpath("hamrgen").rglob(p)]:
        assert str(src.relative_to(REPO)) in names, src
    assert "hamrgen/sil/lockstep.c" in names
    assert "hamrgen/robot/data/hamr.toml" in names
    for src in REPO.joinpath("templates").rglob("*.j2"):   # a target's own in templates/<target>/
        assert f"hamrgen/templates/{src.relative_to(REPO / 'templates').as_posix()}" in names, src
    for src in REPO.joinpath("firmware").rglob("*"):
        if src.is_file():
            assert f"hamrgen/firmware/{src.relative_to(REPO / 'firmware')}" in names, src
    # an installed copy finds its own templates and firmware (not this checkout's)
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = ("from hamrgen.codegen.render import _source_dir as d; "
            "print(d('templates')); print(d('firmware'))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    tdir, fdir = (Path(x) for x in proc.stdout.split())
    assert tdir.is_relative_to(site) and (tdir / "hamr_ctrl.c.j2").is_file()
    assert fdir.is_relative_to(site) and (fdir / "Makefile").is_file()
