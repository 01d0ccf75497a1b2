"""Software-in-the-loop: native lockstep = Python stepping, bit-exact closed loop, faults,
`hamrgen build` and `hamrgen sil` (including bad input and a different robot)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import run_main
from hamrgen.codegen.firmware import build_host
from hamrgen.sil.host import HostCore, HostFirmware, parse_telemetry
from hamrgen.codegen.render import build_core, write
from hamrgen.design import artifact
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.errors import UserError
from hamrgen.sil import faults
from hamrgen.sil.lockstep import Lockstep
from hamrgen.plant.rig import RobotPlant
from hamrgen.sil.validation import Trial, run_batch

REPO = Path(__file__).resolve().parents[1]
VARIANT = REPO / "tests" / "data" / "hamr_variant.toml"


@pytest.fixture(scope="module")
def des(default_ident):
    return design(default_ident, DesignOptions(), ReferenceSet(freqs_Hz=(30.0, 50.0), gaits=("trot", "pronk")))


@pytest.fixture(scope="module")
def built(des, tmp_path_factory):
    out = tmp_path_factory.mktemp("sil") / "firmware"
    core = build_core(des)
    write(core, des, out)
    return core, out, build_host(out)


def test_native_lockstep_equals_python_stepping(des, built):
    """Same seed: the native loop's ADC reads, DAC counts, truth and telemetry equal the
    plant stepped from Python with the core called per tick, across segment boundaries."""
    core, _, lib = built
    B, T = 3, 400
    contact = [False, True, True]

    def fresh():
        p = RobotPlant(des.robot, batch=B, contact=contact, seed=5)
        h = HostCore(lib, B)
        h.command(1, True, which=[0, 2])
        return p, h

    p, h = fresh()
    s = p.reset()
    ref = []
    for _ in range(T):
        q = p.truth().q_m.copy()
        d = h.step(s.vm_counts, s.v_counts)
        ref.append((s.vm_counts.copy(), d, q, parse_telemetry(h.telemetry())["x_hat"]))
        s = p.step(d)
    p, h = fresh()
    p.reset()
    loop = Lockstep(p, h)
    segs = [loop.run(150), loop.run(T - 150)]
    vm = np.concatenate([g.vm_counts for g in segs])
    fw = np.concatenate([g.fw_dac for g in segs])
    q = np.concatenate([g.q_m for g in segs])
    xh = parse_telemetry(np.concatenate([g.telemetry for g in segs]))["x_hat"]
    for k in range(T):
        assert np.array_equal(ref[k][0], vm[k]) and np.array_equal(ref[k][1], fw[k]), k
        assert np.array_equal(ref[k][2], q[k]) and np.array_equal(ref[k][3], xh[k]), k
    assert p.tick == T


def test_firmware_tick_over_the_host_hal_equals_the_sil_core(des, built):
    """The robot's own path, hamr_fw_tick over hal_host.c (missed ticks, ADC read, step,
    DAC write), fed the ADC stream of a closed-loop SIL run with 10 dropped ticks, writes
    the DAC counts the SIL's batched core wrote, tick for tick."""
    _, _, lib = built
    plant = RobotPlant(des.robot, batch=1, contact=True, seed=8)
    host = HostCore(lib, 1)
    host.command(1, True)
    plant.reset()
    loop = Lockstep(plant, host)
    segs = [loop.run(300), loop.run(10, drop=True)]
    host.missed(10)
    segs.append(loop.run(300))
    fw = HostFirmware(lib)
    assert fw.command(1, True) == 0
    missed = 0
    for seg in segs:
        for k in range(len(seg.q_m)):
            if seg.dropped:
                missed += 1
                continue
            dac = fw.tick(seg.vm_counts[k, 0], seg.v_counts[k, 0], missed)
            missed = 0
            assert np.array_equal(dac, seg.fw_dac[k, 0]), k
    assert np.ptp(segs[-1].fw_dac[:, 0], axis=0).min() > 0  # the loop really drove


def test_closed_loop_c_and_twin_agree_on_every_tick_and_a_wrong_twin_is_caught(des, built):
    core, _, lib = built
    trials = [Trial(50.0, False, None), Trial(50.0, True, "trot"), Trial(50.0, True, "pronk")]
    res = run_batch(des, core, lib, trials, seed=3)
    assert [r.mismatches for r in res] == [0, 0, 0]
    assert all(r.dac_in_range for r in res)
    # fixed and float estimates on the same input stay within 0.5 % of peak-to-peak
    for r in res:
        assert np.abs(r.dq_shadow_m).max() / np.ptp(r.q["fixed"], axis=0).min() < 5e-3
    # one estimator coefficient off by 1 % in the twin: the check must notice
    progs = list(core.programs)
    p0 = progs[0]
    i = next(i for i, st in enumerate(p0.stmts) if st.kind == "lin" and st.terms and st.key.startswith("xa"))
    st = p0.stmts[i]
    k0 = st.terms[0][0]
    bad = replace(st, terms=[(k0 + max(1, abs(k0) // 100), st.terms[0][1])] + list(st.terms[1:]))
    progs[0] = replace(p0, stmts=p0.stmts[:i] + [bad] + p0.stmts[i + 1:])
    wrong = run_batch(des, replace(core, programs=progs), lib, trials[1:2], seed=3)
    assert wrong[0].mismatches > 0


def test_the_sils_frequencies_in_processes_give_the_serial_runs(des, built, monkeypatch):
    """validate() runs its frequencies' batches in one process per core; each batch is
    deterministic in its trials and seed, so the results are the serial ones bit for bit
    (the estimate, the truth and the twin check of every trial)."""
    import hamrgen.sil.validation as val
    core, _, lib = built
    batches = {f: [Trial(f, True, "trot"), Trial(f, False, None)] for f in (30.0, 50.0)}
    monkeypatch.setattr(val.os, "cpu_count", lambda: 2)
    par = val._run_batches(des, core, lib, batches, 3, None)
    monkeypatch.setattr(val.os, "cpu_count", lambda: 1)
    ser = val._run_batches(des, core, lib, batches, 3, None)
    assert sorted(par) == sorted(ser) == [30.0, 50.0]
    for f in batches:
        for a, b in zip(par[f], ser[f]):
            # the twin check is validate()'s, after the batches (of every stream at once)
            assert a.trial == b.trial and a.mismatches is None and b.mismatches is None
            assert all(np.array_equal(x, y) for x, y in zip(a.stream[:4], b.stream[:4]))
            for kind in ("fixed", "float"):
                assert np.array_equal(a.q_hat[kind], b.q_hat[kind])
                assert np.array_equal(a.q[kind], b.q[kind])
    flat = [r.stream for f in sorted(par) for r in par[f]]
    assert val.parallel_twin_check(core, flat, lib, 2) == [(0, None)] * len(flat)


# The twin replays each faulted run in Python (~90 % of the campaign's time): the default
# run checks twin and sanitizer up to 0.2 s after each fault, the slow one the full
# faults.CHECK_SECONDS (2 s) that `hamrgen sil --fault` uses.
@pytest.mark.parametrize("check_s", [0.2, pytest.param(None, marks=pytest.mark.slow, id="full")],
                         ids=lambda v: f"check{v}s")
def test_faults_keep_the_dac_in_range_and_the_sanitizer_build_clean(des, built, check_s, monkeypatch):
    core, fw, lib = built
    if check_s is not None:
        monkeypatch.setattr(faults, "CHECK_SECONDS", check_s)
    if shutil.which("gcc") is None:
        pytest.skip("gcc needed for the sanitizer build")
    res = {r["fault"]: r for r in faults.campaign(
        des, core, lib, ["adc-rail-high", "adc-rail-low", "dropped-ticks", "contact-toggle"], fw)}
    for name, r in res.items():
        assert r["dac_in_range"] and r["bit_exact"] and r["sanitizer_clean"], r
        assert r["recovery_ms"] is not None, r
        if name != "adc-rail-low":
            assert r["peak_error_percent"] > r["nominal_error_percent"], r  # the fault did bite
    # the innovation gate keeps a V^m channel at 0 counts out of the estimate entirely
    # (without the gate the tracking error reaches 64 %)
    r = res["adc-rail-low"]
    assert r["peak_error_percent"] < r["nominal_error_percent"] + 1.0 and r["recovery_ms"] == 0.0, r


def test_a_fault_run_reads_the_modules_start_and_horizon_when_it_runs(des, built, monkeypatch):
    """benchmarks/recovery_scan.py sets faults.FAULT_START_CYCLES per stride phase and
    faults.AFTER_SECONDS for its horizon. Bound as defaults when the module was read,
    neither moved: every "phase" of its tables was the fault at 8 strides, over 60 s."""
    core, _, lib = built
    monkeypatch.setattr(faults, "FAULT_START_CYCLES", 2.25)
    monkeypatch.setattr(faults, "AFTER_SECONDS", 0.1)
    r = faults._run(des, core, lib, "dropped-ticks")
    hz = des.robot.loop_hz
    assert r["n0"] == round(2.25 / faults.FREQ_HZ * hz)
    assert len(r["q"]) == r["n0"] + r["n1"] + round(0.1 * hz)


def cli(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True,
                          text=True, cwd=cwd)


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_sil_cli_bad_input(des, built, tmp_path):
    core, fw, _ = built
    d = tmp_path / "d.json"
    artifact.save(des, d)
    other = design(des.identification, replace(des.options, k_p=des.options.k_p * 2),
                   des.reference_set, reuse=des)
    d2 = tmp_path / "d2.json"
    artifact.save(other, d2)
    corrupt = tmp_path / "c.json"
    corrupt.write_text(d.read_text()[:3000])
    before = snapshot(fw)
    cases = [(("--design", str(tmp_path / "missing.json")), "missing.json"),
             (("--design", str(corrupt)), "not a readable"),
             (("--design", str(d2), "--firmware", str(fw)), "generated from another design"),
             (("--design", str(d), "--firmware", str(tmp_path)), "not a generated firmware folder"),
             (("--design", str(d), "--firmware", str(fw), "--fault", "cosmic-ray"), "no such fault")]
    for i, (args, words) in enumerate(cases):
        # the first through a fresh interpreter, the others in-process (conftest.run_main)
        proc = (cli if i == 0 else run_main)("sil", *args)
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, (args, proc.stderr)
    assert snapshot(fw) == before


def test_build_bad_input_leaves_the_folder_as_it_was(tmp_path, write_robot, hamr_text):
    out = tmp_path / "b"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    proc = cli("build", "--out", str(out))
    assert proc.returncode == 2 and "did not write" in proc.stderr
    assert snapshot(out) == {"mine.txt": b"keep"}
    out2 = tmp_path / "b2"
    bad = write_robot(hamr_text.replace("[loop]", "[loop\n", 1))
    for args in (("--robot", str(bad)), ("--robot", str(tmp_path / "none.toml")),
                 ("--robot", str(VARIANT), "--k-p", "-1")):
        proc = run_main("build", *args, "--out", str(out2))   # in-process; a process above
        assert proc.returncode == 2 and "Traceback" not in proc.stderr and proc.stderr.strip(), proc.stderr
        assert not out2.exists()


def test_a_different_robot_builds_and_validates_on_one_reference(tmp_path, monkeypatch):
    """The default run's version of the slow test below: the whole build (identify,
    design, codegen, compile, SIL, bench, PIL, whole robot, report) of the variant robot, no
    code change, on one reference with the gains given (the tuning search is covered by
    tests/test_tuning.py) and 2 SIL replicas; a second build reuses every stage, and a
    corrupt design.json in the build folder is a clear error that leaves it unchanged. The
    whole robot's long runs last 3 s here instead of 30 (their windows and verdict are
    tests/test_whole_run.py's; at 30 s they were half of this test's time)."""
    import functools
    from hamrgen import stages
    monkeypatch.setattr(stages.whole_validation, "validate_whole", functools.partial(
        stages.whole_validation.validate_whole, long_run_s=3.0))
    from hamrgen.design.pipeline import NOMINAL_GATE_V, NOMINAL_PROCESS_NOISE_SCALE, nominal_k_p
    refs = ReferenceSet(gaits=("trot",), freqs_Hz=(30.0,))
    opts = DesignOptions(k_p=nominal_k_p(refs), process_noise_scale=NOMINAL_PROCESS_NOISE_SCALE,
                         innovation_gate_V=NOMINAL_GATE_V)
    out = tmp_path / "variant"

    def run():
        stages.run(str(VARIANT), out, opts, reference_set=refs, replicas=2)
        return json.loads((out / "report.json").read_text())

    doc = run()
    assert doc["robot"] == "hamr-variant" and doc["bit_exact"] is True
    from importlib import metadata                  # what moves the figures is recorded
    assert doc["versions"]["mujoco"] == metadata.version("mujoco")
    assert f"mujoco {doc['versions']['mujoco']}" in (out / "report.md").read_text()
    assert doc["sil"]["dac_in_range"] is True and doc["sil"]["mismatched_ticks"] == 0
    assert doc["sil"]["replicas"] == 2 and doc["ticks_simulated"] > 10000
    assert doc["firmware"]["references"] == ["trot-30Hz"] and doc["pil"]
    for env in ("air", "contact"):
        assert list(doc["E_est"][env]) == ["30"] and list(doc["E_cont"][env]) == ["trot"]
        for side in ("swing", "lift"):
            assert 0 < doc["E_est"][env]["30"][side] < 100
            assert abs(doc["E_est"][env]["30"][side] - doc["float"]["E_est"][env]["30"][side]) < 1.0
            assert 0 < doc["E_cont"][env]["trot"]["30"][side] < 100
    for name in ("report.md", "frequency_response.png", "estimator_traces.png",
                 "firmware/hamr_variant_ctrl.c", "firmware/hamr_ctrl.h", "firmware/Makefile",
                 "design.json", "pil.json"):
        assert (out / name).is_file(), name
    assert all(s["status"] != "reused" for s in doc["stages"].values()), doc["stages"]
    proc = subprocess.run(["make", "-s", "-C", str(out / "firmware"), "clean", "all"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    doc2 = run()
    assert all(s["status"] == "reused" for k, s in doc2["stages"].items()
               if k in ("design", "codegen", "sil", "bench", "pil")), doc2["stages"]
    # a generated file edited in the build folder (a field added to the core's state, which
    # the whole robot's twin check reads through this header) is written again, not reused
    meta = json.loads((out / "firmware" / "core.json").read_text())
    header = out / "firmware" / next(n for n in meta["files"] if n.endswith(f"{meta['prefix']}_ctrl.h"))
    text = header.read_text()
    header.write_text(text.replace("typedef struct {", "typedef struct {\n    int32_t lab_extra;", 1))
    doc3 = run()
    assert doc3["stages"]["codegen"]["status"] == "generated" and header.read_text() == text
    assert all(doc3["stages"][k]["status"] == "reused" for k in ("design", "sil", "pil")), doc3["stages"]
    (out / "design.json").write_text("{ not json")
    before = snapshot(out)
    with pytest.raises(UserError, match="design.json"):
        run()
    assert snapshot(out) == before


@pytest.mark.slow
def test_a_different_robot_builds_and_validates(tmp_path):
    """Lift actuators 40 % stiffer, legs +-20 % apart: the whole build, no code change; then
    a corrupt design.json in the build folder is a clear error and leaves it unchanged.
    The full `hamrgen build` (tuning search, 10 references, 8 replicas, three CLI runs)
    takes ~3-6 min: slow; the default run has the one-reference version above."""
    out = tmp_path / "variant"
    proc = cli("build", "--robot", str(VARIANT), "--out", str(out), "--quiet")
    # 3: the build is complete but a metric is out of bounds, named with its margin and
    # the physical limits it met (this robot's contact pronk asks for more than it has)
    verdict = proc.returncode
    assert verdict in (0, 3), proc.stderr[-3000:]
    if verdict == 3:
        assert "the verdict failed" in proc.stderr and "Traceback" not in proc.stderr
        assert "### Physical limits" in (out / "report.md").read_text()
    doc = json.loads((out / "report.json").read_text())
    assert doc["robot"] == "hamr-variant" and doc["bit_exact"] is True
    assert doc["ticks_simulated"] > 100000
    for env in ("air", "contact"):
        for f in ("10", "20", "30", "40", "50"):
            for side in ("swing", "lift"):
                assert 0 < doc["E_est"][env][f][side] < 100
                assert abs(doc["E_est"][env][f][side] - doc["float"]["E_est"][env][f][side]) < 1.0
                for g in ("trot", "pronk"):
                    assert 0 < doc["E_cont"][env][g][f][side] < 100
    for name in ("report.md", "frequency_response.png", "estimator_traces.png",
                 "E_est_vs_frequency.png", "E_cont_vs_frequency.png",
                 "firmware/hamr_variant_ctrl.c",   # the prefix follows the robot's name
                 "firmware/hamr_ctrl.h", "firmware/Makefile", "design.json"):
        assert (out / name).is_file(), name
    # the generated firmware folder builds on its own
    proc = subprocess.run(["make", "-s", "-C", str(out / "firmware"), "clean", "all"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    # a second run reuses every stage
    proc = cli("build", "--robot", str(VARIANT), "--out", str(out), "--quiet")
    doc2 = json.loads((out / "report.json").read_text())
    assert proc.returncode == verdict and all(s["status"] == "reused" for k, s in doc2["stages"].items()
                                        if k in ("design", "codegen", "sil", "bench")), doc2["stages"]
    (out / "design.json").write_text("{ not json")
    before = snapshot(out)
    proc = cli("build", "--robot", str(VARIANT), "--out", str(out), "--quiet")
    assert proc.returncode == 2 and "design.json" in proc.stderr and "Traceback" not in proc.stderr
    assert snapshot(out) == before
