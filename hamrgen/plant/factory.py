"""The one place a plant is built: :func:`make_plant` (a :class:`~hamrgen.plant.base.Plant`
of a kind, ``"rig"`` or ``"whole"``).

The code that drives a plant (``plant/record.py``, ``plant/body_modes.py``, the SIL's
experiments and validation, the whole robot's run) builds it here, so a new plant is one
more kind in this function.
"""

from __future__ import annotations

from typing import Any, Literal, Sequence, overload

import numpy as np

from hamrgen.plant.base import Plant
from hamrgen.plant.rig import RobotPlant
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.robot.load import Robot

#: the plants :func:`make_plant` builds
PLANT_KINDS = ("rig", "whole")


@overload
def make_plant(robot: Robot | Sequence[Robot], kind: Literal["rig"] = ..., *,
               batch: int | None = ..., contact: bool | Sequence[bool] | None = ...,
               seed: int = ..., noise: bool = ...) -> RobotPlant: ...


@overload
def make_plant(robot: Robot, kind: Literal["whole"], *, batch: int | None = ...,
               contact: bool | Sequence[bool] | None = ..., seed: int = ..., noise: bool = ...,
               **options: Any) -> WholeRobotPlant: ...


def make_plant(robot: Robot | Sequence[Robot], kind: str = "rig", *, batch: int | None = None,
               contact: bool | Sequence[bool] | None = None, seed: int = 0, noise: bool = True,
               **options: Any) -> Plant:
    """A plant of ``kind`` simulating ``robot``.

    ``"rig"``: :class:`~hamrgen.plant.rig.RobotPlant`, ``batch`` robots (or one per Robot of
    a sequence), ``contact`` with the single-leg surface per robot (default off).
    ``"whole"``: :class:`~hamrgen.plant.whole_robot.WholeRobotPlant`, one robot on the floor
    of its ``[arena]``: ``batch`` 1 (or None), ``contact`` on (or None); ``options`` are its
    own (``floating``, ``chassis_z_m``, ``drop_height_m``, ``arena``, ``params``,
    ``native``). ``seed`` and ``noise``: the ADC noise's generator and whether it is drawn.
    """
    if kind == "rig":
        if options:
            raise ValueError(f"the rig plant takes no {', '.join(sorted(options))} (options of "
                             "the whole robot's plant, kind='whole')")
        return RobotPlant(robot, batch=batch, contact=False if contact is None else contact,
                          seed=seed, noise=noise)
    if kind == "whole":
        if not isinstance(robot, Robot):
            raise ValueError("the whole-robot plant simulates one robot: pass a Robot, not a "
                             "sequence (the rig plant, kind='rig', batches robots)")
        if batch not in (None, 1):
            raise ValueError(f"the whole-robot plant simulates one robot, not batch={batch}")
        if contact is not None and not bool(np.all(np.asarray(contact, dtype=bool))):
            raise ValueError("the whole-robot plant always stands on its floor: contact off "
                             "exists only on the rig (kind='rig')")
        return WholeRobotPlant(robot, seed=seed, noise=noise, **options)
    kinds = " or ".join(map(repr, PLANT_KINDS))
    raise ValueError(f"unknown plant kind {kind!r}: make_plant builds {kinds}")


__all__ = ["PLANT_KINDS", "make_plant"]
