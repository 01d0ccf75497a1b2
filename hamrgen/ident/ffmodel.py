"""The nonlinear in-air model of a transmission that the feed-forward optimises on
(hamrgen.design.feedforward), identified from the same records as the linear model:

    x_{k+1} = A^p x_k + B^p ((V_k + V_{k+1})/2 - u_0) + Gamma phi(q_k)
    V_{k+1} - u_0 = a (V_k - u_0) + b (c_k - u_0)

``Gamma`` is the least-squares fit of the linear model's one-step residual on the
quadratic and cubic monomials phi of the deflections; ``a, b`` the amplifier-shunt-
actuator lag from DAC command c to actuator voltage V, per actuator.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hamrgen.errors import IdentificationError
from hamrgen.ident.model import TransmissionModel

Q_SCALE_M = 1e-4


def features(q: np.ndarray | ca.SX) -> list:
    """Quadratic and cubic monomials of the scaled deflections (q / 100 um)."""
    s, l = q[0] / Q_SCALE_M, q[1] / Q_SCALE_M
    return [s * s, s * l, l * l, s ** 3, s * s * l, s * l * l, l ** 3]


@dataclass(frozen=True)
class FeedforwardModel:
    """Identified nonlinear in-air model of one transmission (module docstring)."""

    leg: str
    A: np.ndarray
    B: np.ndarray
    Gamma: np.ndarray    # (4, 7)
    lag_a: np.ndarray    # (2,)
    lag_b: np.ndarray    # (2,)
    u0_V: float

    def step(self, x: np.ndarray, v: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi = np.array(features(x[[0, 2]]))
        v1 = self.u0_V + self.lag_a * (v - self.u0_V) + self.lag_b * (c - self.u0_V)
        x1 = self.A @ x + self.B @ (0.5 * (v + v1) - self.u0_V) + self.Gamma @ phi
        return x1, v1


def identify_feedforward_model(model: TransmissionModel, x: np.ndarray, v_V: np.ndarray,
                               cmd_V: np.ndarray) -> FeedforwardModel:
    """Fit Gamma and the voltage lag from a record: states x (T, 4), sampled actuator
    voltages v (T, 2), DAC command voltages cmd (T, 2)."""
    u0 = model.u0_V
    r = x[1:] - x[:-1] @ model.A.T - (0.5 * (v_V[:-1] + v_V[1:]) - u0) @ model.B.T
    phi = np.array(features(x[:-1, [0, 2]].T)).T
    gamma = np.linalg.lstsq(phi, r, rcond=None)[0].T
    a, b = np.empty(2), np.empty(2)
    for i in range(2):
        X = np.c_[v_V[:-1, i] - u0, cmd_V[:-1, i] - u0]
        a[i], b[i] = np.linalg.lstsq(X, v_V[1:, i] - u0, rcond=None)[0]
    if np.any(np.abs(a) >= 1):
        raise IdentificationError(f"feed-forward model of transmission {model.leg}: the voltage lag fit "
                        f"is unstable (a = {a}); the record may be saturated")
    return FeedforwardModel(model.leg, model.A, model.B, gamma, a, b, u0)
