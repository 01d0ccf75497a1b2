"""The Plant protocol both simulated robots satisfy, and the one factory that builds them."""

from __future__ import annotations

import numpy as np
import pytest

from hamrgen.plant.base import AdcSample, Plant, PlantTruth
from hamrgen.plant.factory import PLANT_KINDS, make_plant
from hamrgen.plant.rig import RobotPlant
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.robot.load import load
from hamrgen.robot.shape import N_CHANNELS, N_LEGS

ROBOT = load()
#: the protocol's members: its methods and properties, and its declared attributes
MEMBERS = sorted({n for n in vars(Plant) if not n.startswith("_")} | set(Plant.__annotations__))


@pytest.fixture(scope="module")
def plants() -> dict[str, Plant]:
    return {kind: make_plant(ROBOT, kind, seed=3) for kind in PLANT_KINDS}


def test_the_factory_builds_each_kind_and_both_satisfy_the_protocol(plants):
    assert type(plants["rig"]) is RobotPlant and type(plants["whole"]) is WholeRobotPlant
    assert {"period_s", "electronics", "last_sample", "reset", "step", "truth", "native_interface",
            "advance_native"} <= set(MEMBERS)
    for kind, plant in plants.items():
        assert isinstance(plant, Plant), kind
        missing = [m for m in MEMBERS if not hasattr(plant, m)]
        assert not missing, f"{kind} lacks {missing}"
        # the firmware-facing interface, one tick of it
        s0 = plant.reset()
        assert isinstance(s0, AdcSample) and s0.vm_counts.shape == (plant.batch, N_CHANNELS)
        assert plant.tick == 0 and plant.last_sample is s0
        s1 = plant.step(plant.rest_dac())
        assert plant.tick == 1 and plant.time_s == pytest.approx(plant.period_s)
        assert plant.last_sample is s1 and s1.v_counts.shape == (plant.batch, N_CHANNELS)
        truth = plant.truth()
        assert isinstance(truth, PlantTruth), kind
        assert truth.q_m.shape == (plant.batch, N_CHANNELS)
        assert truth.leg_xz_m.shape == (plant.batch, N_LEGS, 2)
        assert plant.params.shape[0] == N_LEGS * plant.batch


def test_something_without_the_interface_is_no_plant():
    class HalfPlant:
        period_s = 1e-3

        def step(self, dac_counts):
            return None

    assert not isinstance(HalfPlant(), Plant)


def test_the_factory_passes_its_arguments_through():
    rig = make_plant([ROBOT, ROBOT], "rig", contact=[False, True], seed=7, noise=False)
    assert rig.batch == 2 and rig.noise is False and rig.seed == 7
    same = RobotPlant([ROBOT, ROBOT], contact=[False, True], seed=7, noise=False)
    dac = rig.rest_dac()
    np.testing.assert_array_equal(rig.step(dac).vm_counts, same.step(dac).vm_counts)
    assert make_plant(ROBOT, batch=3).batch == 3            # the rig is the default kind
    whole = make_plant(ROBOT, "whole", seed=5, noise=False, floating=False, native=False)
    assert whole.seed == 5 and whole.noise is False and whole.floating is False


@pytest.mark.parametrize("kind, kw, message", [
    ("legless", {}, "unknown plant kind 'legless': make_plant builds 'rig' or 'whole'"),
    ("", {}, "unknown plant kind ''"),
    ("rig", {"floating": False}, "the rig plant takes no floating"),
    ("whole", {"batch": 2}, "simulates one robot, not batch=2"),
    ("whole", {"contact": False}, "always stands on its floor"),
])
def test_the_factory_refuses_what_it_cannot_build(kind, kw, message):
    with pytest.raises(ValueError, match=message):
        make_plant(ROBOT, kind, **kw)


def test_the_whole_robot_is_one_robot():
    with pytest.raises(ValueError, match="pass a Robot, not a sequence"):
        make_plant([ROBOT, ROBOT], "whole")
