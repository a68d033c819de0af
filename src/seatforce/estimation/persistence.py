"""How long static friction persists: the temporal prior on the contact
forces while they stick, its level chosen once per recording by maximum
likelihood (``docs/estimation.md``, "Persistence").

While a contact sticks the data leave its friction force free inside the
cone (two directions per frame with F_aN alone, one with F_aT too): the
friction law's sticking part (:mod:`.slip`) says only "anywhere inside".
Counted frame by frame as independent, that statement would be made anew
at every frame of a hold, so a long hold would pin the static force near
the cone's middle far more tightly than anything known about it.  Instead
the standardised sticking residual is a first-order autoregression
(:func:`.qp.friction_precision`): the same static force, persisting with
correlation exp(-dt / tau) from frame to frame while the contact sticks, so
the statement is made once per stretch of length tau.  It keeps the
Hessian block tridiagonal (a coupling of F_T, F_N of consecutive frames).

tau is chosen by maximum likelihood over a grid (``stick_time_grid_s``):
the Gaussian log-evidence of the problem without its bounds,

    log Z(tau) = 1/2 g^T H^-1 g - 1/2 log det H + 1/2 log det Q(tau) + const,

H, g the cost's Hessian and linear term (1/2 x^T H x + g^T x), Q the friction
residuals' prior precision (the only part that depends on tau:
log det Q = -sum log(1 - rho_k^2) + const).  The first two split into
causal per-frame contributions of the banded Cholesky factor
(:meth:`seatforce.linalg.Factor.whiten`, :meth:`~seatforce.linalg.Factor.logdet_blocks`),
so a window adds up its core's and a recording cut into windows has the
evidence, and the choice, of the whole.
"""
from __future__ import annotations

import numpy as np

from .qp import QPTerms, friction_correlation


def log_evidence(fac, g, T: QPTerms, *, rows: slice | None = None) -> float:
    """The log-evidence (up to a constant independent of the persistence) of the
    frames ``rows`` (None: all) of the problem with Hessian factor ``fac``
    (:func:`seatforce.linalg.cholesky`, seat-off F_BN, F_BT pinned), linear term
    g (n, 12) and terms T (its friction correlations)."""
    w = fac.whiten(g)
    per = 0.5 * np.sum(w**2, 1) - 0.5 * fac.logdet_blocks()
    for _, _, v, rho in T.friction():
        r = friction_correlation(v, rho)
        per[1:] -= 0.5 * np.log1p(-r**2)
    keep = slice(None) if rows is None else rows
    return float(np.sum(per[keep]))


def choose(evaluate, mu0, opts) -> tuple[float, str, tuple[float, ...]]:
    """(tau s, source, log-evidence per grid value) of a recording: the options'
    ``stick_time_s`` where given ("given"), their default where there is no
    recording to choose it from (``evaluate`` None: "default"), else the grid
    value of largest log-evidence at coefficients mu0 ("estimated")."""
    if opts.stick_time_s is not None:
        return float(opts.stick_time_s), "given", ()
    if evaluate is None:
        return float(opts.stick_time_default_s), "default", ()
    grid = tuple(float(v) for v in opts.stick_time_grid_s)
    d = evaluate(np.asarray(mu0, float), np.zeros(2), np.eye(2), bounded=False, schur=False,
                 stick_time=opts.stick_time_default_s, evidence=grid)
    if d is None or d.log_evidence is None:
        return float(opts.stick_time_default_s), "default", ()
    z = np.asarray(d.log_evidence, float)
    return grid[int(np.argmax(z))], "estimated", tuple(float(v) for v in z)
