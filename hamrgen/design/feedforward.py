"""Feed-forward u^t from a periodic trajectory optimisation (the paper's Note S3 heuristic).

The optimisation runs in CasADi on a nonlinear in-air model of each transmission that is
*identified from the same records* as the linear model (the design never reads the plant's
parameters):

    x_{k+1} = A^p x_k + B^p ((V_k + V_{k+1})/2 - u_0) + Gamma phi(q_k)   (phi: quadratic and
    V_{k+1} - u_0 = a (V_k - u_0) + b (c_k - u_0)                  cubic monomials of q)

``A^p, B^p`` are the N4SID model; ``Gamma`` is the least-squares fit of its one-step
residual on phi (the transmission's stiffness and inertia nonlinearity); the second line is
the amplifier-shunt-actuator lag from DAC command c to actuator voltage V, per actuator.

Over one stride of N = round(f_loop / f_stride) ticks the optimiser chooses the command
sequence c_0..c_{N-1} and states such that the model is periodic (x_N = x_0), the commands
stay within the drive limits, and the deflections follow the reference:

    min sum_k |q_k - q^r_k|^2 / s_q^2 + w_v |qdot_k - qdot^r_k|^2 / s_v^2 + w_du |c_{k+1} - c_k|^2 / s_c^2
"""

from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

import casadi as ca
import numpy as np

from hamrgen.errors import DesignError
from hamrgen.ident.ffmodel import FeedforwardModel, features


@dataclass(frozen=True)
class Feedforward:
    """Periodic command sequence (N, 2) in volts and what the model predicts it achieves."""

    cmd_V: np.ndarray
    x_model: np.ndarray     # (N, 4) model states along the optimum
    solve_s: float
    model_rms_error_m: float

    def at_phase(self, phase: np.ndarray) -> np.ndarray:
        """Command at stride phase in [0, 1) (zero-order hold of the tick sequence)."""
        n = self.cmd_V.shape[0]
        return self.cmd_V[np.floor(np.mod(phase, 1.0) * n + 1e-9).astype(int) % n]


@contextmanager
def _watch_interrupt() -> Iterator[threading.Event]:
    """An event set by a Ctrl-C (SIGINT) that arrives inside the block.

    Python raises KeyboardInterrupt wherever the signal lands, and during a solve that is
    mostly inside CasADi: IPOPT fails the solve (``NonIpopt_Exception_Thrown``) or takes
    the exception for an evaluation error and carries on, CasADi's sparsity colouring falls
    back silently, a conversion turns it into a SystemError. The interrupt would be
    reported as an infeasible reference, or lost. The handler still calls the previous one
    (which raises); outside the main thread, or when Python does not handle SIGINT,
    nothing is installed."""
    hit = threading.Event()
    prev = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(prev):
        yield hit
        return

    def handler(signum, frame):
        hit.set()
        prev(signum, frame)

    signal.signal(signal.SIGINT, handler)
    try:
        yield hit
    finally:
        signal.signal(signal.SIGINT, prev)


def _user_stopped(opti: ca.Opti, exc: RuntimeError) -> bool:
    """Whether a failed solve was stopped by the user (IPOPT ``User_Requested_Stop``)."""
    try:
        status = str(opti.stats().get("return_status", ""))
    except RuntimeError:
        status = ""
    return status == "User_Requested_Stop" or any(
        w in str(exc) for w in ("User_Requested_Stop", "KeyboardInterrupt"))


def _raise_if(interrupted: threading.Event) -> None:
    if interrupted.is_set():
        raise KeyboardInterrupt


def periodic_feedforward(ffm: FeedforwardModel, x_ref: np.ndarray, v_min_V: float,
                         v_max_V: float, w_vel: float = 0.01, w_du: float = 1e-4,
                         load_V: np.ndarray | None = None) -> Feedforward:
    """Solve the periodic trajectory optimisation for one leg's reference ``x_ref`` (N, 4)
    sampled at the N ticks of one stride.

    ``load_V`` (N, 2): a known periodic load on the two actuators, as the drive voltage
    that would exert it, added to the model's input tick by tick (None: the in-air model,
    the paper's and the design's). An experiment's hook (benchmarks/pronk_bound_evidence.py
    learns one from a run); the design does not use it.

    A Ctrl-C during it raises KeyboardInterrupt (never a DesignError), however CasADi and
    IPOPT handled it."""
    with _watch_interrupt() as interrupted:
        try:
            ff = _periodic_feedforward(ffm, x_ref, v_min_V, v_max_V, w_vel, w_du, interrupted,
                                       load_V)
        except Exception:
            if interrupted.is_set():
                raise KeyboardInterrupt from None
            raise
    if interrupted.is_set():  # swallowed where IPOPT recovers from it, and the solve finished
        raise KeyboardInterrupt
    return ff


def _periodic_feedforward(ffm: FeedforwardModel, x_ref: np.ndarray, v_min_V: float,
                          v_max_V: float, w_vel: float, w_du: float,
                          interrupted: threading.Event,
                          load_V: np.ndarray | None = None) -> Feedforward:
    n = x_ref.shape[0]
    opti = ca.Opti()
    X = opti.variable(4, n)
    V = opti.variable(2, n)
    C = opti.variable(2, n)
    A, B, G = ca.DM(ffm.A), ca.DM(ffm.B), ca.DM(ffm.Gamma)
    a, b, u0 = ca.DM(ffm.lag_a), ca.DM(ffm.lag_b), ffm.u0_V
    s_q = max(np.abs(x_ref[:, [0, 2]]).max(), 1e-6)
    s_v = max(np.abs(x_ref[:, [1, 3]]).max(), 1e-6)
    s_c = 10.0
    # The whole stride as matrix expressions (column k is tick k, ``nxt`` its successor,
    # wrapping: the periodicity): one constraint per equation instead of one per tick
    # keeps the graph small; the NLP and its optimum are the tick-by-tick one's.
    def nxt(M):
        return ca.horzcat(M[:, 1:], M[:, :1])
    phi = ca.vertcat(*features([X[0, :], X[2, :]]))    # (7, n)
    load = 0 if load_V is None else ca.DM(np.asarray(load_V, float).reshape(n, 2).T)
    opti.subject_to(nxt(X) == A @ X + B @ (0.5 * (V + nxt(V)) - u0 + load) + G @ phi)
    opti.subject_to(nxt(V) == u0 + ca.repmat(a, 1, n) * (V - u0) + ca.repmat(b, 1, n) * (C - u0))
    R = ca.DM(x_ref.T)
    cost = (ca.sumsqr(X[[0, 2], :] - R[[0, 2], :]) / s_q ** 2
            + w_vel * ca.sumsqr(X[[1, 3], :] - R[[1, 3], :]) / s_v ** 2
            + w_du * ca.sumsqr(nxt(C) - C) / s_c ** 2)
    opti.subject_to(opti.bounded(v_min_V, ca.vec(C), v_max_V))
    opti.minimize(cost / n)
    opti.set_initial(X, x_ref.T)
    opti.set_initial(V, u0)
    opti.set_initial(C, u0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes",
                                                  "max_iter": 200, "tol": 1e-8})
    opti.callback(lambda _: _raise_if(interrupted))  # stops IPOPT after a swallowed Ctrl-C
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
    except RuntimeError as exc:
        if interrupted.is_set() or _user_stopped(opti, exc):
            raise KeyboardInterrupt from None
        raise DesignError(f"feed-forward of transmission {ffm.leg}: the trajectory optimisation "
                        f"failed ({str(exc).splitlines()[-1]}); the reference may be infeasible "
                        "within the drive limits") from None
    solve_s = time.perf_counter() - t0
    xm = np.asarray(sol.value(X)).T
    rms = float(np.sqrt(np.mean((xm[:, [0, 2]] - x_ref[:, [0, 2]]) ** 2)))
    return Feedforward(np.asarray(sol.value(C)).T.reshape(n, 2), xm, solve_s, rms)
