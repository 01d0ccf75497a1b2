"""The body's weight on the stance legs, from the description (hamrgen.design.stance;
docs/design.md, "The body's weight on the stance legs"): how much the legs down carry, which
leg, on which actuator and in volts; and the verdict's drive figure that uses it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import set_key

from hamrgen.design.references import GaitSpec, Kinematics, build_reference, leg_shape
from hamrgen.design.stance import stance_forces_N, stance_load_V
from hamrgen.plant.mjcf import total_mass_kg
from hamrgen.robot.load import load, parse

N = 250


@pytest.fixture(scope="module")
def robot():
    return load()


@pytest.mark.parametrize("gait,freq", [("trot", 10.0), ("pronk", 30.0)])
def test_the_legs_down_carry_the_weight_over_a_stride_and_no_leg_in_the_air_carries(robot, gait, freq):
    ref = build_reference(robot, GaitSpec(gait, freq))
    f = stance_forces_N(robot, ref, N)
    weight = total_mass_kg(robot) * 9.81
    # momentum balance: the feet's vertical forces average m g over a periodic stride
    assert f.mean(axis=1).sum() == pytest.approx(weight, rel=1e-9)
    for i in range(4):
        up = leg_shape(ref.spec, np.arange(N) / N)[:, 1] > 1e-9
        assert up.any() and np.all(f[i, up] == 0.0)
    if gait == "trot":   # a diagonal pair alone carries the weight in halves (centred CoM)
        assert f.max() == pytest.approx(weight / 2, rel=1e-9)
    else:                # the pronk's four legs down share what the flight does not carry
        down = (f[0] > 0).mean()
        assert f.max() == pytest.approx(weight / 4 / down, rel=1e-9)


def test_a_centre_of_mass_forward_puts_the_weight_on_the_front_legs(hamr_text):
    ahead = parse(set_key(hamr_text, "body", "chassis_com_m", "[3.0e-3, 0.0, -0.38e-3]"), "ahead")
    ref = build_reference(ahead, GaitSpec("pronk", 10.0))
    f = stance_forces_N(ahead, ref, N).max(axis=1)
    front, rear = f[:2], f[2:]                       # FL, FR, RL, RR
    assert np.all(front > 1.2 * rear)
    assert f.sum() * (stance_forces_N(ahead, ref, N)[0] > 0).mean() == pytest.approx(
        total_mass_kg(ahead) * 9.81, rel=1e-9)


def test_the_load_is_the_vertical_force_through_the_leg_jacobian_and_the_calibrated_coupling(
        robot, default_ident):
    ref = build_reference(robot, GaitSpec("trot", 10.0))
    loads = stance_load_V(robot, default_ident, ref, N)
    f = stance_forces_N(robot, ref, N)
    k = int(np.argmax(f[2]))                         # RL, mid-stance
    q = ref.stride_ticks(2, N)[k, [0, 2]]
    jac = Kinematics(robot, "RL").jacobian(q)
    alpha = [c.alpha_m_per_s_per_A for c in default_ident.leg_calibration(2)]
    assert loads[2][k] == pytest.approx(jac[1] * f[2, k] * np.array(alpha), rel=1e-12)
    # the lift carries it: tens of volts (c0 ~ 1.4 mN/V, a transmission ratio ~14); the swing
    # only through the leg's coupling
    assert 20.0 < loads[2][k, 1] < 60.0 and abs(loads[2][k, 0]) < 0.1 * loads[2][k, 1]
    assert np.all(loads[2][f[2] == 0] == 0.0)


def test_the_verdict_says_whether_the_drive_can_carry_the_body_at_the_reference():
    from hamrgen.report.build import _running_robot_limit
    entry = {"use": 0.75, "channel": "RL.lift", "by_actuator": {"lift": {
        "use": 0.75, "channel": "RL.lift", "with_weight": 1.18, "with_weight_channel": "RR.lift"}}}
    line = _running_robot_limit(["E_cont.whole.pronk.30Hz.lift"], "pronk", "30", "lift",
                                {"pronk-30Hz": entry})
    assert line == ("E_cont.whole.pronk.30Hz.lift: limited by the drive, carrying the body's "
                    "weight in stance at the reference pronk-30Hz would take RR.lift to 118 % of "
                    "the range about u_0 (the feed-forward alone: 75 %)")
    entry["by_actuator"]["lift"]["with_weight"] = 1.004          # not printed as 100 %
    assert "would take RR.lift to 100.4 % of the range" in _running_robot_limit(
        ["E_cont.whole.pronk.30Hz.lift"], "pronk", "30", "lift", {"pronk-30Hz": entry})
    entry["by_actuator"]["lift"]["with_weight"] = 0.8
    line = _running_robot_limit(["E_cont.whole.pronk.30Hz.lift"], "pronk", "30", "lift",
                                {"pronk-30Hz": entry})
    assert "no physical limit met (the feed-forward of pronk-30Hz uses 75 % of the drive range, " \
           "80 % with the body's weight carried in stance): a shortfall of the controller" in line


def test_the_design_reports_the_drive_with_the_weight_carried_per_reference():
    from hamrgen.checks.fuzz import load_design
    from hamrgen.design.pipeline import drive_limit
    des = load_design(Path(__file__).parent / "data" / "design-trot30.json.gz")
    lift = drive_limit(des)["per_reference"]["trot-30Hz"]["by_actuator"]["lift"]
    # the trot's lifts can carry the body: its stance commands sit below u_0 with room to spare
    assert 0.5 < lift["with_weight"] < 1.0
    assert lift["with_weight_channel"].endswith(".lift")
