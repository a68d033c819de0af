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

The search (:func:`estimate_friction`) sees the data only through an
``evaluate`` function: the profile derivatives at given coefficients, summed
over the spans of a recording (one span for a whole trial; the cores of the
windows of a long one, each window's Schur term computed with its margins).
Information is additive over frames, so a recording's coefficients are the
same whichever way it is cut.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Sequence

import numpy as np

from ..model.body import Chair
from . import persistence
from .options import EstimationOptions
from .qp import QPTerms, friction_precision, tri_mult
from .results import FrictionEstimate


@dataclass(frozen=True)
class ProfileDerivatives:
    """At one (x, mu): grad (p,) of the data's part of the profile cost,
    info (p, p) its Gauss-Newton curvature (the data's information about theta);
    log_evidence (m,): the log-evidence at each persistence asked for
    (:mod:`.persistence`), or None."""

    grad: np.ndarray
    info: np.ndarray
    log_evidence: np.ndarray | None = None


def profile_derivatives(T: QPTerms, x, th, P, fac, *, schur: bool = True, rows: slice | None = None
                        ) -> ProfileDerivatives:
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
    rows : the frames whose terms count (a window's core; None: all): the
        solve with H^-1 still sees the whole span, so a core's Schur term
        carries the coupling to the frames beyond it.
    """
    n = x.shape[0]
    p = P.shape[1]
    keep = slice(None) if rows is None else rows
    grad = np.zeros(p)
    info = np.zeros((p, p))
    G = np.zeros((n, 12, p))
    for j, ((iN, iT), c, v, rho) in enumerate(T.friction()):
        q0, q1 = friction_precision(v, rho)
        a = th[:, j] * x[:, iN]                  # d r / d mu_j, r = F_T - c F_N
        Qa = tri_mult(q0, q1, a)
        Qr = tri_mult(q0, q1, x[:, iT] - c * x[:, iN])
        grad += np.sum((Qr * a)[keep]) * P[j]
        info += np.sum((Qa * a)[keep]) * np.outer(P[j], P[j])
        G[:, iT, :] += Qa[:, None] * P[j][None, :]
        G[:, iN, :] += (-Qa * c)[:, None] * P[j][None, :]
    if schur:
        HiG = fac.solve(G)                                   # (n, 12, p)
        info = info - np.einsum("nip,niq->pq", G[keep], HiG[keep])
    return ProfileDerivatives(grad, 0.5 * (info + info.T))


def sum_derivatives(parts: Sequence[ProfileDerivatives | None]) -> ProfileDerivatives | None:
    """The derivatives of a recording from those of its spans (None if any span failed)."""
    if any(d is None for d in parts) or not parts:
        return None
    z = None if any(d.log_evidence is None for d in parts) else sum(d.log_evidence for d in parts)
    return ProfileDerivatives(sum(d.grad for d in parts), sum(d.info for d in parts), z)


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


PRIOR_NOTE = "trial.toml's mu_B, mu_C and mu_sd"

Evaluate = Callable[..., "ProfileDerivatives | None"]
"""``evaluate(mu (2,), sd (2,), P, *, bounded, schur, stick_time, evidence=()) -> ProfileDerivatives``
summed over a recording's spans, or None where a constrained solve failed
(``stick_time``: static friction's persistence, s; ``evidence``: the
persistences to give the log-evidence at, :mod:`.persistence`)."""


def friction_wanted(opts: EstimationOptions, measured: Sequence[str]) -> tuple[bool, str]:
    """Whether to search for the coefficients, and why not.  "auto" and "on":
    always (the data's information then decides, coefficient by coefficient:
    :meth:`_Search.identifiable`); "count": only where two or more quantities
    are measured (the earlier rule: with F_aN alone each frame with the seat
    contact on has 9 equations + 1 measurement + 2 friction laws for 12
    unknowns, no redundancy that could tell mu); "off": never."""
    if opts.estimate_mu not in ("auto", "on", "count", "off"):
        raise ValueError(f"unknown estimate_mu {opts.estimate_mu!r}")
    if opts.estimate_mu == "off":
        return False, PRIOR_NOTE + " (estimation off)"
    if opts.estimate_mu == "count" and len(measured) < 2:
        alone = measured[0] if measured else "no measured force"
        return False, PRIOR_NOTE + f": not identifiable from {alone} alone (no redundant equation per frame)"
    return True, ""


def estimate_friction(evaluate: Evaluate | None, chair: Chair, opts: EstimationOptions, *,
                      measured: Sequence[str], seat_any: bool) -> FrictionEstimate:
    """The friction model of a recording: static friction's persistence
    (:func:`.persistence.choose`, at the prior coefficients) and the
    coefficients: the prior, or their posterior from the data (Gauss-Newton
    on the profile posterior): first on the problem without its bounds
    (block-tridiagonal solves, O(n) each), then with them (one QP per step
    and span) until the step is below ``opts.mu_tol``.

    The coefficients are searched with independent frames (persistence 0):
    a sticking contact's friction says nothing about mu, but the persistence
    would couple it to the neighbouring sliding frames and lend mu an
    information that is the prior's structure, not the data's (with F_aN
    alone, 25 % of the prior's on a simulated 12 s recording).

    evaluate : the recording's profile derivatives (:data:`Evaluate`), or None
    (no recording to learn from: the prior and the default persistence);
    measured : the quantities measured anywhere in the recording; seat_any :
    the seat contact is on somewhere (else mu_B has no term).
    """
    tau, tau_source, z = persistence.choose(evaluate, (chair.mu_B, chair.mu_C), opts)
    prior = FrictionEstimate(chair.mu_B, chair.mu_C, chair.mu_sd, chair.mu_sd, "prior", PRIOR_NOTE,
                             stick_time_s=tau, stick_time_source=tau_source, log_evidence=z)
    wanted, why = friction_wanted(opts, measured)
    if not wanted or evaluate is None:
        return replace(prior, note=why or PRIOR_NOTE + ": no recording to estimate them from")
    if chair.mu_sd <= 0:
        return replace(prior, note=PRIOR_NOTE + ": mu_sd = 0, the coefficients are taken as known")
    if opts.mu_method not in ("gauss-newton", "alternating"):
        raise ValueError(f"unknown mu_method {opts.mu_method!r}")
    note = (f"; from {measured[0]} alone only frames without the seat contact have a redundant equation"
            if len(measured) == 1 else "")
    est = _Search(evaluate, chair, opts, seat_any, 0.0).run(prior, why_not=note)
    return replace(est, stick_time_s=tau, stick_time_source=tau_source, log_evidence=z)


class _Search:
    """The Gauss-Newton search of :func:`estimate_friction`, step by step (at
    static friction's persistence tau, s)."""

    NAMES = ("mu_B", "mu_C")

    def __init__(self, evaluate: Evaluate, chair: Chair, opts: EstimationOptions, seat_any: bool, tau: float):
        self.opts, self.tau = opts, tau
        self.evaluate = lambda mu, sd, P, **kw: evaluate(mu, sd, P, stick_time=tau, **kw)
        self.sd0 = chair.mu_sd
        self.mu0 = np.array([chair.mu_B, chair.mu_C])
        self.P = parametrisation(opts.mu_model, (seat_any, True))
        self.schur = opts.mu_method == "gauss-newton"
        self.steps = {False: 0, True: 0}
        self.weak: list[str] = []

    def identifiable(self) -> np.ndarray | None:
        """Which parameters the data's information at the prior mean supports
        (a boolean per column of P), or None with a note when none.  The
        information is the frames' own (``framewise``: no persistence, the random
        walk 100 times weaker): a prior that couples frames prefers smaller jumps of the
        friction forces where the slip reverses, i.e. smaller mu, and on a long
        recording that preference alone would pass for information (40 % of
        the prior's with F_aN alone over 12 s)."""
        d = self.evaluate(self.mu0, np.full(2, self.sd0), self.P, bounded=False, schur=True, framewise=True)
        if d is None:
            return None
        Lam = prior_precision(self.P, self.sd0)
        self.ratio = np.diag(d.info) / np.diag(Lam) if self.P.shape[1] else np.zeros(0)
        return self.ratio >= self.opts.mu_min_information

    def covariance(self, d: ProfileDerivatives) -> np.ndarray:
        """(mu_B, mu_C) posterior: Laplace in the free parameters, the prior for the others."""
        cov = self.P @ np.linalg.inv(d.info + self.Lam) @ self.P.T
        for j in range(2):
            if not (self.P[j] != 0).any():
                cov[j, j] = self.sd0**2
        return cov

    def iterate(self, theta, bounded: bool):
        """Gauss-Newton steps with (or without) the bounds: (theta, last derivatives, sd, converged)."""
        sd, d_last = np.full(2, self.sd0), None
        for _ in range(self.opts.mu_max_iter):
            mu = self.mu0 + self.P @ theta
            d = self.evaluate(mu, sd, self.P, bounded=bounded, schur=self.schur)
            if d is None:
                break
            d_last, self.steps[bounded] = d, self.steps[bounded] + 1
            sd = np.sqrt(np.diag(self.covariance(d)))
            step = gauss_newton_step(d, theta, self.Lam, max_step=self.sd0)
            if np.abs(step).max() < self.opts.mu_tol:
                return theta, d_last, sd, True
            theta = np.linalg.lstsq(self.P, np.maximum(self.mu0 + self.P @ (theta + step), 0.0) - self.mu0,
                                    rcond=None)[0]
        return theta, d_last, sd, False

    def run(self, prior: FrictionEstimate, *, why_not: str = "") -> FrictionEstimate:
        """The search from the prior; ``why_not``: what the note adds where the data identify nothing."""
        keep = self.identifiable()
        if keep is None:
            return replace(prior, note=PRIOR_NOTE + ": the constrained estimate failed while estimating them")
        if not keep.any():
            info = ", ".join(f"{100 * max(r, 0.0):.0f} %" for r in self.ratio)
            return replace(prior, note=PRIOR_NOTE + f": the data do not identify them (information {info} "
                                                    "of the prior's" + why_not + ")")
        self.P = self.P[:, keep]
        self.Lam = prior_precision(self.P, self.sd0)
        self.weak = [self.NAMES[j] for j in range(2) if not (self.P[j] != 0).any()]
        theta, _, _, _ = self.iterate(np.zeros(self.P.shape[1]), bounded=False)
        theta, d, sd, converged = self.iterate(theta, bounded=True)
        if d is None:
            return replace(prior, note=PRIOR_NOTE + ": the constrained estimate failed while estimating them")
        mu = self.mu0 + self.P @ theta
        if not self.schur:   # the posterior needs the full curvature, whichever way mu was found
            d = self.evaluate(mu, sd, self.P, bounded=True, schur=True) or d
        return self.posterior(mu, d, converged)

    def posterior(self, mu, d: ProfileDerivatives, converged: bool) -> FrictionEstimate:
        cov = self.covariance(d)
        sd = np.sqrt(np.diag(cov))
        corr = float(cov[0, 1] / (sd[0] * sd[1])) if sd.all() else 0.0
        src = tuple("prior" if self.NAMES[j] in self.weak else "estimated" for j in range(2))
        o = self.opts
        note = (f"posterior from the data ({o.mu_model}, {o.mu_method}: {self.steps[False]} steps without the "
                f"bounds, {self.steps[True]} with them" + ("" if converged else ", not converged") + ")")
        if self.weak:
            note += "; " + " and ".join(self.weak) + " left at the prior: the data do not identify " + \
                    ("it" if len(self.weak) == 1 else "them")
        return FrictionEstimate(float(mu[0]), float(mu[1]), float(sd[0]), float(sd[1]), "estimated", note,
                                corr_BC=corr, source_B=src[0], source_C=src[1], iterations=self.steps[True])
