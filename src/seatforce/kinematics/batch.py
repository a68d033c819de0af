"""The same linear Gaussian smoothing problem solved in one piece: the
maximum a posteriori trajectory of

    J(x) = |x_0 - m0|^2_{P0^-1} + sum |x_{k+1} - F_k x_k|^2_{Q_k^-1}
           + sum |y_k - H_k x_k|^2_{W_k}

whose normal equations are block tridiagonal, solved by a banded Cholesky
factorisation (LAPACK pbtrf via scipy) in O(n).  For a linear model its
solution equals the RTS smoother's mean, and the log-determinant of the
factor gives the exact marginal likelihood,

    log p(y) = log p(y | x*) + log p(x*) - log p(x* | y),

which makes maximum-likelihood tuning of the noise levels cheap.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded


class BatchResult(NamedTuple):
    mean: np.ndarray      # (n, s)
    loglik: float
    chol: np.ndarray      # banded upper Cholesky factor of the posterior precision
    objective: float
    D: np.ndarray | None = None     # (n, s, s) diagonal blocks of the posterior precision
    O: np.ndarray | None = None     # (n-1, s, s) its super-diagonal blocks


def _to_banded(D, O):
    n, s, _ = D.shape
    u = 2 * s - 1
    ab = np.zeros((u + 1, n * s))
    a, b = np.triu_indices(s)
    cols = (np.arange(n)[:, None] * s + b[None, :]).ravel()
    rows = (u + a - b)[None, :].repeat(n, 0).ravel()
    ab[rows, cols] = D[:, a, b].ravel()
    if n > 1:
        a2, b2 = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
        a2, b2 = a2.ravel(), b2.ravel()
        cols = (np.arange(1, n)[:, None] * s + b2[None, :]).ravel()
        rows = (u + a2 - b2 - s)[None, :].repeat(n - 1, 0).ravel()
        ab[rows, cols] = O[:, a2, b2].ravel()
    return ab


def _banded_matvec(ab, x):
    """y = A x for a symmetric A in upper banded storage ab[u + i - j, j] = A[i, j]."""
    u = ab.shape[0] - 1
    N = x.size
    y = ab[u] * x
    for k in range(1, u + 1):
        band = ab[u - k, k:]          # A[j - k, j] for j = k..N-1
        y[:N - k] += band * x[k:]     # upper part: row j-k, column j
        y[k:] += band * x[:N - k]     # its mirror
    return y


def batch_smooth(F, Q, H, W, y, m0, P0, *, Qi=None, logdet_Q=None) -> BatchResult:
    """MAP trajectory and exact log-likelihood of the linear model.

    Parameters
    ----------
    F, Q : (n-1, s, s); H : (n, m, s); W : (n, m) measurement precisions
        (1/variance; 0 for a missing or rejected sample); y : (n, m) (NaN
        allowed where W is 0); m0, P0 : prior of x_0.
    Qi, logdet_Q : the inverses and log-determinants of Q, if known.
    """
    n, m, s = H.shape
    y0 = np.where(W > 0, y, 0.0)
    if Qi is None:
        Qi = np.linalg.inv(Q)
    P0i = np.linalg.inv(P0)
    HtW = np.transpose(H, (0, 2, 1)) * W[:, None, :]
    D = HtW @ H
    eta = np.einsum("nsm,nm->ns", HtW, y0)
    D[0] += P0i
    eta[0] += P0i @ m0
    FtQi = np.transpose(F, (0, 2, 1)) @ Qi
    D[:-1] += FtQi @ F
    D[1:] += Qi
    O = -FtQi
    ab = _to_banded(D, O)
    c = cholesky_banded(ab, lower=False)
    b = eta.ravel()
    x = cho_solve_banded((c, False), b)
    for _ in range(2):   # iterative refinement: the white-snap model is stiff (cond ~ 1e11)
        x = x + cho_solve_banded((c, False), b - _banded_matvec(ab, x))
    x = x.reshape(n, s)
    # objective and likelihood
    r0 = x[0] - m0
    w = x[1:] - np.einsum("nij,nj->ni", F, x[:-1])
    v = y0 - np.einsum("nms,ns->nm", H, x)
    Jx = r0 @ P0i @ r0 + np.einsum("ni,nij,nj->", w, Qi, w) + np.sum(W * v**2)
    u = 2 * s - 1
    logdet_post = 2.0 * np.log(c[u]).sum()
    _, ld_P0 = np.linalg.slogdet(P0)
    ld_Q = np.linalg.slogdet(Q)[1] if logdet_Q is None else logdet_Q
    obs = W > 0
    ll = (-0.5 * Jx + 0.5 * np.log(W[obs]).sum() - 0.5 * obs.sum() * np.log(2 * np.pi)
          - 0.5 * ld_P0 - 0.5 * ld_Q.sum() - 0.5 * logdet_post)
    return BatchResult(x, float(ll), c, float(Jx), D, O)
