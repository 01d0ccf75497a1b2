"""What every simulated robot offers the code that drives it: the :class:`Plant` protocol.

A plant plays the real robot behind the firmware's interface: DAC counts in, ADC counts
out, once per control tick, with the ground truth beside for evaluation only. The rig
(:class:`hamrgen.plant.rig.RobotPlant`, a batch of robots with single-leg surfaces) and
the whole robot (:class:`hamrgen.plant.whole_robot.WholeRobotPlant`, one robot on its
floor under MuJoCo) both satisfy it; :func:`hamrgen.plant.factory.make_plant` builds
either. The timing of one tick ``k``:

1. at ``t_k`` the ADCs sample V^m and V of every channel (``last_sample``, returned by the
   previous ``step`` or by ``reset``);
2. the firmware answers with DAC counts, which the DAC holds over ``[t_k, t_k+1)``;
3. ``step(dac)`` integrates the plant to ``t_k+1`` and returns the next ADC sample.

A native loop (``hamrgen/sil/lockstep.py`` for the rig, ``hamrgen/whole/lockstep.py`` for
the whole robot) steps the plant in C through ``native_interface()`` (its own kernel's
description: the two plants' native ticks differ) and books the ticks it ran with
``advance_native``; the result is the same as stepping from Python, bit for bit.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, Sequence, runtime_checkable

import numpy as np

from hamrgen.plant.electronics import Electronics


class AdcSample(NamedTuple):
    """Raw ADC counts of one tick, each (B, N_CHANNELS) int32 in channel order."""

    vm_counts: np.ndarray
    v_counts: np.ndarray


@runtime_checkable
class PlantTruth(Protocol):
    """Ground truth of the current tick that every plant gives (evaluation only; B is the
    batch, 1 for the whole robot, which adds the body's state)."""

    @property
    def q_m(self) -> np.ndarray: ...               # (B, N_CHANNELS) actuator deflections
    @property
    def qdot_m_per_s(self) -> np.ndarray: ...      # (B, N_CHANNELS) actuator velocities
    @property
    def vm_V(self) -> np.ndarray: ...              # (B, N_CHANNELS) amplifier-side voltage V^m
    @property
    def v_V(self) -> np.ndarray: ...               # (B, N_CHANNELS) actuator voltage V
    @property
    def leg_xz_m(self) -> np.ndarray: ...          # (B, N_LEGS, 2) leg tip l^x, l^z from rest
    @property
    def foot_m(self) -> np.ndarray: ...            # (B, N_LEGS, 3) leg tip in the hip frame
    @property
    def contact_force_N(self) -> np.ndarray: ...   # (B, N_LEGS, 3) ground force on the leg tip
    @property
    def i_m_A(self) -> np.ndarray: ...             # (B, N_CHANNELS) motional current


@runtime_checkable
class Plant(Protocol):
    """A batch of ``batch`` simulated robots behind the firmware's interface."""

    #: seconds per control tick (the robot's loop rate)
    period_s: float
    #: the DAC and ADCs, counts <-> volts (what the loop's conversions and the experiments'
    #: drives use)
    electronics: Electronics
    #: the last ADC sample (what the firmware reads at the current tick)
    last_sample: AdcSample

    @property
    def batch(self) -> int: ...

    @property
    def tick(self) -> int:
        """Ticks simulated since the last reset."""
        ...

    @property
    def time_s(self) -> float: ...

    @property
    def params(self) -> np.ndarray:
        """The transmissions' true parameter vectors (N_LEGS B, N_PARAMS), for evaluation
        and for sizing open-loop drives only."""
        ...

    def reset(self) -> AdcSample:
        """Every robot at rest at u_0, the noise restarted; the first ADC sample."""
        ...

    def step(self, dac_counts: np.ndarray) -> AdcSample:
        """Hold ``dac_counts`` (B, N_CHANNELS) over one tick; the ADC sample at its end."""
        ...

    def truth(self) -> PlantTruth: ...

    def rest_dac(self) -> np.ndarray:
        """DAC counts nearest to u_0 on every channel, (B, N_CHANNELS)."""
        ...

    def set_contact(self, contact: bool | Sequence[bool] | np.ndarray,
                    ground_offset_m: float | np.ndarray | None = None) -> None: ...

    def native_interface(self) -> Any:
        """What the plant's native loop needs to step it in C (a plant-specific record)."""
        ...

    def advance_native(self, n_ticks: int, vm_counts: np.ndarray, v_counts: np.ndarray) -> None:
        """Book ``n_ticks`` a native loop ran, ending at this ADC sample."""
        ...


__all__ = ["AdcSample", "Plant", "PlantTruth"]
