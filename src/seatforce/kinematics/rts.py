"""Kalman filter and Rauch-Tung-Striebel smoother for a linear Gaussian model
with time-varying matrices and missing measurements (Sarkka 2013, Alg. 4.1 and
8.2).  Written out (rather than filterpy's object) to take per-step matrices
and weights without mutable state; checked against filterpy and the dense
batch least-squares solution in the tests.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class RTSResult(NamedTuple):
    """Smoothed means (n, s) and covariances (n, s, s); filtered ones; log-likelihood."""

    mean: np.ndarray
    cov: np.ndarray
    filt_mean: np.ndarray
    filt_cov: np.ndarray
    loglik: float


def rts_smooth(F, Q, H, R, y, m0, P0) -> RTSResult:
    """Filter and smooth x_{k+1} = F_k x_k + w_k, y_k = H_k x_k + v_k.

    Parameters
    ----------
    F, Q : (n-1, s, s) transitions and process noise between samples k and k+1.
    H : (n, m, s) measurement matrices.
    R : (n, m) measurement variances (diagonal R); inf or NaN y = missing.
    y : (n, m) measurements, NaN = missing.
    m0, P0 : (s,), (s, s) prior of x_0.
    """
    n, m, s = H.shape
    xf = np.empty((n, s)); Pf = np.empty((n, s, s))
    xp = np.empty((n, s)); Pp = np.empty((n, s, s))
    x, P = np.asarray(m0, float).copy(), np.asarray(P0, float).copy()
    ll = 0.0
    for k in range(n):
        if k > 0:
            x = F[k - 1] @ x
            P = F[k - 1] @ P @ F[k - 1].T + Q[k - 1]
        xp[k], Pp[k] = x, P
        ok = np.isfinite(y[k]) & np.isfinite(R[k])
        if ok.any():
            Hk = H[k][ok]
            v = y[k][ok] - Hk @ x
            S = Hk @ P @ Hk.T + np.diag(R[k][ok])
            L = np.linalg.cholesky(S)
            K = np.linalg.solve(S, Hk @ P).T
            x = x + K @ v
            P = P - K @ S @ K.T
            P = 0.5 * (P + P.T)
            a = np.linalg.solve(L, v)
            ll -= 0.5 * (a @ a) + np.log(np.diag(L)).sum() + 0.5 * ok.sum() * np.log(2 * np.pi)
        xf[k], Pf[k] = x, P
    xs = xf.copy(); Ps = Pf.copy()
    for k in range(n - 2, -1, -1):
        G = np.linalg.solve(Pp[k + 1], F[k] @ Pf[k]).T
        xs[k] = xf[k] + G @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + G @ (Ps[k + 1] - Pp[k + 1]) @ G.T
        Ps[k] = 0.5 * (Ps[k] + Ps[k].T)
    return RTSResult(xs, Ps, xf, Pf, float(ll))
