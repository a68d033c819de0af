"""The friction coefficients from the data: Gauss-Newton on their profile
posterior (``docs/estimation.md``, "Friction coefficients").

With the coefficients fixed the estimate is the convex QP of :mod:`.qp`; mu
enters its cost only through the friction terms

    1/2 sum_k w_k (F_T,k - c_k F_N,k)^2,   c_k = -mu th_k,   th_k = E[tanh(ds_k / v)],

so the joint problem in (x, mu) is bilinear.  It is solved over mu alone:
the profile cost J*(mu) = min_x J(x; mu) + prior(mu) has, by the envelope
theorem, the gradient dJ/dmu at x*(mu), and its Gauss-Newton curvature is
the Schur complement of the joint Hessian,

    I(mu) = sum_k w_k (th_k F_N,k)^2 - G^T H^-1 G + Lambda_prior,

G the cross derivative d^2 J / dx dmu (two columns, one per coefficient),
H the QP's block-tridiagonal Hessian.  I^-1 is the Laplace posterior
covariance of mu (jointly with the forces), and I without the prior says
how much the data alone know: too little, and the coefficient is left at its
prior ("not identifiable").

The coefficients are parametrised mu = mu_0 + P theta: P = identity (each
its own), or P = (1, 1)^T (one per-session offset), or a subset of the
columns (those the data identify).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.dynamics import IDX
from .qp import QPTerms

_CONTACTS = ((IDX["F_BN"], IDX["F_BT"]), (IDX["F_CN"], IDX["F_CT"]))


@dataclass(frozen=True)
class ProfileDerivatives:
    """At one (x, mu): grad (p,) of the data's part of the profile cost,
    info (p, p) its Gauss-Newton curvature (the data's information about theta)."""

    grad: np.ndarray
    info: np.ndarray


def _weights(v):
    ok = np.isfinite(v)
    return np.where(ok, 1.0 / np.where(ok, v, 1.0), 0.0)


def profile_derivatives(T: QPTerms, x, th, P, fac, *, schur: bool = True) -> ProfileDerivatives:
    """Gradient and Gauss-Newton curvature of the profile cost in theta.

    Parameters
    ----------
    T : the QP's terms at the current coefficients; x : (n, 12) its minimiser.
    th : (n, 2) E[tanh(ds/v)] at B and C (c = -mu th).
    P : (2, p) d(mu_B, mu_C)/d theta.
    fac : the banded Cholesky factor (:func:`seatforce.linalg.cholesky`) of the
        Hessian with the seat-off F_BN, F_BT pinned.
    schur : False leaves out -G^T H^-1 G: the curvature with x held fixed, i.e.
        alternating minimisation (kept to compare; it converges slowly where
        forces and coefficients are correlated, docs/estimation.md).
    """
    n = x.shape[0]
    p = P.shape[1]
    grad = np.zeros(p)
    info = np.zeros((p, p))
    G = np.zeros((n, 12, p))
    for j, ((iN, iT), c, v) in enumerate(zip(_CONTACTS, (T.c_B, T.c_C), (T.v_B, T.v_C))):
        w = _weights(v)
        a = th[:, j] * x[:, iN]                  # d r / d mu_j, r = F_T - c F_N
        r = x[:, iT] - c * x[:, iN]
        grad += np.sum(w * r * a) * P[j]
        info += np.sum(w * a * a) * np.outer(P[j], P[j])
        G[:, iT, :] += (w * a)[:, None] * P[j][None, :]
        G[:, iN, :] += (-w * a * c)[:, None] * P[j][None, :]
    if schur:
        HiG = fac.solve(G)                                   # (n, 12, p)
        info = info - np.einsum("nip,niq->pq", G, HiG)
    return ProfileDerivatives(grad, 0.5 * (info + info.T))


def parametrisation(model: str, free) -> np.ndarray:
    """P (2, p) of mu = mu_0 + P theta: "separate" gives one column per free
    coefficient (free: (bool, bool) for mu_B, mu_C), "offset" one shared column."""
    if model == "offset":
        col = np.array([[1.0 if free[0] else 0.0], [1.0 if free[1] else 0.0]])
        return col if col.any() else np.zeros((2, 0))
    if model != "separate":
        raise ValueError(f"unknown mu_model {model!r}")
    return np.eye(2)[:, [j for j in range(2) if free[j]]]


def prior_precision(P, sd) -> np.ndarray:
    """Prior precision of theta: each coefficient (or the shared offset) ~ N(0, sd^2)."""
    p = P.shape[1]
    return np.eye(p) / sd**2 if p else np.zeros((0, 0))


def gauss_newton_step(d: ProfileDerivatives, theta, Lam, *, max_step: float):
    """The step on theta of the profile posterior, limited to max_step per coefficient."""
    H = d.info + Lam
    step = -np.linalg.solve(H, d.grad + Lam @ theta)
    big = np.abs(step).max(initial=0.0)
    if big > max_step:
        step *= max_step / big
    return step
