"""Combined deterministic-stochastic subspace identification (N4SID).

Van Overschee & De Moor, "N4SID: Subspace algorithms for the identification of combined
deterministic-stochastic systems", Automatica 30(1), 1994 (their Algorithm 1, with the
robust Pi_{Uf-perp} column weighting before the SVD).

Memory grows linearly with the record: the block Hankel matrix
``H = [U_{0|2i-1}; Y_{0|2i-1}]`` (2 i (m + l) rows, j columns) is never formed. Its
triangular factor ``H = L Q`` (LQ decomposition, ``Q`` orthonormal rows) is accumulated by
a streaming QR over column blocks, so only an (r x r) triangle and one block are held.
Every row signal of ``H`` is then represented by its row of ``L``, and every projection
the algorithm needs is a least-squares problem between such representations:
``A / B = (L_A L_B^T)(L_B L_B^T)^+ B``.

Model identified (innovation-free form, zero feedthrough enforced)::

    x_{k+1} = A x_k + B u_k + w_k
    y_k     = C x_k + v_k,      cov([w; v]) = [[Qw, S], [S^T, Rv]]

A and C come from the extended observability matrix of the weighted oblique projection
(shift invariance); B is then the least-squares solution of the simulation error, which,
unlike Algorithm 1's state-sequence regression, stays unbiased for band-limited
(multisine) excitation; the noise covariances come from the N4SID state sequences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class N4sidResult:
    """Identified discrete-time model and residual covariances (see module docstring)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Qw: np.ndarray          # process-noise covariance
    Rv: np.ndarray          # output-noise covariance
    S: np.ndarray           # cross covariance
    singular_values: np.ndarray  # of the weighted oblique projection, for order selection


class N4sidError(ValueError):
    """The data cannot support the requested identification (message says why)."""


def _hankel_lq(u: np.ndarray, y: np.ndarray, i: int, block: int = 4096) -> np.ndarray:
    """Lower-triangular L with H = L Q for the block Hankel of [u; y], scaled by 1/sqrt(j).

    ``u`` (N, m), ``y`` (N, l). Rows of H: u_0..u_{2i-1} blocks, then y_0..y_{2i-1} blocks.
    """
    n, m = u.shape
    l = y.shape[1]
    j = n - 2 * i + 1
    r = 2 * i * (m + l)
    R = np.zeros((0, r))
    for start in range(0, j, block):
        stop = min(start + block, j)
        cols = np.empty((stop - start, r))  # block of H^T: one row per Hankel column
        for b in range(2 * i):
            cols[:, b * m:(b + 1) * m] = u[start + b:stop + b]
        off = 2 * i * m
        for b in range(2 * i):
            cols[:, off + b * l:off + (b + 1) * l] = y[start + b:stop + b]
        R = np.linalg.qr(np.vstack([R, cols]), mode="r")
    return R.T / np.sqrt(j)


def _proj_coeffs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Coefficients K with a ~ K b (least squares in the row space), K = a b^T (b b^T)^+."""
    return np.linalg.lstsq(b.T, a.T, rcond=None)[0].T


def n4sid(u: np.ndarray, y: np.ndarray, order: int, block_rows: int = 10) -> N4sidResult:
    """Identify an ``order``-state model from inputs ``u`` (N, m) and outputs ``y`` (N, l).

    ``block_rows`` (i) must exceed the order divided by the number of outputs; 10 is ample
    for a 4-state model at 2.5 kHz. Raises :class:`N4sidError` when the record is too short,
    holds non-finite values, or does not excite ``order`` states.
    """
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    if u.ndim != 2 or y.ndim != 2 or u.shape[0] != y.shape[0]:
        raise N4sidError(f"u and y must be (N, m) and (N, l) with the same N, got {u.shape}, {y.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise N4sidError("data holds non-finite values (NaN or inf)")
    m, l, i = u.shape[1], y.shape[1], block_rows
    if i * l < order + l:
        raise N4sidError(f"block_rows={i} too small for order {order} with {l} outputs")
    r = 2 * i * (m + l)
    if u.shape[0] - 2 * i + 1 < 4 * r:
        raise N4sidError(f"record of {u.shape[0]} samples is too short: need at least "
                         f"{4 * r + 2 * i - 1} for block_rows={i} with {m} inputs, {l} outputs")
    L = _hankel_lq(u, y, i)
    U = lambda a, b: L[a * m:(b + 1) * m]  # noqa: E731  rows of U_{a|b}
    off = 2 * i * m
    Y = lambda a, b: L[off + a * l:off + (b + 1) * l]  # noqa: E731

    def oblique(yf, uf, wp):
        k = _proj_coeffs(yf, np.vstack([wp, uf]))
        return k[:, :wp.shape[0]] @ wp  # Yf /_{Uf} Wp

    wp = np.vstack([U(0, i - 1), Y(0, i - 1)])
    uf = U(i, 2 * i - 1)
    o_i = oblique(Y(i, 2 * i - 1), uf, wp)
    # Robust weighting: remove the future-input row space before the SVD.
    o_w = o_i - _proj_coeffs(o_i, uf) @ uf
    us, sv, _ = np.linalg.svd(o_w, full_matrices=False)
    if sv[0] <= 0 or sv[order - 1] < 1e-10 * sv[0]:
        raise N4sidError(f"the data do not excite {order} states (singular values "
                         f"{np.array2string(sv[:order + 2], precision=3)}); excite both inputs "
                         "over the frequency band of the modes")
    gam = us[:, :order] * np.sqrt(sv[:order])
    # A and C from the shift invariance of the extended observability matrix.
    C = gam[:l]
    A = np.linalg.lstsq(gam[:-l], gam[l:], rcond=None)[0]
    # B and the initial state by least squares on the simulation (output) error: y is
    # linear in (x0, B) given (A, C). Unlike the state-sequence regression this stays
    # unbiased for band-limited (coloured) excitation.
    B, _ = _input_matrix(A, C, u, y)
    # Residual covariances from the N4SID state sequences with the final (A, B, C).
    wp_p = np.vstack([U(0, i), Y(0, i)])
    o_im1 = oblique(Y(i + 1, 2 * i - 1), U(i + 1, 2 * i - 1), wp_p)
    x_i = np.linalg.pinv(gam) @ o_i
    x_ip = np.linalg.pinv(gam[:-l]) @ o_im1
    rw = x_ip - A @ x_i - B @ U(i, i)
    rv = Y(i, i) - C @ x_i
    return N4sidResult(A=A, B=B, C=C, Qw=rw @ rw.T, Rv=rv @ rv.T, S=rw @ rv.T,
                       singular_values=sv)


def _input_matrix(A: np.ndarray, C: np.ndarray, u: np.ndarray, y: np.ndarray,
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares (B, x0) for y_k = C A^k x0 + sum C A^(k-1-t) B u_t (zero feedthrough)."""
    n, m = A.shape[0], u.shape[1]
    N, l = y.shape
    cols = np.empty((N, l, n * m + n))
    # response to each element of B (input j through state p), then to each x0 element
    for j in range(m):
        x = np.zeros((n, n))  # column p: state driven through e_p
        for k in range(N):
            cols[k, :, j * n:(j + 1) * n] = C @ x
            x = A @ x + np.eye(n) * u[k, j]
    x = np.eye(n)
    for k in range(N):
        cols[k, :, n * m:] = C @ x
        x = A @ x
    theta = np.linalg.lstsq(cols.reshape(N * l, -1), y.reshape(-1), rcond=None)[0]
    B = theta[:n * m].reshape(m, n).T
    return B, theta[n * m:]


def to_state_coordinates(res: N4sidResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Similarity transform to coordinates where C = I (needs as many outputs as states).

    Returns (A, B, W) with ``W`` the process-noise covariance in the new coordinates.
    """
    C = res.C
    if C.shape[0] != C.shape[1]:
        raise N4sidError("C = I needs as many outputs as states")
    if np.linalg.cond(C) > 1e10:
        raise N4sidError("the identified output map is singular: the states are not measured")
    Ti = np.linalg.inv(C)
    return C @ res.A @ Ti, C @ res.B, C @ res.Qw @ C.T
