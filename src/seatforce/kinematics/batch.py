"""The same linear Gaussian smoothing problem solved in one piece: the
maximum a posteriori trajectory of

    J(x) = |x_0 - m0|^2_{P0^-1} + sum |x_{k+1} - F_k x_k|^2_{Q_k^-1}
           + sum |y_k - H_k x_k|^2_{W_k}

whose normal equations are block tridiagonal, solved by a banded Cholesky
factorisation (LAPACK pbtrf via scipy, :mod:`seatforce.linalg`) in O(n).  For a linear model its
solution equals the RTS smoother's mean, and the log-determinant of the
factor gives the exact marginal likelihood,

    log p(y) = log p(y | x*) + log p(x*) - log p(x* | y),

which makes maximum-likelihood tuning of the noise levels cheap.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..linalg import Factor, cholesky


class BatchResult(NamedTuple):
    mean: np.ndarray      # (n, s)
    loglik: float
    factor: Factor        # banded Cholesky factor of the posterior precision
    objective: float
    D: np.ndarray | None = None     # (n, s, s) diagonal blocks of the posterior precision
    O: np.ndarray | None = None     # (n-1, s, s) its super-diagonal blocks

    def marginals(self) -> np.ndarray:
        """Posterior covariances (n, s, s) of the states (selected inversion)."""
        return self.factor.inverse_blocks()


def batch_smooth(F, Q, H, W, y, m0, P0, *, Qi=None, logdet_Q=None, P0i=None, loglik: bool = True) -> BatchResult:
    """MAP trajectory and exact log-likelihood of the linear model.

    Parameters
    ----------
    F, Q : (n-1, s, s); H : (n, m, s); W : (n, m) measurement precisions
        (1/variance; 0 for a missing or rejected sample); y : (n, m) (NaN
        allowed where W is 0); m0, P0 : prior of x_0.
    Qi, logdet_Q, P0i : the inverses and log-determinants of Q and the
        inverse of P0, if known.
    loglik : False leaves out the objective and the likelihood (NaN): a
        Gauss-Newton step needs the mean only.
    """
    n, m, s = H.shape
    y0 = np.where(W > 0, y, 0.0)
    if Qi is None:
        Qi = np.linalg.inv(Q)
    if P0i is None:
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
    fac = cholesky(D, O)
    # iterative refinement: the white-snap model is stiff (cond ~ 1e11)
    x = fac.solve(eta, refine=2)
    if not loglik:
        return BatchResult(x, float("nan"), fac, float("nan"), D, O)
    # objective and likelihood
    r0 = x[0] - m0
    w = x[1:] - np.einsum("nij,nj->ni", F, x[:-1])
    v = y0 - np.einsum("nms,ns->nm", H, x)
    Jx = r0 @ P0i @ r0 + np.einsum("ni,nij,nj->", w, Qi, w) + np.sum(W * v**2)
    _, ld_P0 = np.linalg.slogdet(P0)
    ld_Q = np.linalg.slogdet(Q)[1] if logdet_Q is None else logdet_Q
    obs = W > 0
    ll = (-0.5 * Jx + 0.5 * np.log(W[obs]).sum() - 0.5 * obs.sum() * np.log(2 * np.pi)
          - 0.5 * ld_P0 - 0.5 * np.sum(ld_Q) - 0.5 * fac.logdet)
    return BatchResult(x, float(ll), fac, float(Jx), D, O)
