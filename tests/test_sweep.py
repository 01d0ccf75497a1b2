"""`hamrgen sweep` (issue 24): trials on a local Dask cluster, committed to SQLite once each,
through a killed worker and an interrupted driver; bad input refused with nothing written.

Small grids of short runs (0.25 s of trot at 30 Hz) on the checked-in test design; the full
400-trial sweep is benchmarks/sweep_throughput.py.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import dask
import pytest
from distributed import Client, LocalCluster

from hamrgen import cli
from hamrgen.api import Grid, run_sweep
from hamrgen.checks.fuzz import load_design
from hamrgen.design.artifact import robot_hash
from hamrgen.sweep.db import SweepDB
from hamrgen.sweep.engine import MAX_RETRIES
from hamrgen.sweep.grid import Trial
from hamrgen.sweep.trial import infeasible
from hamrgen.workspace import save_design

REPO = Path(__file__).resolve().parents[1]
#: four short trot trials the checked-in design (trot 30 Hz) makes firmware for (0.25 s:
#: settle 6 strides, measure 1)
SMALL = Grid(robots=("hamr",), gaits=("trot",), freqs_Hz=(30.0,), s1=(50.0, 60.0),
             s2=(-25.0, 0.0), seconds=0.25)
KEYS = sorted(t.key for t in SMALL.trials())


@pytest.fixture(scope="module")
def des():
    return load_design()


def _rows(db: Path) -> list[tuple]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return con.execute("SELECT key, status, bit_exact, worker, finished_utc FROM trials "
                           "ORDER BY key").fetchall()
    finally:
        con.close()


def test_grid_is_the_papers_and_its_infeasible_cells_are_named(des):
    grid = Grid(robots=("a", "b")).checked()
    assert len(grid.trials()) == 400
    assert len({t.key for t in grid.trials()}) == 400
    # the pronk's shape cells whose smoothed reference leaves 95 % of the hard stop
    bad = {(s1, s3): infeasible(des, "pronk", s1, des.reference_set.s2, s3)
           for s1 in grid.s1 for s3 in grid.s3}
    named = {k for k, why in bad.items() if why}
    assert named == {(50.0, 20.0), (60.0, 20.0), (70.0, 20.0), (80.0, 20.0), (60.0, 65.0)}
    assert all("95% of the hard stop" in bad[k] and "pronk S1" in bad[k] for k in named)
    assert infeasible(des, "trot", 60.0, 0.0, des.reference_set.s3) is None


def test_a_killed_worker_loses_no_trial_and_repeats_none(tmp_path, des):
    with dask.config.set({"distributed.scheduler.allowed-failures": MAX_RETRIES}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    client = Client(cluster)
    killed: dict = {}
    result: dict = {}

    def sweep() -> None:
        try:
            result["res"] = run_sweep(SMALL, [des.robot], tmp_path / "out", designs=[des],
                                      scheduler=cluster.scheduler_address, baselines=False,
                                      report=False)
        except BaseException as exc:   # noqa: BLE001 - re-raised in the test's thread
            result["exc"] = exc

    runner = threading.Thread(target=sweep)
    runner.start()
    try:
        seen: dict[str, float] = {}
        while runner.is_alive() and not killed:
            for addr, keys in client.processing().items():
                trials = [k for k in keys if str(k).startswith("trial-")]
                if len(trials) == 1:
                    k = str(trials[0])
                    seen.setdefault(k, time.monotonic())
                    # executing for 0.5 s: mid-trial (a trial takes a few seconds)
                    if time.monotonic() - seen[k] > 0.5:
                        pid = client.run(os.getpid, workers=[addr])[addr]
                        os.kill(pid, signal.SIGKILL)
                        killed.update(key=k, pid=pid)
                        break
            time.sleep(0.05)
        runner.join(timeout=300)
    finally:
        client.close()
        cluster.close()
    assert "exc" not in result, result.get("exc")
    assert killed, "no trial was seen running to kill its worker"
    rows = _rows(tmp_path / "out" / "sweep.sqlite")
    keys = [r[0] for r in rows]
    assert sorted(keys) == KEYS   # each exactly once
    assert all(r[1] == "ok" and r[2] == 1 for r in rows), rows     # every one bit-exact
    victim = next(r for r in rows if killed["key"].endswith(r[0]))
    assert not victim[3].endswith(f":{killed['pid']}")             # rerun on a live worker
    assert result["res"].by_status == {"ok": len(KEYS)}
    print(f"killed worker pid {killed['pid']} mid-trial {victim[0]}; rerun on {victim[3]}; "
          f"{len(rows)} rows for {len(KEYS)} trials")


def _cli_inputs(tmp_path: Path, des, s1: str = "50,60") -> list[str]:
    design = tmp_path / "design.json"
    save_design(des, design)
    robot = tmp_path / "robot.toml"
    robot.write_text(des.robot.text)
    return ["--robot", str(robot), "--design", str(design), "--gait", "trot", "--freqs", "30",
            "--s1", s1, "--s2=-25,0", "--seconds", "0.25", "--workers", "2",
            "--no-baselines", "--out", str(tmp_path / "out")]


#: the interrupt test's grid: eight trials, so that the interrupt after the first committed
#: one finds most of them still to do
INTERRUPT_S1 = (50.0, 60.0, 70.0, 80.0)
INTERRUPT_KEYS = sorted(t.key for t in Grid(robots=("hamr",), gaits=("trot",), freqs_Hz=(30.0,),
                                            s1=INTERRUPT_S1, s2=(-25.0, 0.0), seconds=0.25).trials())


def test_an_interrupted_sweep_resumes_without_repeating_finished_trials(tmp_path, des):
    args = [sys.executable, "-m", "hamrgen", "sweep",
            *_cli_inputs(tmp_path, des, ",".join(f"{v:g}" for v in INTERRUPT_S1))]
    KEYS = INTERRUPT_KEYS
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    db = tmp_path / "out" / "sweep.sqlite"
    # SIGINT at its default in the child, as under a shell (a test runner started in the
    # background ignores it, and a Python started with it ignored keeps ignoring it)
    proc = subprocess.Popen(args, env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if db.exists():
                try:
                    if _rows(db):
                        break
                except sqlite3.Error:   # created, tables not yet
                    pass
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    before = _rows(db)
    assert 1 <= len(before) < len(KEYS), before
    again = subprocess.run(args, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{len(before)} already there" in again.stdout, again.stdout
    after = _rows(db)
    assert sorted(r[0] for r in after) == KEYS
    assert set(before) <= set(after)      # finished trials kept as they were (worker, time)
    assert all(r[1] == "ok" and r[2] == 1 for r in after)
    assert (tmp_path / "out" / "report.md").is_file()
    print(f"interrupted with {len(before)} of {len(KEYS)} trials committed; the re-run ran "
          f"{len(KEYS) - len(before)}, kept the {len(before)} as they were")


def _refused(capsys, argv: list[str]) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hamrgen: error: "), err
    return err[0]


def _other_db(path: Path, version: str, robot: str, sha: str) -> bytes:
    path.parent.mkdir(parents=True, exist_ok=True)
    db = SweepDB(path, {robot: (sha, "d" * 64)})
    db.close()
    con = sqlite3.connect(path)
    with con:
        con.execute("UPDATE meta SET value = ? WHERE key = 'hamrgen_version'", (version,))
    con.execute("PRAGMA journal_mode=DELETE")   # one file, to compare byte for byte
    con.close()
    return path.read_bytes()


def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, des):
    out = tmp_path / "out"
    base = ["sweep", "--out", str(out)]
    assert "freqs: empty" in _refused(capsys, base + ["--freqs", ""])
    assert "s1 = 100" in _refused(capsys, base + ["--s1", "60,100"])
    assert "s3 = 0" in _refused(capsys, base + ["--s3", "0"])
    assert "seeds: empty" in _refused(capsys, base + ["--seeds", " "])
    t0 = time.monotonic()
    msg = _refused(capsys, base + ["--scheduler", "tcp://127.0.0.1:9"])
    assert "cannot reach a Dask scheduler" in msg and time.monotonic() - t0 < 60
    assert not out.exists()
    inputs = _cli_inputs(tmp_path, des)
    db = out / "sweep.sqlite"
    old = _other_db(db, "0.0.1", des.robot.name, robot_hash(des.robot.text))
    assert "made by hamrgen 0.0.1" in _refused(capsys, ["sweep", *inputs])
    assert db.read_bytes() == old and sorted(p.name for p in out.iterdir()) == ["sweep.sqlite"]
    db.unlink()
    from hamrgen._version import __version__
    old = _other_db(db, __version__, des.robot.name, "0" * 64)
    assert "another description" in _refused(capsys, ["sweep", *inputs])
    assert db.read_bytes() == old and sorted(p.name for p in out.iterdir()) == ["sweep.sqlite"]


def test_a_trial_key_names_its_grid_point():
    t = Trial("hamr", "pronk", 20.0, 60.0, 35.0, seed=3, seconds=None)
    assert t.key == "hamr/pronk/20Hz/S1=60/S3=35/seed3/auto/closed-loop"
    assert (t.s2, t.s3, t.open_loop) == (None, 35.0, None)


def test_the_search_climbs_and_regenerates_the_same_candidates():
    """optimise.run_searches on a known objective (v peaks at S1 72, S2 -10): each generation
    one batch; a re-run with the results in hand proposes the very same trials."""
    from hamrgen.sweep.optimise import Search, run_searches

    def v(t: Trial) -> float:
        return 200.0 - (t.s1 - 72.0) ** 2 - 0.2 * (t.shape + 10.0) ** 2

    start = Trial("hamr", "trot", 30.0, 60.0, -25.0, 0, None)
    table = {start.key: {"status": "ok", "v_mm_s": v(start)}}
    batches: list[list[str]] = []

    def run_batch(trials):
        batches.append([t.key for t in trials])
        for t in trials:
            assert t.origin == "optimise-speed" and 10 <= t.s1 <= 90 and -100 <= t.shape <= 100
            table[t.key] = {"status": "ok", "v_mm_s": v(t)}

    run_searches([Search(start, "speed")], run_batch, lambda: table, lambda s: None)
    best = max(r["v_mm_s"] for r in table.values())
    assert best > v(start) + 50, best
    first = batches[:]
    batches.clear()
    run_searches([Search(start, "speed")], run_batch, lambda: table, lambda s: None)
    assert batches == first
