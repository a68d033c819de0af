"""Linear state-space model of smooth motion: each degree of freedom carries
(q, dq, ..., d^{p-1} q) driven by continuous white noise on d^p q.

p = 3 is the white-jerk model (angle, rate, acceleration), p = 4 the
white-snap model (adds jerk).  Discretisation for a step dt (Sarkka 2013,
"Bayesian filtering and smoothing", sec. 4.3, the integrated-Wiener process):

    F_ij = dt^(j-i) / (j-i)!                    (j >= i)
    Q_ij = q_c dt^(2p-1-i-j) / ((p-1-i)! (p-1-j)! (2p-1-i-j))

with q_c the spectral density of the driving noise ((rad/s^p)^2 s).

To keep the matrices well conditioned at small dt, the solvers work in the
scaled state z_i = x_i tau^i (tau a typical step); :func:`scaling` gives
the diagonal D with x = D z.
"""
from __future__ import annotations

from math import factorial

import numpy as np


def transition(dt: float, p: int) -> np.ndarray:
    """F (p, p) of one degree of freedom for a step dt."""
    F = np.zeros((p, p))
    for i in range(p):
        for j in range(i, p):
            F[i, j] = dt ** (j - i) / factorial(j - i)
    return F


def process_noise(dt: float, p: int, q_c: float = 1.0) -> np.ndarray:
    """Q (p, p) of one degree of freedom for a step dt and spectral density q_c."""
    Q = np.empty((p, p))
    for i in range(p):
        for j in range(p):
            e = 2 * p - 1 - i - j
            Q[i, j] = q_c * dt**e / (factorial(p - 1 - i) * factorial(p - 1 - j) * e)
    return Q


def scaling(p: int, tau: float) -> np.ndarray:
    """D (p,) with x_i = D_i z_i, D_i = tau^-i."""
    return tau ** -np.arange(p, dtype=float)


def block_model(dts, p: int, q_c) -> tuple[np.ndarray, np.ndarray]:
    """Transitions and unit-free process noise of d independent degrees of freedom.

    Parameters
    ----------
    dts : (n-1,) steps between samples (s).
    q_c : (d,) spectral densities.

    Returns
    -------
    F, Q : (n-1, d p, d p), block diagonal per step, state ordered
        [dof0: q, dq, ...; dof1: q, dq, ...].
    """
    q_c = np.atleast_1d(np.asarray(q_c, float))
    d = q_c.size
    m = len(dts)
    F = np.zeros((m, d * p, d * p)); Q = np.zeros((m, d * p, d * p))
    uniq, inv = np.unique(np.round(np.asarray(dts, float), 12), return_inverse=True)
    Fu = np.stack([transition(dt, p) for dt in uniq]); Qu = np.stack([process_noise(dt, p) for dt in uniq])
    for k in range(d):
        sl = slice(k * p, (k + 1) * p)
        F[:, sl, sl] = Fu[inv]
        Q[:, sl, sl] = q_c[k] * Qu[inv]
    return F, Q
