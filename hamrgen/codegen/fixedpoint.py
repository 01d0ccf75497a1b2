"""The fixed-point arithmetic rule, written once (Python: here; C: the generated
``hamr_ctrl.c``, printed from ``templates/hamr_ctrl.c.j2``, states it in its header).

Every computed signal is an ``int32`` holding ``value / scale`` for a per-signal real
``scale`` (units per LSB). A statement computes

    acc    = const + sum_j K_j * x_j          (int64; products of int32 by int32)
    result = (acc + 2^(F-1)) >> F             (F >= 1: round half up, arithmetic shift)
    result = acc                              (F == 0)

and stores ``result`` as int32. ``K_j = round_half_away(k_j 2^F)`` with
``k_j = c_j scale_j / scale_target`` for the real coefficient ``c_j``. The generator picks
F per statement as large as possible with |K_j| < 2^31 and a provable accumulator bound
below 2^62, and every signal's scale so that its provable bound uses at most 2^30 of the
int32 range (one bit of headroom). Hence no statement can overflow for any input sequence
and no saturation is needed except where a physical limit applies: the DAC range, where
the result is clamped to [lo, hi].

Error feedback (statements marked ``carry``: the recursive estimator states): the
statement keeps ``r = acc - (result << F)`` (|r| <= 2^(F-1)) and adds it to the next
tick's ``acc`` before rounding, so rounding errors are differenced instead of summed by
the slow estimator dynamics. ``r`` starts at 0 on reset.

Products of two signals (the cubic of V) use the same rule with K_j replaced by the
second signal. The arithmetic right shift of a negative value is implementation-defined
in C99; the generated C checks at compile time that it is arithmetic (gcc and
arm-none-eabi-gcc define it so).
"""

from __future__ import annotations

import numpy as np

INT32_MAX = 2 ** 31 - 1
ACC_LIMIT = 2 ** 62
SIGNAL_LIMIT = 2 ** 30


def round_shift(acc: np.ndarray, shift: int) -> np.ndarray:
    """``(acc + 2^(shift-1)) >> shift`` on int64 (numpy's >> is arithmetic)."""
    acc = np.asarray(acc, dtype=np.int64)
    if shift == 0:
        return acc
    return (acc + (np.int64(1) << np.int64(shift - 1))) >> np.int64(shift)


def quantize(k: float, shift: int) -> int:
    """``round_half_away(k 2^shift)`` as a Python int."""
    v = k * 2.0 ** shift
    return int(np.sign(v) * np.floor(abs(v) + 0.5))


def to_int32(x: np.ndarray) -> np.ndarray:
    """Store as int32, asserting the provable range held (a failed assert is a generator bug)."""
    x = np.asarray(x, dtype=np.int64)
    if x.size and (x.max() > INT32_MAX or x.min() < -INT32_MAX - 1):
        raise OverflowError("fixed-point value outside int32: the bound analysis is wrong")
    return x.astype(np.int32)
