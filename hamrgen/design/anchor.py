"""Where the estimate is re-anchored to the model: the leg in the air (docs/design.md,
"Anchoring: an estimate that holds over long runs").

The concomitant measurement sees the actuator's *velocity* (its current); the position
follows only through the model, at DC. The nominal filter trusts the integrated
measurement (it must follow contact, which the in-air model does not know), so its
slowest error mode takes ~20 s and any DC current error, or the stance load's DC
position error, walks the estimate away over seconds. Where the model holds, the
recovery filter (the identified W^p itself: a model-trusting gain whose error settles in
milliseconds) pulls the estimate back. The tick uses it on a transmission when both hold:

* the lift's predicted position is in the top ``fraction`` of the stroke its running
  reference moves it over (disabled: of the operator's sine of the estimator experiment),
  where the leg is retracted and, in a trot, in its swing. The test is on the position,
  not on the drive voltage: with the body's damping in the control law the drive carries
  a velocity term that leads the leg's phase, and a window on it opened with the rear feet
  still down (docs/design.md, "Anchoring");
* both innovations lie within ``sigmas`` standard deviations of the model-trusting
  filter's own innovation (its DARE: H P H^T + N), so that a landing on retracted legs
  (the pronk's) or a floor the leg meets where it was not expected vetoes the anchor on
  the tick it shows.
"""

from __future__ import annotations

import numpy as np

from hamrgen.design.estimator import Estimator


def reference_threshold_m(lift_ref_m: np.ndarray, fraction: float) -> float:
    """Lift position above which a reference's stride is in the top ``fraction`` of its
    lift stroke (``lift_ref_m``: the reference's lift position over one stride)."""
    lift = np.asarray(lift_ref_m, float)
    return float(lift.max() - fraction * np.ptp(lift))


def idle_threshold_m(sine_amplitude_m: float, fraction: float) -> float:
    """The same for the operator's sine of the estimator experiment (the core disabled), a
    sine of ``sine_amplitude_m`` about the rest position."""
    return float((1.0 - 2.0 * fraction) * sine_amplitude_m)


def innovation_limit_V(recovery: Estimator, sigmas: float) -> np.ndarray:
    """Per channel (2,): ``sigmas`` standard deviations of the model-trusting filter's
    innovation, from its a-priori covariance."""
    S = recovery.H @ recovery.P @ recovery.H.T + recovery.N
    return sigmas * np.sqrt(np.diag(S))
