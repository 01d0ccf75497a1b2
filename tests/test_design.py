"""Float design pipeline: calibration, measurement model, Kalman/LQR, references, design file."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest

from conftest import run_main
from hamrgen import stages as build
from hamrgen import trajectory
from hamrgen.design import artifact
from hamrgen.ident.calibration import features, readings_V
from hamrgen.design.controller import design_controller
from hamrgen.design.estimator import DesignError, design_estimator, measurement_model
from hamrgen.sil.experiments import cycle_metric, estimator_validation, run_experiment
from hamrgen.design.pipeline import DesignOptions, ReferenceSet, design
from hamrgen.design.references import GaitSpec, build_reference, leg_shape, parse_reference_key
from hamrgen.errors import UserError
from hamrgen.plant.record import record_drive
from hamrgen.robot.load import load
from hamrgen.plant.drives import small_signal_drive_V
from hamrgen.plant.rig import RobotPlant
from hamrgen.ident.excitation import identification_drive
from hamrgen.ident.fits import identification_report, linearised_models

REPO = Path(__file__).resolve().parents[1]
ROBOT = load()


@pytest.fixture(scope="module")
def des(default_ident):
    """The paper's law (k_i = 0, no learned term; the default derives integral action on
    the lifts and learns on the trot)."""
    return design(default_ident, DesignOptions(k_i=0.0, learning="off"),
                  ReferenceSet(freqs_Hz=(20.0,), gaits=("trot", "pronk")))


def sine_record(f=30.0, noise=True, contact=False, seconds=0.3):
    p = RobotPlant(ROBOT).params
    amp = small_signal_drive_V(p, f, 120e-6).reshape(8)
    t = np.arange(int(seconds * 2500)) / 2500
    d = 112.5 + amp * np.sin(2 * np.pi * f * t[:, None] + np.tile([0, np.pi / 2], 4))
    return record_drive(ROBOT, d, contact=contact, seed=4, noise=noise)


def test_calibration_recovers_alpha_and_capacitance(des):
    for ch, cal in zip(ROBOT.channel_names, des.calibration):
        leg, act = ch.split(".")
        a = ROBOT.data["legs"][leg][act]
        alpha_true = 1 / (2 * a["force_per_volt_N_per_V"])
        assert abs(cal.alpha_m_per_s_per_A / alpha_true - 1) < 0.02, ch
        assert abs(cal.capacitance_F / a["capacitance_F"] - 1) < 0.05, ch
        assert abs(cal.offset_vm_V - a["adc_offset_vm_V"]) < 0.01
        assert abs(np.sqrt(cal.noise_var_v_V2) - a["adc_noise_v_V"]) < 0.01
        # the tick-integrated law fits better than the paper's backward difference
        assert cal.fit_percent > cal.fit_backward_difference_percent + 2


def test_measurement_model_matches_the_simulated_circuit(des):
    """V^m predicted by H x + D u from the true deflections and the measured V equals the
    measured V^m to within a fraction of its swing (noise-free sampling)."""
    tr = sine_record(30.0, noise=False)
    vm, v = readings_V(tr, des.adc_offsets_V)
    q = tr.truth["q_m"]
    for c, cal in enumerate(des.calibration):
        hq, d, var = measurement_model(cal)
        F = features(vm[:, c], v[:, c], des.u0_V, cal.tau1_s, ROBOT.period_s)
        # rebuild the D inputs from the features: V_k, V_{k-1}, V^m_{k-1}, dV1, dcb
        u = np.c_[v[1:, c], v[:-1, c], vm[:-1, c], F[:, 3], F[:, 4]]
        pred = hq * np.diff(q[:, c]) + u @ d
        err = (pred - vm[1:, c])[100:]
        assert np.sqrt(np.mean(err ** 2)) < 3 * np.sqrt(var), c       # within the noise model
        assert np.sqrt(np.mean(err ** 2)) < 0.02 * np.ptp(vm[:, c]), c


def test_kalman_gain_solves_the_filter_riccati_equation(des):
    for e in des.estimators:
        P = e.P
        S = e.H @ P @ e.H.T + e.N
        riccati = e.A @ (P - P @ e.H.T @ np.linalg.solve(S, e.H @ P)) @ e.A.T + e.W - P
        assert np.abs(riccati).max() < 1e-9 * np.abs(P).max()
        assert np.allclose(e.K, P @ e.H.T @ np.linalg.inv(S))
        assert np.max(np.abs(np.linalg.eigvals(e.error_dynamics))) < 1
        # the augmented rows copy the positions
        assert e.A[4, 0] == 1 and e.A[5, 2] == 1 and np.all(e.A[4:, 4:] == 0)


def _augmented(m):
    A = np.zeros((6, 6))
    A[:4, :4] = m.A
    A[4, 0] = A[5, 2] = -1.0
    A[4, 4] = A[5, 5] = 1.0
    B = np.zeros((6, 2))
    B[:4] = m.B
    return A, B


@pytest.fixture(scope="module")
def des_i(des):
    """The same design with integral action (k_i derived) on both actuators: the gains only."""
    return design(des.identification, replace(des.options, k_i=None, integral="both"),
                  des.reference_set, reuse=des)


def test_lqr_gain_solves_the_control_riccati_equation(des, des_i):
    m, c = des.models[0], des.controllers[0]
    assert not c.integral and des.options.k_i == 0.0     # the paper's law
    assert DesignOptions().k_i is None                   # the default: derived
    A, B, S = m.A, m.B, c.S
    G = np.linalg.solve(c.R + B.T @ S @ B, B.T @ S @ A)
    residual = A.T @ S @ A - S - A.T @ S @ B @ G + c.Q
    assert np.abs(residual).max() < 1e-8 * np.abs(S).max()
    assert np.allclose(c.L, G)
    assert np.all(np.abs(np.linalg.eigvals(A - B @ c.L)) < 1)
    u = c.law(np.full(2, 112.5), np.array([1e-3, 0, 0, 0]), np.zeros(4))
    assert np.all(u <= 225.0) and np.all(u >= 0.0)  # saturated to the drive range
    # with integral action (L, -L_i) is the gain of the model augmented by the integrated
    # position error, from its own Riccati solution
    c = des_i.controllers[0]
    assert c.integral and des_i.tuning["sources"]["k_i"] == "derived"
    A, B = _augmented(m)
    S = c.S
    G = np.linalg.solve(c.R + B.T @ S @ B, B.T @ S @ A)
    residual = A.T @ S @ A - S - A.T @ S @ B @ G + c.Q
    assert np.abs(residual).max() < 1e-8 * np.abs(S).max()
    assert np.allclose(c.L, G[:, :4]) and np.allclose(c.Li, -G[:, 4:])
    assert np.all(np.abs(np.linalg.eigvals(A - B @ G)) < 1)
    u = c.law(np.full(2, 112.5), np.array([1e-3, 0, 0, 0]), np.zeros(4), np.array([1e-3, 0]))
    assert np.all(u <= 225.0) and np.all(u >= 0.0)


def test_k_i_zero_is_the_papers_law_and_k_i_is_derived_from_the_closed_loop(des, des_i):
    m, o = des.models[0], des_i.options
    plain = design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=0.0)
    assert not plain.integral and plain.S.shape == (4, 4)
    L, _, _ = control.dlqr(m.A, m.B, plain.Q, plain.R)
    assert np.allclose(plain.L, L)
    # k_i = k_p / T_i^2, T_i the larger of twice the proportional loop's slowest time
    # constant and two strides of the fastest reference (ticks)
    from hamrgen.design.pipeline import INTEGRAL_STRIDES, INTEGRAL_TIME_RATIO, derived_k_i
    k_i, why = derived_k_i(des.identification, o.k_p, o.k_d, o.k_u, des.reference_set)
    tau = max(-1 / np.log(np.abs(np.linalg.eigvals(mm.A - mm.B @ design_controller(
        mm, o.k_p, o.k_d, o.k_u, 0.0, 225.0).L)).max()) for mm in des.models)
    t_i = max(INTEGRAL_TIME_RATIO * tau, INTEGRAL_STRIDES * 2500 / max(des.reference_set.freqs_Hz))
    assert why["integral_time_ticks"] == pytest.approx(t_i, rel=1e-3)
    assert k_i == pytest.approx(o.k_p / t_i ** 2) and o.k_i == pytest.approx(k_i)
    fast = replace(des.reference_set, freqs_Hz=(500.0,))   # the loop's floor binds
    assert derived_k_i(des.identification, o.k_p, o.k_d, o.k_u, fast)[1]["integral_time_ticks"] \
        == pytest.approx(INTEGRAL_TIME_RATIO * tau, rel=1e-3)
    with pytest.raises(DesignError, match="k_i"):
        design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=-1.0)


def test_integral_action_removes_a_constant_load_offset(des, des_i):
    """On the identified model with a constant force on the actuators (a stance load, as
    volts at the input), the proportional law leaves a steady position error, the law with
    integral action none."""
    m, c, o = des.models[0], des_i.controllers[0], des.options
    plain = design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=0.0)
    load_V = np.array([-20.0, 30.0])

    def steady_error(ctl, ticks=4000):
        x, z = np.zeros(4), np.zeros(2)
        for _ in range(ticks):
            e = -x
            u = e @ ctl.L.T + z @ ctl.Li.T
            z = z + e[[0, 2]]
            x = m.A @ x + m.B @ (u + load_V)
        return np.abs(x[[0, 2]])

    assert steady_error(plain).min() > 1e-6            # micrometres off
    assert steady_error(c).max() < 1e-3 * steady_error(plain).min()


def test_integral_action_on_the_lifts_alone_is_its_own_riccati_solution(des, des_i):
    """The default of ``integral``: the lifts (which carry the body) integrate, the swings
    do not. (L, -L_i[:, 1]) is the gain of the model augmented by the lift's integrated
    error alone; a constant load leaves the swing's offset and removes the lift's."""
    assert DesignOptions().integral == "lift"
    with pytest.raises(DesignError, match="integral"):
        DesignOptions(integral="swing")
    m, o = des.models[0], des_i.options
    c = design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=o.k_i, integrated=(1,))
    assert c.integrated == (1,) and np.all(c.Li[:, 0] == 0) and c.S.shape == (5, 5)
    A, B = _augmented(m)
    A, B = A[[0, 1, 2, 3, 5]][:, [0, 1, 2, 3, 5]], B[[0, 1, 2, 3, 5]]
    G = np.linalg.solve(c.R + B.T @ c.S @ B, B.T @ c.S @ A)
    residual = A.T @ c.S @ A - c.S - A.T @ c.S @ B @ G + c.Q
    assert np.abs(residual).max() < 1e-8 * np.abs(c.S).max()
    assert np.allclose(c.L, G[:, :4]) and np.allclose(c.Li[:, 1], -G[:, 4])
    load_V = np.array([-20.0, 30.0])
    off = []
    for ctl in (design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=0.0), c):
        x, z = np.zeros(4), np.zeros(2)
        for _ in range(4000):
            e = -x
            z = z + e[[0, 2]]
            x = m.A @ x + m.B @ (e @ ctl.L.T + z @ ctl.Li.T + load_V)
        off.append(np.abs(x[[0, 2]]))
    assert off[1][1] < 1e-3 * off[0][1]                      # the lift: no steady error
    assert off[1][0] > 0.3 * off[0][0] > 0                  # the swing: still off
    lift = design(des.identification, replace(des.options, k_i=o.k_i), des.reference_set,
                  reuse=des)
    assert all(ct.integrated == (1,) for ct in lift.controllers)
    with pytest.raises(DesignError, match="integrated"):
        design_controller(m, o.k_p, o.k_d, o.k_u, 0.0, 225.0, k_i=o.k_i, integrated=(2,))


def test_a_design_written_before_the_integral_option_keeps_what_its_gains_integrate(des_i, tmp_path):
    """Files from before ``integral`` have no such option: integral action then
    integrated both actuators, and the loaded design says so (its gains are what runs)."""
    path = tmp_path / "old.json"
    artifact.save(des_i, path)
    doc = json.loads(path.read_text())
    for opts in (doc["options"], doc["tuning"]["resolved"]):
        del opts["integral"]
    path.write_text(json.dumps(doc))
    back, _ = artifact.load(path)
    assert back.options.integral == "both"
    assert all(c.integrated == (0, 1) for c in back.controllers)


def test_design_errors_name_the_transmission_and_cause(des):
    m, cs, cl = des.models[1], des.calibration[2], des.calibration[3]
    with pytest.raises(DesignError, match="FR.*k_u"):
        design_controller(m, 1e10, 1e3, 0.0, 0, 225)
    with pytest.raises(DesignError, match="FR.*k_p"):
        design_controller(m, -1.0, 1e3, 1.0, 0, 225)
    with pytest.raises(DesignError, match="FR.*process_noise_scale"):
        design_estimator(m, cs, cl, 0.0)
    with pytest.raises(DesignError, match="FR.*not positive definite"):
        design_estimator(m, replace(cs, noise_var_vm_V2=0.0, noise_var_v_V2=0.0), cl)
    unstable = replace(m, A=m.A * 1.05)  # modes outside the unit circle ...
    blind = replace(cs, g1=1e12)          # ... and a swing channel that sees nothing
    blind_l = replace(cl, g1=1e12)
    with pytest.raises(DesignError, match="FR.*not detectable"):
        design_estimator(unstable, blind, blind_l)
    with pytest.raises(DesignError, match="FR.*(stabilis|stable)"):
        design_controller(replace(m, A=m.A * 1.05, B=m.B * 0), 1e10, 1e3, 1.0, 0, 225)


def test_reference_keys_parse_in_every_form_scripts_take():
    assert parse_reference_key("pronk-10Hz") == ("pronk", 10.0)
    assert parse_reference_key("trot-12.5") == ("trot", 12.5)
    assert parse_reference_key(" trot:30 ") == ("trot", 30.0)
    for bad in ("trotx", "gallop-10", "trot-", "trot-fast", "pronk-0Hz", "pronk--5", "pronk-nanHz"):
        with pytest.raises(DesignError, match="e.g. pronk-10Hz"):
            parse_reference_key(bad)


def test_references_follow_table_1(des):
    spec = GaitSpec("trot", 20.0, s1=70, s2=-50)
    ph = np.linspace(0, 1, 1001, endpoint=False)
    pl = leg_shape(spec, ph)
    ret = ph < 0.7
    speed = np.diff(pl[ret, 0]) / np.diff(ph[ret])
    assert np.allclose(speed, speed[0])                 # constant retraction speed
    assert pl[:, 1].min() == pytest.approx(-0.5, abs=1e-3)  # S2 = -50 % A_L
    ref = build_reference(ROBOT, spec)
    assert ref.phase_offsets == (0.0, 0.5, 0.5, 0.0)     # diagonal pairs
    assert np.abs(ref.x_ref[:, :, 0]).max() == pytest.approx(175e-6, rel=0.06)
    pronk = build_reference(ROBOT, GaitSpec("pronk", 20.0, s3=35))
    assert pronk.phase_offsets == (0.0,) * 4
    with pytest.raises(UserError, match="outside the actuator range"):
        build_reference(ROBOT, GaitSpec("trot", 20.0, amplitude_swing_m=230e-6))
    # stance: the foot is low and moves backwards (retraction), swing phase it returns high
    xz = ref.leg_xz_m[0]
    n = xz.shape[0]
    stance = slice(int(0.1 * n), int(0.6 * n))
    assert np.all(np.diff(xz[stance, 0]) < 0)
    assert xz[stance, 1].mean() < 0 < xz[int(0.85 * n), 1]
    with pytest.raises(UserError, match="s1 = "):
        build_reference(ROBOT, GaitSpec("trot", 20.0, s1=5))


def test_float_loop_estimator_and_controller_at_20_Hz(des):
    e = estimator_validation(des, (20.0,))
    assert e["air"]["20"]["swing"] < 10 and e["air"]["20"]["lift"] < 10
    assert e["contact"]["20"]["swing"] < 10 and e["contact"]["20"]["lift"] < 16
    r = run_experiment(des, 20.0, False, "trot")
    e_cont = cycle_metric(r.q_hat, r.q_ref, r.q_ref, r.t_s, 20.0)
    e_track = cycle_metric(r.q, r.q_ref, r.q_ref, r.t_s, 20.0)
    assert e_cont.max() < 15 and e_track.max() < 15
    assert np.all(r.dac >= 0) and np.all(r.dac <= 4095)
    # and feedback matters: without it the true tracking is worse
    assert e_track.max() < 0.95 * feedforward_only_track(des)


def feedforward_only_track(des):
    r = run_experiment(des, 20.0, False, "trot", feedback=False)
    return cycle_metric(r.q, r.q_ref, r.q_ref, r.t_s, 20.0).max()


def test_identified_model_is_as_good_as_the_plants_own_linearisation(des):
    """Free-run fits on 150 um sines at 10-50 Hz: the identified model stays within 5 points
    of the plant's V-input linearisation (the best a linear model can be near rest), and
    its modes within 1.5 % of that linearisation's. At 30 Hz both are below 80 %: the
    flexures' cubic stiffening drives the 87-96 Hz modes at 3 x 30 Hz (docs/design.md,
    "How good the linear model is"); elsewhere the identified model fits >= 80 %."""
    rep = identification_report(des.identification, None, freqs_Hz=(10.0, 20.0, 30.0, 40.0, 50.0))
    for leg, e in rep.items():
        for f, ident in e["sine_fit_percent"].items():
            lin = e["linearisation_fit_percent"][f]
            for state in ident:
                assert ident[state] >= lin[state] - 5, (leg, f, state, ident[state], lin[state])
            if f != "30":
                assert min(ident.values()) >= 80, (leg, f, ident)
    for m, local in zip(des.models, linearised_models(des.identification, ROBOT)):
        got, ref = np.array(m.modes()), np.array(local.modes())
        assert np.allclose(got[:, 0], ref[:, 0], rtol=0.015), (m.leg, got, ref)


def test_design_file_roundtrip_is_byte_identical_and_loads_statespace(des, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    artifact.save(des, a)
    back, _ = artifact.load(a)
    artifact.save(back, b)
    assert a.read_bytes() == b.read_bytes()
    ss = back.identification.statespace("RL")
    assert isinstance(ss, control.StateSpace) and ss.dt == pytest.approx(4e-4)
    assert np.allclose(ss.A, des.models[2].A)
    est = back.estimator_statespace("FL")
    assert est.nstates == 6 and est.ninputs == 12 and est.noutputs == 2


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.update(format="hamrgen.design/0"), "is not 'hamrgen.design/1'"),
    (lambda d: d.pop("estimators"), "incomplete or corrupted"),
    (lambda d: d["robot"].update(toml_sha256="0" * 64), "does not match its hash"),
])
def test_bad_design_files(des, tmp_path, edit, words):
    p = tmp_path / "d.json"
    artifact.save(des, p)
    doc = json.loads(p.read_text())
    edit(doc)
    p.write_text(json.dumps(doc))
    with pytest.raises(artifact.DesignFileError, match=words):
        artifact.load(p)
    p.write_text("{ not json")
    with pytest.raises(artifact.DesignFileError, match="not a readable"):
        artifact.load(p)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "hamrgen", *args], capture_output=True,
                          text=True, cwd=REPO)


def _rig_files(tmp_path):
    """A lab's recordings: a rest record and an excited record with truth."""

    rest = record_drive(ROBOT, np.full((1000, 8), 112.5), seed=2)
    exc = record_drive(ROBOT, identification_drive(ROBOT, 4.0, seed=3), seed=3)
    paths = [tmp_path / "rest.npz", tmp_path / "exc.npz"]
    trajectory.save(rest, paths[0])
    trajectory.save(exc, paths[1])
    return paths, exc


def test_identify_from_recorded_data_and_its_errors(tmp_path):
    (rest, exc_path), exc = _rig_files(tmp_path)
    out = tmp_path / "id.json"
    proc = cli("identify", "--data", str(rest), "--data", str(exc_path), "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    d, rep = artifact.load(out)
    fits = rep["identification"]["FL"]["validation_fit_percent"]
    assert min(fits.values()) > 80
    # bad data: each a clear error, exit 2, no design file
    bad = tmp_path / "bad.npz"
    short = replace(exc, t_s=exc.t_s[:500], dac_counts=exc.dac_counts[:500],
                    adc_vm_counts=exc.adc_vm_counts[:500], adc_v_counts=exc.adc_v_counts[:500],
                    truth={k: v[:500] for k, v in exc.truth.items()})
    nonfinite = replace(exc, truth={**exc.truth, "q_m": np.where(np.arange(exc.n_ticks)[:, None] == 7,
                                                                  np.nan, exc.truth["q_m"])})

    same = identification_drive(ROBOT, 2.0, seed=3)
    same[:, 1::2] = same[:, 0::2]  # swing and lift driven alike: inputs collinear
    one_input = record_drive(ROBOT, same, seed=3)
    cases = [(short, "too short"), (nonfinite, "non-finite"), (one_input, "do not excite")]
    for traj, words in cases:
        trajectory.save(traj, bad)
        o = tmp_path / "x.json"
        proc = cli("identify", "--data", str(rest), "--data", str(bad), "--out", str(o))
        assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert not o.exists()
    proc = cli("identify", "--data", str(exc_path), "--out", str(tmp_path / "y.json"))
    assert proc.returncode == 2 and "no rest record" in proc.stderr


def test_identify_rejects_data_without_enough_excitation(tmp_path):
    rest = record_drive(ROBOT, np.full((1000, 8), 112.5), seed=2)
    t = np.arange(10000) / 2500
    flat = record_drive(ROBOT, 112.5 + 20 * np.sin(2 * np.pi * 20 * t)[:, None] * np.ones(8), seed=3)
    trajectory.save(rest, tmp_path / "r.npz")
    trajectory.save(flat, tmp_path / "f.npz")
    proc = cli("identify", "--data", str(tmp_path / "r.npz"), "--data", str(tmp_path / "f.npz"),
               "--out", str(tmp_path / "x.json"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "excite" in proc.stderr, proc.stderr
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize("args, words", [
    (["reference", "--gait", "trot", "--freq", "20", "--s3", "40", "--out", "r.png"], "--s3"),
    (["reference", "--gait", "walk", "--freq", "20", "--out", "r.png"], "invalid choice"),
    (["design", "--k-p", "-1", "--out", "d.json"], "--k-p"),
    (["design", "--k-i", "-1", "--out", "d.json"], "--k-i -1: must be a number >= 0"),
    (["design", "--k-i", "lots", "--out", "d.json"], "--k-i lots: give a number >= 0"),
    (["design", "--out", "d.txt"], ".json"),
    (["design", "--stop-guard-refs", "pronk-10", "--out", "d.json"],
     "--stop-guard-refs pronk-10: give --stop-guard lift (or both) with it"),
    (["design", "--stop-guard", "off", "--stop-guard-refs", "pronk-10", "--out", "d.json"],
     "--stop-guard-refs pronk-10: give --stop-guard lift (or both) with it"),
    (["build", "--stop-guard", "lift", "--stop-guard-refs", "pronk-10,gallop-10", "--out", "b.json"],
     "--stop-guard-refs: reference 'gallop-10'"),
    (["build", "--stop-guard", "lift", "--stop-guard-refs", "pronk-15Hz", "--out", "b.json"],
     "--stop-guard-refs: pronk-15Hz is not among the design's references: give some of trot-10Hz"),
])
def test_cli_bad_input(tmp_path, args, words):
    args = [str(tmp_path / a) if a.endswith((".png", ".json", ".txt")) else a for a in args]
    proc = cli(*args)
    assert proc.returncode == 2 and words in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_reference_outside_actuator_range(tmp_path, hamr_text):
    robot = tmp_path / "short-stops.toml"
    robot.write_text(hamr_text.replace("hard_stop_m = 2.0e-4", "hard_stop_m = 1.5e-4"))
    out = tmp_path / "r.png"
    proc = cli("reference", "--robot", str(robot), "--gait", "trot", "--freq", "20", "--out", str(out))
    assert proc.returncode == 2 and "outside the actuator range" in proc.stderr, proc.stderr
    assert not out.exists()


def test_cli_reference_plots(tmp_path):
    proc = cli("reference", "--gait", "pronk", "--freq", "30", "--s1", "50", "--s3", "80",
               "--out", str(tmp_path / "p.png"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def _identify_then_design_k_p(runner, tmp_path):
    """`identify`, then `design --k-p 2e11` on its file, with ``runner`` (in-process or a
    subprocess): the design reuses the identification (no new records, the same model)
    and takes the new gain. Returns both designs."""
    out = tmp_path / "d.json"
    proc = runner("identify", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    first, _ = artifact.load(out)
    assert first.references == {}
    proc = runner("design", "--out", str(out), "--k-p", "2e11")
    assert proc.returncode == 0, proc.stderr
    assert "reusing the calibration and models" in proc.stderr
    assert "recording" not in proc.stderr
    second, _ = artifact.load(out)
    assert np.array_equal(second.models[0].A, first.models[0].A)
    assert second.options.k_p == 2e11
    return first, second


def test_cli_design_reuses_identification_on_one_reference(tmp_path, monkeypatch):
    """The default run's version of the slow test below: `identify` then `design --k-p`
    in-process, with the CLI's default reference set (10 references, ~40 s of
    feed-forward solves) narrowed to trot 30 Hz; the reuse branch is the same."""
    from hamrgen import api   # the CLI's handlers import the API's design on use
    one = ReferenceSet(gaits=("trot",), freqs_Hz=(30.0,))
    real = api.design
    monkeypatch.setattr(api, "design", lambda ident, opts, rs, *a, **k: real(
        ident, opts, one if rs == ReferenceSet() else rs, *a, **k))
    first, second = _identify_then_design_k_p(run_main, tmp_path)
    assert second.robot.text == first.robot.text
    assert set(second.references) == {"trot-30Hz"}


@pytest.mark.slow
def test_cli_design_reuses_identification_when_a_gain_changes(tmp_path):
    """Two CLI processes, the default 10 references (~60-100 s): slow."""
    _, second = _identify_then_design_k_p(cli, tmp_path)
    assert set(second.references) == {f"{g}-{f}Hz" for g in ("trot", "pronk") for f in (10, 20, 30, 40, 50)}


def test_build_reuse_is_keyed_on_what_each_stage_reads(des, tmp_path, monkeypatch):
    """A gain redesigns on the stored identification; the seed re-identifies."""
    paths = build.BuildPaths(tmp_path)
    artifact.save(des, paths.design, {"identification": {"FL": {}}})

    class Reidentified(Exception):
        pass

    def no_records(*args, **kwargs):
        raise Reidentified

    from hamrgen import workspace   # where the build's stages find or make the design
    monkeypatch.setattr(workspace, "simulated_records", no_records)
    same = des.identification.options
    got, _, how = build.stage_design(des.robot, same, des.requested, des.reference_set, paths, print)
    assert how == "reused"
    gain = replace(des.options, k_p=2e11)  # every option given: no search
    got, _, how = build.stage_design(des.robot, same, gain, des.reference_set, paths, print)
    assert how == "redesigned" and got.options.k_p == 2e11
    assert np.array_equal(got.models[0].A, des.models[0].A)
    assert not np.array_equal(got.controllers[0].L, des.controllers[0].L)
    with pytest.raises(Reidentified):
        build.stage_design(des.robot, replace(same, seed=same.seed + 1), gain, des.reference_set,
                           paths, print)


def test_a_redesign_names_what_changed(des):
    """A build folder whose stored design was asked for other options (or a default that
    has changed since) says which, with the old and new values, before it redesigns."""
    from hamrgen.workspace import changed_options
    asked = des.requested or des.options
    text = changed_options(des, replace(asked, k_p=2.0, stop_guard="off"),
                           replace(des.reference_set, s1=55.0))
    assert "k_p" in text and "-> 2.0" in text and "stop_guard" in text
    assert "references: s1" in text and "-> 55.0" in text
    assert "learning" not in text     # an option left alone is not named
