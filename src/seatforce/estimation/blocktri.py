"""Symmetric positive definite block-tridiagonal matrices: solves and the
diagonal blocks of the inverse (selected inversion), in O(n) block operations.

H has diagonal blocks D_k (b x b) and super-diagonal blocks B_k = H[k, k+1].
Forward elimination S_0 = D_0, S_k = D_k - B_{k-1}^T S_{k-1}^-1 B_{k-1};
the marginal covariance blocks follow backwards:
Sigma_{n-1} = S_{n-1}^-1, Sigma_k = S_k^-1 + G_k Sigma_{k+1} G_k^T with
G_k = S_k^-1 B_k (the same recursion as the RTS smoother's).
"""
from __future__ import annotations

import numpy as np


def _factor(D, B):
    n = D.shape[0]
    S_inv = np.empty_like(D)
    S = D[0]
    S_inv[0] = np.linalg.inv(S)
    for k in range(1, n):
        S = D[k] - B[k - 1].T @ S_inv[k - 1] @ B[k - 1]
        S_inv[k] = np.linalg.inv(S)
    return S_inv


def blocktri_solve(D, B, r, *, S_inv=None):
    """Solve H x = r for r of shape (n, b) or (n, b, m)."""
    if S_inv is None:
        S_inv = _factor(D, B)
    n = D.shape[0]
    y = np.array(r, float, copy=True)
    for k in range(1, n):
        y[k] = y[k] - B[k - 1].T @ (S_inv[k - 1] @ y[k - 1])
    x = np.empty_like(y)
    x[-1] = S_inv[-1] @ y[-1]
    for k in range(n - 2, -1, -1):
        x[k] = S_inv[k] @ (y[k] - B[k] @ x[k + 1])
    return x


def blocktri_marginals(D, B, *, S_inv=None):
    """Diagonal blocks (n, b, b) of H^-1."""
    if S_inv is None:
        S_inv = _factor(D, B)
    n = D.shape[0]
    Sig = np.empty_like(D)
    Sig[-1] = S_inv[-1]
    for k in range(n - 2, -1, -1):
        G = S_inv[k] @ B[k]
        Sig[k] = S_inv[k] + G @ Sig[k + 1] @ G.T
    return Sig


def factor(D, B):
    """The forward factor, to reuse across solves and the marginals."""
    return _factor(D, B)
