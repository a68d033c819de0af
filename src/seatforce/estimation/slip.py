"""The friction law of the QP: stick or slip from the slip speed and its
uncertainty, and the friction terms that follow (``docs/estimation.md``,
"Friction law").

Per contact and frame the smoothed slip speed is ds ~ N(m, sd^2) (sd from the
smoother's covariance).  The friction ratio F_T / F_N is then a mixture:

- **sticking** with probability p_stick: static friction, anywhere inside
  the cone: mean 0, sd ``stick_fraction`` mu;
- **sliding** with probability 1 - p_stick: -mu tanh(ds / v) (Coulomb's law,
  regularised over v = ``v_slip``) with the law's own scatter ``sd_slide``.

Its first two moments give the QP's term (F_T - c F_N)^2 / var_T with

    c     = -mu e1,
    var_c = mu^2 (e2 - e1^2) + sd_slide^2 e2 + (stick_fraction mu)^2 p_stick,

e1 = E[tanh(ds/v); sliding], e2 = E[tanh(ds/v)^2; sliding] (expectations over
ds, Gauss-Hermite).  Two ways to decide p_stick (``slip_model``):

- ``"static"``: a Bayes factor.  A contact at rest has ds = 0 (static
  friction: no creep worth the name); one that slides has some speed
  ds ~ N(0, S^2), S = ``slide_speed_m_s``.  With prior odds
  ``stick_prior`` : 1 - ``stick_prior``,
  p_stick = pi N(m; 0, sd^2) / (pi N(m; 0, sd^2) + (1 - pi) N(m; 0, sd^2 + S^2)),
  and while sliding ds | m ~ N(m S^2 / (S^2 + sd^2), sd^2 S^2 / (S^2 + sd^2)).
  So the decision scales with the slip speed's own uncertainty: a precise
  slip of 1.5 cm/s slides, an uncertain one of 2 cm/s may stick.  With
  ``stick_dwell_s`` > 0 a contact stays in a state for a while (the mean time
  before it switches): the two states are a hidden Markov chain over the
  frames with these per-frame likelihoods, and p_stick is its smoothed
  posterior (forward-backward), so a frame whose slip is uncertain (at a
  recording's ends) takes the state its neighbours show.  Off by default:
  measured worse where contacts truly stick (docs/estimation.md).
- ``"regularised"`` (the law the project's simulator uses): no separate
  sticking state; the ratio is -mu tanh(ds/v) throughout, and its spread near
  zero slip is E[sech^2(ds/v)] (p_stick := E[sech^2], e1 = E[tanh], e2 = E[tanh^2]).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.dynamics import IDX

_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(15)
_GH_W = _GH_W / _GH_W.sum()

SLIP_MODELS = ("static", "regularised")


class SlipMoments(NamedTuple):
    """The slip law's moments at one contact, each (n,): e1 = E[tanh(ds/v); sliding],
    e2 = E[tanh(ds/v)^2; sliding], p_stick = probability of sticking."""

    e1: np.ndarray
    e2: np.ndarray
    p_stick: np.ndarray


def tanh_moments(mean, sd, v):
    """E[tanh(s/v)], E[tanh(s/v)^2], E[sech(s/v)^2] for s ~ N(mean, sd^2) (each (n,))."""
    s = np.asarray(mean, float)[:, None] + np.asarray(sd, float)[:, None] * _GH_X[None, :]
    th = np.tanh(s / v)
    return th @ _GH_W, (th**2) @ _GH_W, (1.0 - th**2) @ _GH_W


def _log_normal_pdf(x, var):
    return -0.5 * x**2 / var - 0.5 * np.log(2.0 * np.pi * var)


def stick_probability(mean, sd, opts, dt=None) -> np.ndarray:
    """p_stick (n,) of the ``"static"`` model (module docstring) for slip speeds
    N(mean, sd^2) (m/s); with the frame intervals dt (n-1,) s and
    ``stick_dwell_s`` > 0, the smoothed posterior of the two-state chain."""
    mean = np.asarray(mean, float)
    var = np.maximum(np.asarray(sd, float) ** 2, 1e-12)
    pi, S2 = opts.stick_prior, opts.slide_speed_m_s**2
    # (n, 2): stick, slide; in logs, scaled by each frame's larger one, so that a slip many sds
    # from zero (both densities underflowing) is sliding, not 0/0
    log_lik = np.stack([_log_normal_pdf(mean, var), _log_normal_pdf(mean, var + S2)], 1)
    lik = np.exp(log_lik - log_lik.max(1, keepdims=True))
    prior = np.array([pi, 1.0 - pi])
    if dt is None or opts.stick_dwell_s <= 0 or mean.size < 2:
        post = lik * prior
        return post[:, 0] / post.sum(1)
    return two_state_smoother(lik, prior, np.exp(-2.0 * np.asarray(dt, float) / opts.stick_dwell_s))[:, 0]


def two_state_smoother(lik, prior, decay):
    """Posterior state probabilities (n, 2) of a two-state Markov chain with
    stationary probabilities ``prior`` (2,) (also the first frame's): emission
    likelihoods lik (n, 2); between frames k and k+1 the chain keeps its state
    with the continuous-time chain's probability, state j entered with
    probability prior_j (1 - decay_k) (decay (n-1,) = exp(-dt (a + b)), a, b the
    two switching rates; decay 0: independent frames, 1: one state throughout).
    Scaled forward-backward, O(n)."""
    n = lik.shape[0]
    lik = lik / np.maximum(lik.max(1, keepdims=True), 1e-300)
    fwd = np.empty((n, 2))
    a = prior * lik[0]
    fwd[0] = a / a.sum()
    for k in range(1, n):
        e = decay[k - 1]
        a = lik[k] * (e * fwd[k - 1] + (1.0 - e) * prior)       # (fwd P)_j, P = e I + (1 - e) 1 prior^T
        fwd[k] = a / a.sum()
    post = np.empty((n, 2))
    post[-1] = fwd[-1]
    b = np.ones(2)
    for k in range(n - 2, -1, -1):
        e = decay[k]
        lb = lik[k + 1] * b
        b = e * lb + (1.0 - e) * (prior @ lb)                    # (P lb)_i
        b = b / b.sum()
        q = fwd[k] * b
        post[k] = q / q.sum()
    return post


def slip_moments(mean, sd, opts, dt=None) -> SlipMoments:
    """The slip law's moments (module docstring) for slip speeds N(mean, sd^2), m/s
    (dt (n-1,) s: the frames' intervals, for the states' persistence)."""
    if opts.slip_model == "regularised":
        th, th2, sech2 = tanh_moments(mean, sd, opts.v_slip)
        return SlipMoments(th, th2, sech2)
    if opts.slip_model != "static":
        raise ValueError(f"unknown slip_model {opts.slip_model!r}: one of {', '.join(SLIP_MODELS)}")
    p = stick_probability(mean, sd, opts, dt)
    S2 = opts.slide_speed_m_s**2
    var = np.asarray(sd, float) ** 2
    shrink = S2 / (S2 + var)
    th, th2, _ = tanh_moments(np.asarray(mean, float) * shrink, np.sqrt(var * shrink), opts.v_slip)
    return SlipMoments((1.0 - p) * th, (1.0 - p) * th2, p)


def contact_moments(st, ds_var, opts, dt=None) -> tuple[SlipMoments, SlipMoments]:
    """The slip law's moments at B and at C from a ChainState's slip speeds and
    their variances ds_var (n, 2), (m/s)^2; dt (n-1,) s the frames' intervals."""
    sd = np.sqrt(ds_var)
    if opts.slip_model == "static" and opts.stick_dwell_s > 0:     # a chain over each contact's frames
        return tuple(slip_moments(ds, sd[:, j], opts, dt) for j, ds in enumerate((st.ds_B, st.ds_C)))
    # frame by frame: both contacts in one pass (a live window's frames are few: the passes' overhead counts)
    n = sd.shape[0]
    both = slip_moments(np.concatenate([st.ds_B, st.ds_C]), np.concatenate([sd[:, 0], sd[:, 1]]), opts)
    return SlipMoments(*(v[:n] for v in both)), SlipMoments(*(v[n:] for v in both))


def friction_terms(moments, mu_B, mu_C, xbar, seat_on, dt, opts, *, stick_time: float) -> dict:
    """The QP's friction terms (F_T - c F_N)^2 / v at coefficients mu_B, mu_C
    from the moments (:func:`contact_moments`): {"c_B", "c_C", "v_B", "v_C": (n,);
    "rho_B", "rho_C": (n-1,) or None}, the QPTerms fields (v in N^2; the
    normal force's scale from the first estimate xbar (n, 12), never below
    ``normal_scale_floor_N``; dt (n-1,) s).

    The sticking part of the variance persists from frame to frame with
    correlation exp(-dt / stick_time) (stick_time in s; 0: independent frames;
    :func:`.qp.friction_precision`)."""
    out = []
    for mu, m, iN in ((mu_B, moments[0], IDX["F_BN"]), (mu_C, moments[1], IDX["F_CN"])):
        c = -mu * m.e1
        var_slide = mu**2 * np.maximum(m.e2 - m.e1**2, 0.0) + opts.sd_slide**2 * m.e2
        var_stick = (opts.stick_fraction * mu) ** 2 * m.p_stick
        scale = np.maximum(xbar[:, iN], 0.0) + opts.normal_scale_floor_N
        v = (var_slide + var_stick) * scale**2 + 1.0
        rho = None
        if stick_time > 0:
            share = var_stick * scale**2 / v
            rho = np.exp(-np.asarray(dt, float) / stick_time) * np.sqrt(share[:-1] * share[1:])
        out.append((c, v, rho))
    (c_B, v_B, r_B), (c_C, v_C, r_C) = out
    return {"c_B": c_B, "c_C": c_C, "v_B": np.where(seat_on, v_B, np.inf), "v_C": v_C, "rho_B": r_B, "rho_C": r_C}


def slip_labels(moments: SlipMoments, ds, on, opts) -> np.ndarray:
    """Per frame "slide+", "slide-", "stick" (more likely sticking than sliding) or
    "off" (no contact); ``"regularised"`` labels by |ds| against v_slip."""
    if opts.slip_model == "regularised":
        stick = np.abs(ds) <= opts.v_slip
    else:
        stick = moments.p_stick >= 0.5
    lab = np.where(stick, "stick", np.where(ds > 0, "slide+", "slide-")).astype(object)
    lab[~np.asarray(on, bool)] = "off"
    return lab
