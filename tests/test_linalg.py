"""The block-tridiagonal linear algebra against dense numpy."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from seatforce import linalg


def _random_spd(rng, n, b, *, cond_scale=1.0):
    M = rng.normal(size=(n * b, n * b))
    # block-tridiagonal SPD: G^T G with G block-bidiagonal, plus a ridge
    G = np.zeros((n * b, n * b))
    for k in range(n):
        G[k * b:(k + 1) * b, k * b:(k + 1) * b] = M[k * b:(k + 1) * b, k * b:(k + 1) * b]
        if k + 1 < n:
            G[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b] = M[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b]
    A = G.T @ G + 0.1 * np.eye(n * b)
    A *= cond_scale
    D = np.stack([A[k * b:(k + 1) * b, k * b:(k + 1) * b] for k in range(n)])
    O = np.stack([A[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b] for k in range(n - 1)]) if n > 1 \
        else np.zeros((0, b, b))
    return A, D, O


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 40), b=st.integers(1, 6), seed=st.integers(0, 10_000))
def test_against_dense(n, b, seed):
    rng = np.random.default_rng(seed)
    A, D, O = _random_spd(rng, n, b)
    f = linalg.cholesky(D, O)
    r = rng.normal(size=(n, b))
    R3 = rng.normal(size=(n, b, 3))
    np.testing.assert_allclose(linalg.matvec(D, O, r).ravel(), A @ r.ravel(), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(linalg.matvec(D, O, R3).reshape(-1, 3), A @ R3.reshape(-1, 3), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(f.solve(r).ravel(), np.linalg.solve(A, r.ravel()), rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(f.solve(R3, refine=1).reshape(-1, 3), np.linalg.solve(A, R3.reshape(-1, 3)),
                               rtol=1e-7, atol=1e-9)
    assert f.logdet == pytest.approx(np.linalg.slogdet(A)[1], rel=1e-9, abs=1e-9)
    Ai = np.linalg.inv(A)
    dense_blocks = np.stack([Ai[k * b:(k + 1) * b, k * b:(k + 1) * b] for k in range(n)])
    np.testing.assert_allclose(f.inverse_blocks(), dense_blocks, rtol=1e-7, atol=1e-9)
    # the factor's blocks rebuild the matrix
    Rb, Bb = f.blocks()
    U = np.zeros_like(A)
    for k in range(n):
        U[k * b:(k + 1) * b, k * b:(k + 1) * b] = Rb[k]
        if k + 1 < n:
            U[k * b:(k + 1) * b, (k + 1) * b:(k + 2) * b] = Bb[k]
    np.testing.assert_allclose(U.T @ U, A, rtol=1e-9, atol=1e-9)


def test_banded_layout():
    rng = np.random.default_rng(1)
    A, D, O = _random_spd(rng, 5, 3)
    ab = linalg.banded(D, O)
    u = ab.shape[0] - 1
    for i in range(A.shape[0]):
        for j in range(i, min(A.shape[0], i + u + 1)):
            assert ab[u + i - j, j] == pytest.approx(A[i, j])


def test_not_positive_definite_raises():
    D = np.array([[[1.0]], [[-1.0]]]); O = np.array([[[0.0]]])
    with pytest.raises(np.linalg.LinAlgError):
        linalg.cholesky(D, O)


def test_inverse_blocks_of_a_long_matrix():
    # many chunks of the scan, the last one padded (n = 23^2 - 6)
    rng = np.random.default_rng(5)
    A, D, O = _random_spd(rng, 523, 2)
    Ai = np.linalg.inv(A)
    dense_blocks = np.stack([Ai[2 * k:2 * k + 2, 2 * k:2 * k + 2] for k in range(523)])
    np.testing.assert_allclose(linalg.cholesky(D, O).inverse_blocks(), dense_blocks, rtol=1e-7, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 30), b=st.integers(1, 5), cut=st.integers(1, 30), seed=st.integers(0, 10_000))
def test_whiten_and_logdet_blocks_split_the_quadratic_form_causally(n, b, cut, seed):
    """|U^-T r|^2 = r^T A^-1 r and the blocks' log-determinants sum to log det A; and both are
    causal: the first k blocks of a leading sub-matrix (the first `cut` blocks of A and r) are
    those of the whole, so a window's core adds up what the whole recording's does."""
    rng = np.random.default_rng(seed)
    A, D, O = _random_spd(rng, n, b)
    r = rng.normal(size=(n, b))
    f = linalg.cholesky(D, O)
    w = f.whiten(r)
    assert np.sum(w**2) == pytest.approx(r.ravel() @ np.linalg.solve(A, r.ravel()), rel=1e-8)
    assert f.logdet_blocks().sum() == pytest.approx(np.linalg.slogdet(A)[1], rel=1e-9, abs=1e-9)
    k = min(cut, n)
    sub = linalg.cholesky(D[:k], O[:k - 1])
    np.testing.assert_allclose(sub.whiten(r[:k]), w[:k], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(sub.logdet_blocks(), f.logdet_blocks()[:k], rtol=1e-10, atol=1e-10)
