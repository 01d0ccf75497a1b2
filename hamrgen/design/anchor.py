"""Where the estimate is re-anchored to the model: the leg in the air (docs/design.md,
"Anchoring: an estimate that holds over long runs").

The concomitant measurement sees the actuator's *velocity* (its current); the position
follows only through the model, at DC. The nominal filter trusts the integrated
measurement (it must follow contact, which the in-air model does not know), so its
slowest error mode takes ~20 s and any DC current error, or the stance load's DC
position error, walks the estimate away over seconds. Where the model holds, the
recovery filter (the identified W^p itself: a model-trusting gain whose error settles in
milliseconds) pulls the estimate back. The tick uses it on a transmission when both hold:

* the lift's measured drive voltage is in the top ``fraction`` of the range the running
  reference drives it over (disabled: of the operator's sine of the estimator
  experiment), where the leg is retracted and, in a trot, in its swing;
* both innovations lie within ``sigmas`` standard deviations of the model-trusting
  filter's own innovation (its DARE: H P H^T + N), so that a landing on retracted legs
  (the pronk's) or a floor the leg meets where it was not expected vetoes the anchor on
  the tick it shows.
"""

from __future__ import annotations

import numpy as np

from hamrgen.design.estimator import Estimator
from hamrgen.ident.model import TransmissionModel


def lift_dc_gain_m_per_V(model: TransmissionModel) -> float:
    """The identified in-air model's static lift deflection per volt of lift drive."""
    return float(np.linalg.solve(np.eye(model.A.shape[0]) - model.A, model.B)[2, 1])


def reference_threshold_V(lift_cmd_V: np.ndarray, fraction: float) -> float:
    """Lift voltage above which a reference's stride is in the top ``fraction`` of its
    lift drive range (``lift_cmd_V``: the feed-forward's lift command over one stride)."""
    lift = np.asarray(lift_cmd_V, float)
    return float(lift.max() - fraction * np.ptp(lift))


def idle_threshold_V(model: TransmissionModel, u0_V: float, sine_amplitude_m: float,
                     fraction: float) -> float:
    """The same for the operator's sine of the estimator experiment (the core disabled):
    the drive whose static deflection is the top ``fraction`` of a sine of
    ``sine_amplitude_m``."""
    return float(u0_V + (1.0 - 2.0 * fraction) * sine_amplitude_m / lift_dc_gain_m_per_V(model))


def innovation_limit_V(recovery: Estimator, sigmas: float) -> np.ndarray:
    """Per channel (2,): ``sigmas`` standard deviations of the model-trusting filter's
    innovation, from its a-priori covariance."""
    S = recovery.H @ recovery.P @ recovery.H.T + recovery.N
    return sigmas * np.sqrt(np.diag(S))
