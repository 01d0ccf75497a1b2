"""DAC and ADC of the drive electronics: the integer interface the firmware sees.

Conversion rules (written once; firmware and analysis code use these same rules):

* DAC: ``bits`` wide; count ``c`` commands ``c * dac_full_scale_V / (2**bits - 1)`` volts to
  the amplifier, which limits it to ``[v_min_V, v_max_V]``. Counts outside
  ``[0, 2**bits - 1]`` cannot be written to a DAC register and are rejected.
* ADC: ``bits`` wide; a voltage ``V`` reads as ``round_half_up((V + offset + noise) / lsb)``
  with ``lsb = full_scale_V / (2**bits - 1)``, clipped to ``[0, 2**bits - 1]``. Noise is
  Gaussian, per channel, independent between ticks, from a seeded generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot


@dataclass(frozen=True)
class Electronics:
    """DAC/ADC of a batch of robots.

    Per-channel arrays have shape (B, 8); per-robot scalars shape (B, 1), so that every
    conversion broadcasts over a batch of robots whose electronics may differ.
    """

    dac_max: np.ndarray
    dac_lsb_V: np.ndarray
    v_min_V: np.ndarray
    v_max_V: np.ndarray
    adc_max: np.ndarray
    adc_lsb_V: np.ndarray
    noise_vm_V: np.ndarray
    noise_v_V: np.ndarray
    offset_vm_V: np.ndarray
    offset_v_V: np.ndarray

    @classmethod
    def from_robots(cls, robots: list[Robot]) -> "Electronics":
        def per_channel(key: str) -> np.ndarray:
            return np.array([[r.data["legs"][c.split(".")[0]][c.split(".")[1]][key]
                              for c in r.channel_names] for r in robots], float)

        boards = [Board.of(r) for r in robots]

        def per_robot(key: str) -> np.ndarray:
            return np.array([[getattr(b, key)] for b in boards], float)

        return cls(
            dac_max=per_robot("dac_max").astype(np.int64), dac_lsb_V=per_robot("dac_lsb_V"),
            v_min_V=per_robot("v_min_V"), v_max_V=per_robot("v_max_V"),
            adc_max=per_robot("adc_max").astype(np.int64), adc_lsb_V=per_robot("adc_lsb_V"),
            noise_vm_V=per_channel("adc_noise_vm_V"), noise_v_V=per_channel("adc_noise_v_V"),
            offset_vm_V=per_channel("adc_offset_vm_V"), offset_v_V=per_channel("adc_offset_v_V"),
        )

    @classmethod
    def from_robot(cls, robot: Robot) -> "Electronics":
        return cls.from_robots([robot])

    def volts_to_dac(self, v_V: np.ndarray) -> np.ndarray:
        """Nearest DAC count for a command voltage (round half up, clipped to the range)."""
        c = np.floor(np.asarray(v_V, float) / self.dac_lsb_V + 0.5)
        return np.clip(c, 0, self.dac_max).astype(np.int32)

    def dac_to_volts(self, counts: np.ndarray) -> np.ndarray:
        """Amplifier command for DAC counts (B, 8), limited to the amplifier's range."""
        c = np.asarray(counts)
        if c.dtype.kind not in "iu":
            raise TypeError(f"DAC counts must be integers, got dtype {c.dtype}")
        if c.size and (np.any(c < 0) or np.any(c > self.dac_max)):
            raise ValueError(f"DAC counts must lie in [0, {int(self.dac_max.max())}], got "
                             f"[{c.min()}, {c.max()}]")
        return np.clip(c * self.dac_lsb_V, self.v_min_V, self.v_max_V)

    def sample(self, vm_V: np.ndarray, v_V: np.ndarray, rng: np.random.Generator | None,
               ) -> tuple[np.ndarray, np.ndarray]:
        """ADC counts of V^m and V (arrays (B, 8)); ``rng=None`` samples without noise."""
        vm = vm_V + self.offset_vm_V
        v = v_V + self.offset_v_V
        if rng is not None:
            noise = rng.standard_normal((2,) + vm.shape)
            vm = vm + self.noise_vm_V * noise[0]
            v = v + self.noise_v_V * noise[1]
        return self.quantize(vm), self.quantize(v)

    def quantize(self, v_V: np.ndarray) -> np.ndarray:
        """Noise-free ADC reading of a voltage (round half up, clipped to the range)."""
        c = np.floor(v_V / self.adc_lsb_V + 0.5)
        return np.clip(c, 0, self.adc_max).astype(np.int32)
