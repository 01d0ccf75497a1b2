"""Infinite-horizon LQR tracking controller of one transmission with integral action
(paper Eqs. 16-17, extended by the integrated position error).

    u^p_k = u^f_k + L (x^r_k - xhat^p_k) + L_i z_k,   u^f_k = u_0 + u^t_k,
    z_{k+1} = z_k + (q^r_k - qhat_k)                  (m: the sum of position errors over ticks)

with (L, L_i) the LQR gain of the model augmented by z (python-control ``dlqr``),

    A_a = [[A, 0], [-C_q, I]],  B_a = [[B], [0]],  Q = diag(k_p, k_d, k_p, k_d, k_i, k_i),  R = k_u I,

C_q picking the two positions. The paper's law is the case k_i = 0 (L_i = 0). Integral action
is what holds a reference against a load the model does not have: on the running robot the
body's weight and the landing loads push the stance legs' lifts tens of micrometres off their
references, which the proportional gain alone leaves as a steady error (docs/design.md,
"Integral action"). The drive is saturated to the electronics' limits; the integrator's own
limit and reset are part of the tick (``hamrgen.codegen.plan``). Weights are in SI units of
the state (m, m/s), the integrated error (m) and the input (V).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from hamrgen.errors import DesignError
from hamrgen.ident.model import TransmissionModel


@dataclass(frozen=True)
class Controller:
    leg: str
    L: np.ndarray      # (2, 4) feedback gain, V per unit of state error
    S: np.ndarray      # (4, 4) or (6, 6) Riccati solution (6 with integral action)
    Q: np.ndarray
    R: np.ndarray
    v_min_V: float
    v_max_V: float
    #: (2, 2) gain on the integrated position error z, V per m (zeros: no integral action;
    #: a zero column: that actuator's error is not integrated)
    Li: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))

    @property
    def integral(self) -> bool:
        return bool(np.any(self.Li != 0))

    @property
    def integrated(self) -> tuple[int, ...]:
        """The actuators whose position error is integrated (0 swing, 1 lift)."""
        return tuple(a for a in range(2) if np.any(self.Li[:, a] != 0))

    def law(self, u_f: np.ndarray, x_ref: np.ndarray, x_hat: np.ndarray,
            z: np.ndarray | None = None) -> np.ndarray:
        """Saturated control law for arrays (..., 2), (..., 4), (..., 4) and the integrated
        error z (..., 2) (None: 0)."""
        u = u_f + (x_ref - x_hat) @ self.L.T
        if z is not None:
            u = u + z @ self.Li.T
        return np.clip(u, self.v_min_V, self.v_max_V)


def design_controller(model: TransmissionModel, k_p: float, k_d: float, k_u: float,
                      v_min_V: float, v_max_V: float, k_i: float = 0.0,
                      integrated: tuple[int, ...] = (0, 1)) -> Controller:
    """LQR gains of one transmission; ``k_i`` > 0 adds integral action (weight on z^2) on the
    actuators ``integrated`` (0 swing, 1 lift); the others' columns of L_i are zero."""
    where = f"controller of transmission {model.leg}"
    for name, val in (("k_p", k_p), ("k_d", k_d), ("k_u", k_u)):
        if not (np.isfinite(val) and val > 0):
            raise DesignError(f"{where}: weight {name} must be a positive finite number, got {val}")
    if not (np.isfinite(k_i) and k_i >= 0):
        raise DesignError(f"{where}: weight k_i must be a finite number >= 0, got {k_i}")
    if not integrated or any(a not in (0, 1) for a in integrated) or len(set(integrated)) != len(integrated):
        raise DesignError(f"{where}: integrated actuators {integrated}: give distinct "
                          "actuators among 0 (swing) and 1 (lift), e.g. (1,) or (0, 1)")
    R = k_u * np.eye(2)
    n_z = len(integrated)
    if k_i > 0:
        A = np.zeros((4 + n_z, 4 + n_z))
        A[:4, :4] = model.A
        for j, a in enumerate(integrated):
            A[4 + j, 2 * a] = -1.0   # z integrates q^r - q: the state's part is -q
            A[4 + j, 4 + j] = 1.0
        B = np.zeros((4 + n_z, 2))
        B[:4] = model.B
        Q = np.diag([k_p, k_d, k_p, k_d] + [k_i] * n_z)
    else:
        A, B, Q = model.A, model.B, np.diag([k_p, k_d, k_p, k_d])
    try:
        K, S, E = control.dlqr(A, B, Q, R)
    except Exception as exc:
        raise DesignError(f"{where}: the control Riccati equation has no stabilising "
                          f"solution ({exc}); is (A, B) stabilisable?") from None
    if np.max(np.abs(E)) >= 1:
        raise DesignError(f"{where}: closed loop is not stable (|eig| = {np.max(np.abs(E)):.4f})")
    K = np.asarray(K)
    # u = -K [x; z] about the reference: the error x^r - x enters with +K_x, and z (which
    # integrates q^r - q, the negative of the augmented state's -q) with -K_z
    Li = np.zeros((2, 2))
    if k_i > 0:
        Li[:, list(integrated)] = -K[:, 4:]
    return Controller(model.leg, K[:, :4], np.asarray(S), Q, R, v_min_V, v_max_V, Li)
