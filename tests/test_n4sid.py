"""N4SID: against a known system, against the nfoursid package, and its error cases."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.linalg import expm

from hamrgen.ident.n4sid import N4sidError, _hankel_lq, n4sid, to_state_coordinates


def two_mode_system(h=4e-4):
    """Discretised pair of coupled, lightly damped modes (90 and 105 Hz), 2 inputs."""
    w1, w2, z = 2 * np.pi * 90, 2 * np.pi * 105, 0.08
    Ac = np.zeros((4, 4))
    Ac[0, 1] = Ac[2, 3] = 1
    Ac[1, 0], Ac[1, 1], Ac[1, 2] = -w1 ** 2, -2 * z * w1, 0.1 * w1 ** 2
    Ac[3, 2], Ac[3, 3], Ac[3, 0] = -w2 ** 2, -2 * z * w2, 0.05 * w2 ** 2
    Bc = np.zeros((4, 2))
    Bc[1, 0], Bc[3, 1] = 1e-2 * w1 ** 2 * 1e-4, 1e-2 * w2 ** 2 * 1e-4
    M = expm(np.block([[Ac, Bc], [np.zeros((2, 6))]]) * h)
    return M[:4, :4], M[:4, 4:]


def simulate(A, B, u, rng, w_std, v_std):
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], A.shape[0]))
    for k in range(u.shape[0]):
        y[k] = x
        x = A @ x + B @ u[k] + rng.standard_normal(A.shape[0]) * w_std
    return y + rng.standard_normal(y.shape) * v_std


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    A, B = two_mode_system()
    u = rng.standard_normal((8000, 2)) * 50
    y = simulate(A, B, u, rng, 1e-7 * np.array([1, 300, 1, 300]), 1e-8)
    return A, B, u, y


def sorted_eigs(A):
    e = np.linalg.eigvals(A)
    return e[np.lexsort((e.imag, e.real))]


def test_recovers_known_system_in_physical_coordinates(data):
    A, B, u, y = data
    s = y.std(0)
    res = n4sid(u, y / s, 4, 10)
    Ai, Bi, W = to_state_coordinates(res)
    Ai, Bi = np.diag(s) @ Ai @ np.diag(1 / s), np.diag(s) @ Bi
    assert np.max(np.abs(sorted_eigs(Ai) - sorted_eigs(A))) < 1e-4
    assert np.allclose(Ai, A, atol=2e-3 * np.abs(A).max())
    assert np.allclose(Bi, B, rtol=0.02, atol=0.02 * np.abs(B).max())
    assert np.all(np.linalg.eigvalsh(0.5 * (W + W.T)) > -1e-12)


def test_same_eigenvalues_as_nfoursid(data):
    """Tolerance: 1e-3 on each eigenvalue (|z| ~ 0.97) on 8000 noisy samples."""
    from nfoursid.nfoursid import NFourSID

    A, B, u, y = data
    s = y.std(0)
    ys = y / s
    df = pd.DataFrame(np.c_[u, ys], columns=["u0", "u1", "y0", "y1", "y2", "y3"])
    ref = NFourSID(df, output_columns=["y0", "y1", "y2", "y3"], input_columns=["u0", "u1"],
                   num_block_rows=10)
    ref.subspace_identification()
    ss, _ = ref.system_identification(rank=4)
    ours = n4sid(u, ys, 4, 10)
    d = np.abs(sorted_eigs(ours.A) - sorted_eigs(ss.a))
    assert d.max() < 1e-3, d
    assert np.abs(sorted_eigs(ours.A) - sorted_eigs(A)).max() < 1e-3


def test_streaming_lq_equals_direct_factorisation():
    rng = np.random.default_rng(1)
    u, y = rng.standard_normal((900, 2)), rng.standard_normal((900, 3))
    i = 4
    L = _hankel_lq(u, y, i, block=97)  # many blocks
    j = 900 - 2 * i + 1
    H = np.vstack([np.vstack([u[b:b + j].T for b in range(2 * i)]),
                   np.vstack([y[b:b + j].T for b in range(2 * i)])]) / np.sqrt(j)
    assert np.allclose(L @ L.T, H @ H.T, atol=1e-10)
    assert np.allclose(np.triu(L, 1), 0)


@pytest.mark.parametrize("case, words", [
    ("short", "too short"),
    ("nan", "non-finite"),
    ("unexcited", "do not excite"),
    ("shape", "same N"),
])
def test_errors(data, case, words):
    A, B, u, y = data
    if case == "short":
        u, y = u[:200], y[:200]
    elif case == "nan":
        y = y.copy()
        y[10, 1] = np.nan
    elif case == "unexcited":
        u = np.zeros_like(u)
        y = np.outer(np.sin(np.arange(len(y)) * 0.01), np.ones(4))  # one mode only
    elif case == "shape":
        u = u[:-1]
    with pytest.raises(N4sidError, match=words):
        n4sid(u, y, 4, 10)
