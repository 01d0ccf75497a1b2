"""Infinite-horizon LQR tracking controller of one transmission (paper Eqs. 16-17).

    u^p_k = u^f_k + L (x^r_k - xhat^p_k),   u^f_k = u_0 + u^t_k,
    L = (R + B^T S B)^-1 B^T S A,   S from the control DARE (python-control ``dlqr``),
    Q = diag(k_p, k_d, k_p, k_d),   R = k_u I,

with the drive saturated to the electronics' limits. The weights are in SI units of the
state (m, m/s) and input (V); defaults are ``hamrgen.design.pipeline.DesignOptions``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from hamrgen.errors import DesignError
from hamrgen.ident.model import TransmissionModel


@dataclass(frozen=True)
class Controller:
    leg: str
    L: np.ndarray      # (2, 4) feedback gain, V per unit of state error
    S: np.ndarray      # (4, 4) Riccati solution
    Q: np.ndarray
    R: np.ndarray
    v_min_V: float
    v_max_V: float

    def law(self, u_f: np.ndarray, x_ref: np.ndarray, x_hat: np.ndarray) -> np.ndarray:
        """Saturated control law for arrays (..., 2), (..., 4), (..., 4)."""
        u = u_f + (x_ref - x_hat) @ self.L.T
        return np.clip(u, self.v_min_V, self.v_max_V)


def design_controller(model: TransmissionModel, k_p: float, k_d: float, k_u: float,
                      v_min_V: float, v_max_V: float) -> Controller:
    where = f"controller of transmission {model.leg}"
    for name, val in (("k_p", k_p), ("k_d", k_d), ("k_u", k_u)):
        if not (np.isfinite(val) and val > 0):
            raise DesignError(f"{where}: weight {name} must be a positive finite number, got {val}")
    Q = np.diag([k_p, k_d, k_p, k_d])
    R = k_u * np.eye(2)
    try:
        L, S, E = control.dlqr(model.A, model.B, Q, R)
    except Exception as exc:
        raise DesignError(f"{where}: the control Riccati equation has no stabilising "
                          f"solution ({exc}); is (A, B) stabilisable?") from None
    if np.max(np.abs(E)) >= 1:
        raise DesignError(f"{where}: closed loop is not stable (|eig| = {np.max(np.abs(E)):.4f})")
    return Controller(model.leg, np.asarray(L), np.asarray(S), Q, R, v_min_V, v_max_V)
