"""Identify the linear process model of each transmission from a recorded run.

Model (paper Eq. 4), in physical coordinates x^p = [q_s, qdot_s, q_l, qdot_l] (m, m/s),
inputs the calibrated actuator voltages in deviation from u_0 (V)::

    x_{k+1} = A x_k + B (u_k - u_0) + w_k,   cov(w) = W

The input over tick k is the mean of the actuator-side voltage samples at its two ends,
u_k = (V_k + V_{k+1}) / 2 (``process_input``): the actuator sees V ramp across the tick,
and with the sample at the start alone N4SID compensates the half-tick lag by a direct
input-to-position term, which makes the velocity state inconsistent with the position
(velocity fits below 10 % at 10 Hz). The estimator has both samples when it predicts
x_k from x_{k-1}, so this input is causal there. Outputs are the displacement sensor's
positions and velocities (ground truth in simulation).
Channels are scaled to unit variance before N4SID (the SVD is scale sensitive) and the
model is scaled back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hamrgen.errors import IdentificationError
from hamrgen.ident.n4sid import N4sidError, n4sid, to_state_coordinates

ORDER = 4
MIN_TICKS = 2000
MIN_LINES = 4
MAX_INPUT_CORRELATION = 0.9


@dataclass(frozen=True)
class TransmissionModel:
    """Identified discrete-time model of one transmission at the loop period ``h_s``."""

    leg: str
    A: np.ndarray     # (4, 4)
    B: np.ndarray     # (4, 2), per volt of deviation from u_0
    W: np.ndarray     # (4, 4) process-noise covariance
    u0_V: float
    h_s: float

    def modes(self) -> list[tuple[float, float]]:
        """(natural frequency Hz, damping ratio) of each complex pole pair."""
        z = np.linalg.eigvals(self.A)
        s = np.log(z.astype(complex)) / self.h_s
        out = [(abs(x) / (2 * np.pi), -x.real / abs(x)) for x in s if x.imag > 0]
        return sorted(out)

    def free_run(self, u_V: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Simulate the model from ``x0`` under absolute process inputs ``u_V`` (T, 2)
        (use :func:`process_input` of the sampled V)."""
        x = np.zeros(4) if x0 is None else np.asarray(x0, float).copy()
        out = np.empty((u_V.shape[0], 4))
        du = u_V - self.u0_V
        for k in range(u_V.shape[0]):
            out[k] = x
            x = self.A @ x + self.B @ du[k]
        return out


def excited_lines(u: np.ndarray, h_s: float, rel: float = 1e-3) -> int:
    """Number of distinct spectral lines (peaks above ``rel`` of the largest) of a signal."""
    spec = np.abs(np.fft.rfft((u - u.mean()) * np.hanning(len(u)))) ** 2
    peaks = (spec[1:-1] > spec[:-2]) & (spec[1:-1] >= spec[2:]) & (spec[1:-1] > rel * spec.max())
    return int(np.count_nonzero(peaks))


def process_input(v_V: np.ndarray) -> np.ndarray:
    """Process input per tick, u_k = (V_k + V_{k+1}) / 2 (the last tick repeats V_T)."""
    v = np.asarray(v_V, float)
    return np.concatenate([(v[:-1] + v[1:]) / 2, v[-1:]], axis=0)


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> np.ndarray:
    """100 (1 - NRMSE) per column: NRMSE = ||y - y_hat|| / ||y - mean(y)||."""
    return 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / np.linalg.norm(y - y.mean(0), axis=0))


def identify(leg: str, u_V: np.ndarray, x: np.ndarray, u0_V: float, h_s: float,
             block_rows: int = 10) -> TransmissionModel:
    """N4SID of one transmission from process inputs ``u_V`` (T, 2) (see
    :func:`process_input`) and states ``x`` (T, 4)."""
    where = f"identification of transmission {leg}"
    if u_V.shape[0] < MIN_TICKS:
        raise IdentificationError(f"{where}: {u_V.shape[0]} ticks is too short; record at least "
                        f"{MIN_TICKS} ticks ({MIN_TICKS * h_s:.2f} s)")
    if not (np.all(np.isfinite(u_V)) and np.all(np.isfinite(x))):
        raise IdentificationError(f"{where}: the data hold non-finite values")
    du = u_V - u0_V
    su, sx = du.std(0), x.std(0)
    if np.any(su < 1e-3) or np.any(sx == 0):
        raise IdentificationError(f"{where}: an input or state does not move (input std {su} V); "
                        "excite both actuators")
    # Persistent excitation for a 4-state, 2-input model: each input needs several
    # frequencies, and the two inputs must not move together.
    lines = [excited_lines(du[:, j], h_s) for j in range(2)]
    corr = float(abs(np.corrcoef(du.T)[0, 1]))
    if min(lines) < MIN_LINES or corr > MAX_INPUT_CORRELATION:
        raise IdentificationError(f"{where}: the inputs do not excite {ORDER} states ({lines[0]} and "
                        f"{lines[1]} spectral lines, need {MIN_LINES} each; input correlation "
                        f"{corr:.2f}, at most {MAX_INPUT_CORRELATION}); excite each actuator "
                        "with its own multisine over 5-200 Hz, as `hamrgen identify` does")
    try:
        res = n4sid(du / su, x / sx, ORDER, block_rows)
        A, B, W = to_state_coordinates(res)
    except N4sidError as exc:
        raise IdentificationError(f"{where}: {exc}") from None
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        raise IdentificationError(f"{where}: the identified model is unstable; the record may be too "
                        "short or saturated")
    Sx = np.diag(sx)
    Sxi = np.diag(1 / sx)
    return TransmissionModel(leg=leg, A=Sx @ A @ Sxi, B=Sx @ B @ np.diag(1 / su),
                             W=Sx @ W @ Sx, u0_V=u0_V, h_s=h_s)
