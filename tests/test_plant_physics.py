"""Physics checks of the nonlinear transmission plant (issue: Foundation)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hamrgen.plant.from_robot import robot_params, transmission_params
from hamrgen.plant.linearize import equilibrium, resonances
from hamrgen.plant.params import PARAM_INDEX, STATE_INDEX
from hamrgen.plant.transmission import expressions, tick_function
from hamrgen.robot.load import load
from hamrgen.plant.drives import sine_gains, small_signal_drive_V
from hamrgen.plant.rig import RobotPlant, TransmissionPlant

ROBOT = load()
PERIOD = ROBOT.period_s
SUBSTEPS = ROBOT.data["loop"]["plant_substeps"]


@pytest.mark.parametrize("leg", ROBOT.legs)
def test_resonances_of_every_default_transmission_in_80_to_110_Hz(leg):
    modes = resonances(transmission_params(ROBOT, leg))
    assert len(modes) == 2, modes
    for m in modes:
        assert 80.0 <= m.freq_Hz <= 110.0, (leg, m)
        assert 0.0 < m.damping < 0.3, (leg, m)


def test_legs_differ_by_a_few_percent():
    f = np.array([[m.freq_Hz for m in resonances(p)] for p in robot_params(ROBOT)])
    spread = (f.max(axis=0) - f.min(axis=0)) / f.mean(axis=0)
    assert np.all(spread > 0.003) and np.all(spread < 0.1), spread


def test_gain_depends_on_amplitude_by_at_least_3_percent():
    p = robot_params(ROBOT)
    worst = 0.0
    for f in (10.0, 30.0, 50.0):
        v_small = small_signal_drive_V(p, f, 30e-6)
        v_big = small_signal_drive_V(p, f, 150e-6)
        g, amp = sine_gains(np.concatenate([p, p]), PERIOD, SUBSTEPS, f,
                            np.concatenate([v_small, v_big]))
        assert np.allclose(amp[:4], 30e-6, rtol=0.05) and np.allclose(amp[4:], 150e-6, rtol=0.08)
        worst = max(worst, float(np.max(np.abs(g[4:] / g[:4] - 1))))
    assert worst >= 0.03, worst


def test_leg_tip_map_is_visibly_nonlinear():
    """Over the +-0.15 mm square of actuator deflections the leg-tip map (l^x, l^z) departs
    from its best affine fit by percent of the travel, and its local ratios vary >10 %."""
    e = expressions()
    tip = ca.Function("tip", [e.x, e.p], [e.leg_xz_m])
    p = transmission_params(ROBOT, "FL")
    g = np.linspace(-150e-6, 150e-6, 21)
    qs, ql = np.meshgrid(g, g)  # rows: q_l, columns: q_s
    x = np.zeros((10, qs.size))
    x[STATE_INDEX["q_swing_m"]], x[STATE_INDEX["q_lift_m"]] = qs.ravel(), ql.ravel()
    y = np.asarray(tip(x, p))
    basis = np.c_[qs.ravel(), ql.ravel(), np.ones(qs.size)]
    for axis, min_residual, along in ((0, 0.02, 1), (1, 0.05, 0)):
        coef, *_ = np.linalg.lstsq(basis, y[axis], rcond=None)
        residual = np.abs(y[axis] - basis @ coef).max() / np.ptp(y[axis])
        assert residual > min_residual, (axis, residual)
        ratio = np.gradient(y[axis].reshape(qs.shape), g, g)[along]  # d l^x/dq_s, d l^z/dq_l
        assert np.ptp(ratio) / np.abs(ratio).mean() > 0.10, axis


def test_free_response_at_u0_decays():
    p = robot_params(ROBOT)
    plant = TransmissionPlant(p, PERIOD, SUBSTEPS)
    x0 = plant.x0.copy()
    x0[:, STATE_INDEX["q_swing_m"]] += 100e-6
    x0[:, STATE_INDEX["qdot_lift_m_per_s"]] += 0.05
    plant.reset(x0)
    u0 = 0.5 * p[:, [PARAM_INDEX["bias_V"]] * 2]
    q = np.array([plant.step(u0)[:, [0, 2]].copy() for _ in range(250)])  # 100 ms
    first = np.abs(q[:25] - plant.x0[:, [0, 2]]).max()
    last = np.abs(q[-25:] - plant.x0[:, [0, 2]]).max()
    assert last < 0.02 * first, (first, last)
    # the envelope falls cycle by cycle (10.6 ms per cycle at ~94 Hz)
    peaks = [np.abs(q[i:i + 26]).max() for i in range(0, 225, 26)]
    assert all(b < a for a, b in zip(peaks, peaks[1:])), peaks


def test_energy_balance_of_one_driven_cycle_closes():
    """Electrical energy in = dissipated + change in stored energy, over one 30 Hz cycle.

    Tolerance: 1e-4 of the energy dissipated in the cycle (RK4 truncation only; the energy
    flows are integrated as quadratures by the same steps as the state).
    """
    e = expressions()
    audit = tick_function(PERIOD, SUBSTEPS, audit=True)
    energy = ca.Function("E", [e.x, e.p], [e.energy_J])
    p = transmission_params(ROBOT, "FR")
    x = np.concatenate([equilibrium(p), [0.0, 0.0]])
    u0, f = 0.5 * ROBOT.data["drive"]["bias_V"], 30.0
    n = int(round(1 / f / PERIOD))
    v = small_signal_drive_V(p[None], f, 120e-6)[0]
    for k in range(3 * n):  # two cycles to settle, the third is audited
        if k == 2 * n:
            x[-2:] = 0.0
            e0 = float(energy(x[:10], p))
        t = k * PERIOD
        cmd = u0 + v * np.sin(2 * np.pi * f * t + np.array([0.0, np.pi / 2]))
        x = np.asarray(audit(x, cmd, p)).ravel()
    e_in, e_diss = x[-2], x[-1]
    d_stored = float(energy(x[:10], p)) - e0
    assert e_diss > 0 and abs(x[0]) < 2e-4
    residual = e_in - e_diss - d_stored
    assert abs(residual) < 1e-4 * e_diss, (e_in, e_diss, d_stored, residual)


def test_motional_current_recovered_from_adc_within_quantisation():
    """The sensor law i_m = (V^m - V)/R_s - C(V) dV/dt - G(V) V - i_1 = qdot/alpha holds in
    the simulated circuit: recomputed from noise-free ADC counts with the plant's true
    C(V), G(V), dielectric branch and amplifier lag, it recovers the motion to within what
    the ADC's quantisation allows.

    The law is integrated over each tick (charge form) so that no derivative of a sampled
    signal is needed: alpha * int i_m dt = q_{k+1} - q_k. The DAC steps at the sample
    instants; the amplifier's first-order response to each step is integrated exactly.
    """
    plant = RobotPlant(ROBOT, noise=False)
    el = plant.electronics
    d = ROBOT.data["legs"]["FL"]["swing"]
    vb = ROBOT.data["drive"]["bias_V"]
    tau = 1.0 / (2 * np.pi * ROBOT.data["drive"]["amplifier_bandwidth_Hz"])
    f, n, h = 40.0, 500, PERIOD
    amp = small_signal_drive_V(plant.params[:1], f, 120e-6)[0, 0]
    vm_c, v_c, q, cmd_V = [], [], [], []
    s = plant.reset()
    for k in range(n):
        cmd = np.full((1, 8), vb / 2)
        cmd[0, 0] += amp * np.sin(2 * np.pi * f * k * h)
        dac = el.volts_to_dac(cmd)
        vm_c.append(s.vm_counts[0, 0])
        v_c.append(s.v_counts[0, 0])
        q.append(plant.truth().q_m[0, 0])
        cmd_V.append(float(el.dac_to_volts(dac)[0, 0]))
        s = plant.step(dac)
    lsb = float(el.adc_lsb_V[0, 0])
    vm = np.array(vm_c) * lsb - d["adc_offset_vm_V"]
    v = np.array(v_c) * lsb - d["adc_offset_v_V"]
    vc, q = np.array(cmd_V), np.array(q)
    rs, cap, kc = d["shunt_ohm"], d["capacitance_F"], d["capacitance_voltage_coeff"]
    c1, r1 = d["dielectric_capacitance_F"], d["dielectric_resistance_ohm"]
    decay = 1 - np.exp(-h / tau)
    # int (V^m - V)/R_s over tick k: exact amplifier response, trapezoid for V
    q_shunt = (vc[:-1] * h + (vm[:-1] - vc[:-1]) * tau * decay - h * (v[:-1] + v[1:]) / 2) / rs
    sv = 2 / vb
    charge = lambda u: cap * (u + kc * (sv * u - 1) ** 3 / (3 * sv))  # int_0^u C(V) dV  # noqa: E731
    q_cap = charge(v[1:]) - charge(v[:-1])
    vmid = (v[1:] + v[:-1]) / 2
    q_leak = h * vmid * (1 + d["leakage_voltage_coeff"] * (2 * vmid / vb - 1) ** 2) / d["leakage_ohm"]
    v1 = np.empty_like(v)  # dielectric branch, exact for V linear over each tick
    v1[0] = v[0]
    a = np.exp(-h / (r1 * c1))
    for k in range(1, len(v)):
        slope = (v[k] - v[k - 1]) / h
        v1[k] = v[k] - slope * r1 * c1 + (v1[k - 1] - v[k - 1] + slope * r1 * c1) * a
    q_branch = c1 * np.diff(v1)
    alpha = 1.0 / (2 * d["force_per_volt_N_per_V"])
    dq_rec = alpha * (q_shunt - q_cap - q_leak - q_branch)
    err = np.abs(dq_rec - np.diff(q))[100:]  # after the branch estimate's start-up
    c_max = cap * (1 + abs(kc))
    # half an LSB on each of the samples entering each term, propagated
    bound = alpha * lsb * (c_max + h / rs + tau * decay / (2 * rs) + h / d["leakage_ohm"] + c1)
    print(f"max |error| {err.max() * 1e6:.3f} um per tick, quantisation bound {bound * 1e6:.3f} um")
    assert err.max() <= bound, (err.max(), bound)
    assert np.abs(np.diff(q)).max() > 10 * bound  # the check is not vacuous


def test_contact_limits_lift_and_friction_changes_swing():
    f = 20.0
    runs = {}
    for contact in (False, True):
        plant = RobotPlant(ROBOT, contact=contact, noise=False)
        el = plant.electronics
        amp = small_signal_drive_V(plant.params, f, 120e-6).reshape(1, 8)
        phase = np.tile([0.0, np.pi / 2], 4)
        plant.reset()
        z, qs, fz = [], [], []
        for k in range(int(3 / f / PERIOD)):
            v = ROBOT.data["drive"]["bias_V"] / 2 + amp * np.sin(2 * np.pi * f * k * PERIOD + phase)
            plant.step(el.volts_to_dac(v))
            tr = plant.truth()
            z.append(tr.leg_xz_m[0, :, 1].copy())
            qs.append(tr.q_m[0, 0::2].copy())
            fz.append(tr.contact_force_N[0, :, 2].copy())
        runs[contact] = np.array(z), np.array(qs), np.array(fz)
    z_air, qs_air, fz_air = runs[False]
    z_gnd, qs_gnd, fz_gnd = runs[True]
    assert z_air.min() < -1.0e-3 and np.all(fz_air == 0)
    assert z_gnd.min() > -0.1e-3, z_gnd.min()       # stopped at the surface
    assert fz_gnd.max() > 1e-3 and fz_gnd.min() >= 0  # unilateral, pushes up
    rms = np.sqrt(np.mean((qs_gnd - qs_air) ** 2)) / np.ptp(qs_air)
    assert rms > 0.03, rms                            # swing changed through friction
