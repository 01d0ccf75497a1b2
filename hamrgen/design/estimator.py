"""The augmented Kalman estimator of one transmission (paper Eqs. 6-15, re-derived).

Measurement model of one actuator: the sensor law integrated over one tick (see
``hamrgen.ident.calibration``), solved for the measured amplifier-side voltage,

    V^m_k = (q_k - q_{k-1}) / g1 + d . [V_k, V_{k-1}, V^m_{k-1}, dV1_k, dcb_k]
    d = [-g3, g1 + g2 + g3, -g2, -g5, -g6] / g1

where dV1 and dcb are the tick increments of the dielectric low-pass and the cubic of V,
computed from the measured V only. It needs the previous deflection, so the augmented
state carries it (where the paper's backward-difference form carried the previous
velocity):

    x = [q_s, qdot_s, q_l, qdot_l, q_s(k-1), q_l(k-1)]          (deviation from rest)
    y = [V^m_s(k), V^m_l(k)]
    u = [V_s(k), V_l(k), V_s(k-1), V_l(k-1), V^m_s(k-1), V^m_l(k-1),
         dV1_s(k), dV1_l(k), dcb_s(k), dcb_l(k)]                (volts)

    A = [[A^p, 0], [E, 0]],  E = [e1, e3]^T   (the delayed rows copy the positions)
    B = [[B^p], [0]]                          (acting on (V_{k-1} + V_k)/2 - u_0)
    H = [[1/g1_s, 0, 0, 0, -1/g1_s, 0], [0, 0, 1/g1_l, 0, 0, -1/g1_l]]
    D[a, a + 2 j] = d_j of actuator a (a = 0 swing, 1 lift; j = 0..4)

The paper's printed D^m, A and H are inconsistent (``paper-notes.md``); this form is
derived from the circuit instead and checked against the simulated circuit by the tests.
Noise: W = blockdiag(W^p, 0); the measurement noise of each actuator is
N^H (1 + d_2^2) + N^D (d_0^2 + d_1^2) (V and V^m_{k-1} enter through D).
Gain: P from the filter DARE (python-control), K = P H^T (H P H^T + N)^-1, and the
update (Eq. 15):

    x_pred = A x_{k-1} + B ((V_{k-1} + V_k)/2 - u_0)
    x_k    = x_pred + K (y_k - H x_pred - D u_k)
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from hamrgen.ident.calibration import ChannelCalibration
from hamrgen.errors import DesignError
from hamrgen.ident.model import TransmissionModel


N_MEAS_INPUTS = 5  # per actuator: V_k, V_{k-1}, V^m_{k-1}, dV1_k, dcb_k


def measurement_model(cal: ChannelCalibration) -> tuple[float, np.ndarray, float]:
    """(h = 1/g1, d (5,), noise variance) of one actuator; see the module docstring."""
    d = np.array([-cal.g3, cal.g1 + cal.g2 + cal.g3, -cal.g2, -cal.g5, -cal.g6]) / cal.g1
    var = cal.noise_var_vm_V2 * (1 + d[2] ** 2) + cal.noise_var_v_V2 * (d[0] ** 2 + d[1] ** 2)
    return 1.0 / cal.g1, d, float(var)


@dataclass(frozen=True)
class Estimator:
    """Augmented estimator matrices and gain of one transmission."""

    leg: str
    A: np.ndarray   # (6, 6)
    B: np.ndarray   # (6, 2), acting on (V_{k-1} + V_k)/2 - u_0
    H: np.ndarray   # (2, 6)
    D: np.ndarray   # (2, 10), acting on the measurement inputs u (volts)
    K: np.ndarray   # (6, 2)
    W: np.ndarray   # (6, 6)
    N: np.ndarray   # (2, 2)
    P: np.ndarray   # (6, 6) a-priori error covariance
    u0_V: float

    @property
    def error_dynamics(self) -> np.ndarray:
        """Estimation error propagates as e_k = (I - K H) A e_{k-1}."""
        return (np.eye(6) - self.K @ self.H) @ self.A


#: the delayed positions of the estimate and the states they copy: q_s(k-1) <- q_s,
#: q_l(k-1) <- q_l (the code generator gives each its source's scale: an integer copy)
DELAYED = {4: 0, 5: 2}


def _augment(model: TransmissionModel, cal_s: ChannelCalibration, cal_l: ChannelCalibration):
    A = np.zeros((6, 6))
    A[:4, :4] = model.A
    for i, j in DELAYED.items():
        A[i, j] = 1.0
    B = np.zeros((6, 2))
    B[:4] = model.B
    H = np.zeros((2, 6))
    D = np.zeros((2, 2 * N_MEAS_INPUTS))
    N = np.zeros((2, 2))
    for row, (cal, q_idx, dq_idx) in enumerate(((cal_s, 0, 4), (cal_l, 2, 5))):
        h, d, var = measurement_model(cal)
        H[row, q_idx], H[row, dq_idx] = h, -h
        D[row, row::2] = d
        N[row, row] = var
    return A, B, H, D, N


def _detectable(A: np.ndarray, H: np.ndarray) -> list[complex]:
    """Eigenvalues of A on or outside the unit circle that H cannot see (PBH test)."""
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1 - 1e-9:
            M = np.vstack([lam * np.eye(A.shape[0]) - A, H])
            if np.linalg.matrix_rank(M, tol=1e-9 * np.linalg.norm(M)) < A.shape[0]:
                bad.append(lam)
    return bad


def design_estimator(model: TransmissionModel, cal_s: ChannelCalibration,
                     cal_l: ChannelCalibration, process_noise_scale: float = 1.0) -> Estimator:
    """Infinite-horizon Kalman estimator of one transmission.

    ``process_noise_scale`` multiplies the identified W^p: the identified residual holds
    only the linear model's error in air, while contact acts as an unmodelled disturbance
    that the filter must follow; the default design raises it (see the design defaults).
    """
    where = f"estimator of transmission {model.leg}"
    if not process_noise_scale > 0:
        raise DesignError(f"{where}: process_noise_scale must be > 0, got {process_noise_scale}")
    A, B, H, D, N = _augment(model, cal_s, cal_l)
    W = np.zeros((6, 6))
    W[:4, :4] = process_noise_scale * 0.5 * (model.W + model.W.T)
    if np.any(np.linalg.eigvalsh(N) <= 0):
        raise DesignError(f"{where}: measurement-noise covariance N is not positive definite "
                          "(zero ADC noise in the calibration record?)")
    bad = _detectable(A, H)
    if bad:
        raise DesignError(f"{where}: (A, H) is not detectable: mode(s) "
                          f"{np.array2string(np.array(bad), precision=4)} are not seen by the "
                          "V^m measurements; check the calibration (g1 > 0) and the model")
    try:
        P, _, _ = control.dare(A.T, H.T, W, N)
    except Exception as exc:  # python-control raises several types for a failed DARE
        raise DesignError(f"{where}: the filter Riccati equation has no stabilising solution "
                          f"({exc})") from None
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + N)
    est = Estimator(model.leg, A, B, H, D, K, W, N, P, model.u0_V)
    rho = np.max(np.abs(np.linalg.eigvals(est.error_dynamics)))
    if not rho < 1:
        raise DesignError(f"{where}: error dynamics are unstable (spectral radius {rho:.4f})")
    return est
