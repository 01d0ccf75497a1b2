"""Landings and the innovation gate (docs/design.md, "Landings and the gate").

The gate drops a tick's measurement when an innovation exceeds it (a stuck, railed or
glitching ADC) and hands the estimate to the recovery gain afterwards. A landing also
exceeds it: the floor stops a leg the in-air model says is still moving. Dropping those
ticks loses the velocity the leg really lost (the position is only integrated from it),
and the recovery gain that follows pulls a loaded leg onto the in-air model: on the whole
robot's pronk at 50 Hz the estimate walked to 27 % in 12 s.

What tells the two apart is how long and by how much the gate is closed. A landing is a
velocity step: the nominal filter absorbs it within its own fast error modes. A faulty
sensor keeps the innovation large, or makes it larger. :func:`landing_ticks` is the
longest closure a landing can cause, from the design's own filter and references: the
lift (or swing) stopped dead at the fastest velocity any reference asks for, through the
nominal filter's error dynamics, counted in ticks whose innovation exceeds the gate, and
:func:`landing_innovation_V` the largest innovation it gives. Where a landing can close
the gate at all, a closed tick within that many ticks of its closure's start and within
that innovation is a landing and uses the innovation clipped to the gate, with no
recovery; any other closed tick is a fault (the measurement dropped, the recovery gain
after).
"""

from __future__ import annotations

import numpy as np

#: ticks of the nominal filter's error response followed (its error modes decay within a
#: few ticks; a landing that takes longer would be a fault by this rule)
HORIZON_TICKS = 64


def _innovations(est, step: np.ndarray) -> np.ndarray:
    """(HORIZON_TICKS, 2): |innovation| of estimator ``est`` on each channel, tick by tick,
    after the truth jumps by ``step`` (6,) in its state (no noise, the truth following the
    model afterwards): e- = A e, innovation H e-, e = (I - K H) e-."""
    e = np.asarray(step, float)
    update = np.eye(len(e)) - est.K @ est.H
    out = np.empty((HORIZON_TICKS, est.H.shape[0]))
    for k in range(HORIZON_TICKS):
        prior = est.A @ e
        out[k] = np.abs(est.H @ prior)
        e = update @ prior
    return out


def closure_ticks(est, step: np.ndarray, gate_V: float) -> int:
    """Ticks on which the innovation of ``est`` exceeds ``gate_V`` on either channel after
    the truth jumps by ``step``."""
    return int((_innovations(est, step).max(axis=1) > gate_V).sum())


def _dead_stops(estimators, references):
    """Per leg, the innovations of each actuator stopped dead at the fastest velocity any
    reference asks for (x_ref columns 1 and 3, the velocity states of the swing and the
    lift); nothing without references."""
    v = [np.abs(np.asarray(r.x_ref)[..., c]).max() for r in references for c in (1, 3)]
    if not v:
        return
    v_max = float(max(v))
    for leg, est in enumerate(estimators):
        for idx in (1, 3):
            step = np.zeros(est.A.shape[0])
            step[idx] = v_max
            yield leg, est, step


def landing_ticks(estimators, references, gate_V: float) -> int:
    """The longest gate closure a landing can cause (ticks, >= 0): a dead stop of either
    actuator at the fastest reference velocity, worst over the legs' filters."""
    if not np.isfinite(gate_V):
        return 0
    return max((closure_ticks(est, step, gate_V)
                for _, est, step in _dead_stops(estimators, references)), default=0)


def landing_innovation_V(estimators, references) -> np.ndarray:
    """(legs, 2): the largest innovation a landing can cause on each channel: the dead stop
    of either actuator at the fastest reference velocity, through each leg's nominal filter.
    A closure beyond it is no landing."""
    out = np.zeros((len(estimators), 2))
    for leg, est, step in _dead_stops(estimators, references):
        out[leg] = np.maximum(out[leg], _innovations(est, step).max(axis=0))
    return out
