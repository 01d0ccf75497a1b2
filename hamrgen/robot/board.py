"""The board's electronics specification, derived once from a robot description.

These are component and converter values a designer knows from the schematic (not plant
parameters): the ADC and DAC scales, the drive limits and bias, u_0 = V_b / 2, the loop
rate. Every layer that converts counts to volts or needs u_0 reads them from here.

Conversion rules: an ADC or DAC of ``bits`` bits has ``max = 2**bits - 1`` and
``lsb = full_scale / max``; a command voltage becomes the DAC count
``floor(v / lsb + 0.5)`` clipped to ``[0, max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hamrgen.robot.load import Robot


@dataclass(frozen=True)
class Board:
    adc_bits: int
    adc_max: int
    adc_lsb_V: float
    dac_bits: int
    dac_max: int
    dac_lsb_V: float
    bias_V: float
    v_min_V: float
    v_max_V: float
    loop_hz: float

    @classmethod
    def of(cls, robot: Robot) -> "Board":
        d = robot.data
        adc_max = 2 ** d["adc"]["bits"] - 1
        dac_max = 2 ** d["drive"]["dac_bits"] - 1
        return cls(adc_bits=d["adc"]["bits"], adc_max=adc_max,
                   adc_lsb_V=d["adc"]["full_scale_V"] / adc_max,
                   dac_bits=d["drive"]["dac_bits"], dac_max=dac_max,
                   dac_lsb_V=d["drive"]["dac_full_scale_V"] / dac_max,
                   bias_V=d["drive"]["bias_V"], v_min_V=d["drive"]["v_min_V"],
                   v_max_V=d["drive"]["v_max_V"], loop_hz=robot.loop_hz)

    @property
    def u0_V(self) -> float:
        """Rest drive of every actuator: half the bias."""
        return 0.5 * self.bias_V

    @property
    def period_s(self) -> float:
        return 1.0 / self.loop_hz

    @property
    def headroom_V(self) -> float:
        """Largest sine amplitude about u_0 that the drive limits allow."""
        return min(self.u0_V - self.v_min_V, self.v_max_V - self.u0_V)

    @property
    def u0_counts(self) -> int:
        """DAC count of u_0 (the drive while disabled)."""
        return int(math.floor(self.u0_V / self.dac_lsb_V + 0.5))

    @property
    def dac_limits(self) -> tuple[int, int]:
        """DAC counts the drive limits allow: [ceil(v_min / lsb), floor(v_max / lsb)]."""
        lo = int(math.ceil(self.v_min_V / self.dac_lsb_V - 1e-9))
        hi = int(math.floor(self.v_max_V / self.dac_lsb_V + 1e-9))
        return lo, min(hi, self.dac_max)
