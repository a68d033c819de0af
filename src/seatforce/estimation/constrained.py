"""The constrained estimate and its uncertainty bands (``docs/estimation.md``).

Builds the QP's numbers from the smoothed kinematics (with their covariance),
the footrest force and the chair's friction, solves it (:mod:`.qp`), and
computes central 95 % bands:

    var = diag(H^-1)                          (Laplace: kinematics, force plate,
                                               friction indeterminacy, priors)
        + sum_p (dx/dp sigma_p)^2             (systematic: mu_B, mu_C, body
                                               masses, inertias, CoM positions)

H is the QP's Hessian (block tridiagonal; marginals by selected inversion),
dx/dp the first-order change of the minimiser when a systematic parameter
moves by its standard deviation.  Normal-force bands are cut at zero.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import chain_state
from ..model.dynamics import IDX, V_SLIP, equations_of_motion, friction_ratio_slip
from ..kinematics.derived import state_jacobian, state_jacobians
from ..linalg import cholesky, inverse_blocks
from . import friction as fr
from . import perturb
from .exact import solve_tied
from .qp import ForceQP, QPTerms, hessian_blocks
from .results import ContactDiagnostics, ForceEstimate, FrictionEstimate

Z95 = 1.959963984540054


@dataclass(frozen=True)
class EstimationOptions:
    """Modelling choices of the constrained estimate (units in brackets).

    sd_slide : friction ratio's frame-to-frame scatter about Coulomb's law while sliding [-]
    stick_fraction : sd of the friction ratio while sticking, as a fraction of mu [-]
        (0.3: static friction within about +-0.6 of its Coulomb limit at 2 sigma)
    eom_floor_N, eom_floor_Nm : model error of the equations of motion [N], [N m]
    rate_sd_N, rate_sd_Nm : random-walk prior on the quantities' change [N/sqrt(s)], [N m/sqrt(s)]
    mass_sd, inertia_sd, com_sd : relative 1-sigma uncertainty of the body parameters [-]
        (the defaults are for segments given explicitly; :func:`body_uncertainty`
        gives the larger ones of the de Leva regressions)
    mu_bound_sds : the Coulomb bound is mu + this many mu_sd [-]
    """

    sd_slide: float = 0.02
    stick_fraction: float = 0.3
    eom_floor_N: float = 0.5
    eom_floor_Nm: float = 0.05
    rate_sd_N: float = 3000.0
    rate_sd_Nm: float = 300.0
    mass_sd: float = 0.01
    inertia_sd: float = 0.03
    com_sd: float = 0.01
    mu_bound_sds: float = 2.0
    v_slip: float = V_SLIP
    normal_scale_floor_N: float = 20.0
    kin_var_scale: float = 0.35
    """Variance factor on the smoother's covariance: the white-jerk model treats
    the acceleration as a random walk and overstates the acceleration
    uncertainty of smooth human motion (sd x 0.6 here; docs/estimation.md)."""
    estimate_mu: str = "auto"
    """Estimate mu_B, mu_C from the data: "auto" (where two or more quantities
    are measured: from F_aN alone they are not identifiable), "on" or "off"."""
    mu_model: str = "separate"
    """"separate": mu_B and mu_C each with its own prior; "offset": one
    per-session offset added to both (trial.toml's values + delta, delta ~ N(0, mu_sd^2))."""
    mu_min_information: float = 0.25
    """A coefficient counts as identified when the data's information about it
    is at least this fraction of the prior's (posterior sd <= 0.89 prior sd)."""
    mu_max_iter: int = 12
    mu_tol: float = 1e-4
    mu_method: str = "gauss-newton"
    """"gauss-newton" on the profile posterior (the default), or "alternating"
    (forces with mu fixed, then mu with the forces fixed; for comparison only)."""


def body_perturbations(opts: EstimationOptions):
    """(name, Body.scaled keyword, relative sd) of each systematic body parameter with sd > 0."""
    return [(n, k, sd) for n, k, sd in (("masses", "mass", opts.mass_sd), ("inertias", "inertia", opts.inertia_sd),
                                        ("centres of mass", "com", opts.com_sd)) if sd > 0]


def body_uncertainty(body_from: str) -> dict:
    """Relative 1-sigma body-parameter uncertainties: small for segments given
    explicitly, those of the de Leva (1996) regressions for [subject]."""
    if body_from == "segments":
        return {}
    return {"mass_sd": 0.05, "inertia_sd": 0.10, "com_sd": 0.03}


def _terms(q, dq, ddq, P_state, xbar, y, y_var, body: Body, chair: Chair, seat_on, closed: bool,
           dt, opts: EstimationOptions, *, mu_B=None, mu_C=None, W=None, ds_var=None, base=None,
           J_eom=None):
    """QPTerms for given parameters (W and the slip speeds' variance reused
    when passed: a systematic perturbation changes neither), and the
    ChainState, ds variance and Jacobian of the equations' residual used
    (None when W was given without it).  ``base`` = (st, M, rhs) of the same
    body, when only friction changes."""
    W_given = W
    J = J_eom
    if base is None:
        st = chain_state(q, dq, ddq, body, chair, seat_on=closed)
        M, rhs = equations_of_motion(st, body, chair)
    else:
        st, M, rhs = base
    n = M.shape[0]
    # the kinematic Jacobians needed: of the equations' residual at xbar and of the slip speeds,
    # from one evaluation of the chain at the perturbed states
    fns = {}
    if W is None and J is None:
        def residual(s, sample):
            Ms, rs = equations_of_motion(s, body, chair)
            return np.einsum("nij,nj->ni", Ms, xbar[sample]) - rs
        fns["eom"] = residual
    if ds_var is None:
        fns["ds"] = lambda s, _: np.stack([s.ds_B, s.ds_C], 1)
    jac = dict(zip(fns, state_jacobians(q, dq, ddq, body, chair, seat_on=closed, fns=fns.values()))) if fns \
        else {}
    if W is None:
        J = jac.get("eom", J)
        W = _eom_weights(J, P_state, opts)
    if ds_var is None:
        Js = jac["ds"]
        ds_var = np.einsum("nij,njk,nik->ni", Js, P_state, Js)
    slip_terms = _friction_terms(_friction_moments(st, ds_var, opts), chair.mu_B if mu_B is None else mu_B,
                                 chair.mu_C if mu_C is None else mu_C, xbar, seat_on, opts)
    rate_sd = np.array([opts.rate_sd_N] * 10 + [opts.rate_sd_Nm] * 2)
    rate_var = rate_sd[None, :] ** 2 * np.asarray(dt)[:, None]
    y, y_var = _as_measured(y, y_var, n)
    T = QPTerms(M, rhs, W, y, y_var, **slip_terms, seat_on=np.asarray(seat_on, bool), rate_var=rate_var)
    return T, st, ds_var, (J if W_given is None else J_eom)


def _eom_weights(J, P_state, opts: EstimationOptions):
    """W = (J P J^T + F)^-1: the inverse covariance of the equations' residual
    from the kinematic state's covariance P (n, 3d, 3d), J (n, 9, 3d) the
    residual's Jacobian, F the model-error floor."""
    S = J @ P_state @ np.transpose(J, (0, 2, 1))
    floor = np.array([opts.eom_floor_N, opts.eom_floor_N, opts.eom_floor_Nm] * 3) ** 2
    S[:, np.arange(9), np.arange(9)] += floor
    return np.linalg.inv(S)


def _friction_moments(st, ds_var, opts: EstimationOptions):
    """E[tanh], E[tanh^2], E[sech^2] of the slip law at B and at C (each a
    triple of (n,)), over the slip speeds' uncertainty (variance ds_var (n, 2))."""
    return tuple(_tanh_moments(ds, np.sqrt(ds_var[:, j]), opts.v_slip) for j, ds in enumerate((st.ds_B, st.ds_C)))


def _friction_terms(moments, mu_B, mu_C, xbar, seat_on, opts: EstimationOptions):
    """The QP's friction terms (F_T - c F_N)^2 / v at coefficients mu_B, mu_C,
    from the slip law's moments (:func:`_friction_moments`): {"c_B", "c_C",
    "v_B", "v_C": (n,)}, the QPTerms fields."""
    out = []
    for mu, (th, th2, sech2), iN in ((mu_B, moments[0], IDX["F_BN"]), (mu_C, moments[1], IDX["F_CN"])):
        # the friction law is steep near zero slip: averaged over the slip speed's uncertainty
        # (Gauss-Hermite) instead of linearised
        c = -mu * th
        var_c = (mu**2 * np.maximum(th2 - th**2, 0.0) + opts.sd_slide**2 * th2
                 + (opts.stick_fraction * mu) ** 2 * sech2)
        scale = np.maximum(xbar[:, iN], 0.0) + opts.normal_scale_floor_N
        out.append((c, var_c * scale**2 + 1.0))
    (c_B, v_B), (c_C, v_C) = out
    return {"c_B": c_B, "c_C": c_C, "v_B": np.where(seat_on, v_B, np.inf), "v_C": v_C}


_GH_X, _GH_W = np.polynomial.hermite_e.hermegauss(15)
_GH_W = _GH_W / _GH_W.sum()


def _tanh_moments(mean, sd, v):
    """E[tanh(s/v)], E[tanh(s/v)^2], E[sech(s/v)^2] for s ~ N(mean, sd^2)."""
    s = mean[:, None] + sd[:, None] * _GH_X[None, :]
    th = np.tanh(s / v)
    return th @ _GH_W, (th**2) @ _GH_W, (1.0 - th**2) @ _GH_W


def _slip_labels(ds, on, v):
    lab = np.where(ds > v, "slide+", np.where(ds < -v, "slide-", "stick")).astype(object)
    lab[~on] = "off"
    return lab


def estimate_forces(t, q, dq, ddq, P_state, y, y_var, body: Body, chair: Chair, seat_on, *,
                    closed: bool, opts: EstimationOptions = EstimationOptions(),
                    bands: bool = True, qp: ForceQP | None = None,
                    friction: FrictionEstimate | None = None, P_exempt=None) -> ForceEstimate:
    """Constrained estimate of the twelve quantities with bands.

    Parameters
    ----------
    t : (n,) frame times (s).
    q, dq, ddq : (n, d) smoothed independent coordinates; P_state : (n, 3d, 3d)
        their covariance (order q.., dq.., ddq..).
    y, y_var : (n, 12) measured quantities (frame means; NaN = not measured)
        and their variances (inf = none); a (n,) y is the footrest F_aN alone.
    seat_on : (n,) bool, thigh on B.
    closed : whether the kinematics close the chain at B (d = 1) or not (d = 2).
    qp : a ForceQP of matching size to reuse (structure built once).
    friction : coefficients to use as they are (e.g. a session's estimate in
        live mode); None: the chair's prior, estimated from the data where
        ``opts.estimate_mu`` says so (:func:`_friction`).
    P_exempt : (n, 3d, 3d) the part of P_state that ``opts.kin_var_scale``
        leaves as it is (the smoother's insensitive-angle frames), or None: the
        band uses s P_state + (1 - s) P_exempt.
    """
    n = t.size
    seat_on = np.asarray(seat_on, bool)
    y, y_var = _as_measured(y, y_var, n)
    dt = np.diff(t)
    st0 = chain_state(q, dq, ddq, body, chair, seat_on=closed)
    # a first estimate to linearise around: the exact solve with friction opposing slip
    M0, rhs0 = equations_of_motion(st0, body, chair)
    cB0, cC0 = friction_ratio_slip(st0, chair, v_slip=opts.v_slip)
    # the first guess with the seat contact on needs one known quantity: the footrest force
    # where measured, else another measured one
    known = next((k for k in ("F_aN", "F_BN", "F_CN", "F_aT") if np.isfinite(y[:, IDX[k]]).any()), None)
    xbar = np.zeros((n, 12))
    if seat_on.any() and known is not None:
        yk = y[:, IDX[known]]
        ok = np.isfinite(yk)
        yfill = np.interp(t, t[ok], yk[ok])
        xon, _ = solve_tied(M0[seat_on], rhs0[seat_on], c_B=cB0[seat_on], c_C=cC0[seat_on],
                            known={known: yfill[seat_on]})
        xbar[seat_on] = xon
    if (~seat_on).any():
        xoff, _ = solve_tied(M0[~seat_on], rhs0[~seat_on], c_B=np.zeros((~seat_on).sum()),
                             c_C=cC0[~seat_on], known={"F_BN": np.zeros((~seat_on).sum())})
        xbar[~seat_on] = xoff
    xbar = np.nan_to_num(xbar)
    T, st, ds_var, J_eom = _terms(q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed, dt, opts,
                                  base=(st0, M0, rhs0))
    if qp is None or qp.n != n or not np.array_equal(qp.seat_on, seat_on):
        qp = ForceQP(seat_on)
    base = (st, T.M, T.rhs)
    last = None
    if friction is None:
        friction, T, x_start, last = _friction(q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed,
                                               dt, opts, T, st, ds_var, qp, base=base)
    else:
        # given coefficients: linearised about the same first estimate as an estimating run, so that
        # a window given a session's estimate reproduces it
        x_start = xbar
        if (friction.mu_B, friction.mu_C) != (chair.mu_B, chair.mu_C):
            T = _terms(q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed, dt, opts,
                       mu_B=friction.mu_B, mu_C=friction.mu_C, W=T.W, ds_var=ds_var, base=base)[0]
    used = replace(chair, mu_B=friction.mu_B, mu_C=friction.mu_C)
    D, B, g = hessian_blocks(T)
    if last is not None:
        # estimated: the last step's QP at these coefficients, its bounds mu + 2 sd of that step's posterior
        sol = last[0]
    else:
        # the bound: mu + 2 sd (an estimate's sd never below the friction law's own scatter)
        floor = opts.sd_slide if friction.source == "estimated" else 0.0
        sol = qp.solve(D, B, g, mu_B_max=used.mu_B + opts.mu_bound_sds * max(friction.sd_B, floor),
                       mu_C_max=used.mu_C + opts.mu_bound_sds * max(friction.sd_C, floor), x0=x_start)
    x = sol.x.copy()
    x[~seat_on, IDX["F_BN"]] = 0.0
    x[~seat_on, IDX["F_BT"]] = 0.0
    slip_B = _slip_labels(st.ds_B, seat_on, opts.v_slip)
    slip_C = _slip_labels(st.ds_C, np.ones(n, bool), opts.v_slip)
    contacts = ContactDiagnostics(slip_B, slip_C, sol.active)
    if not bands:
        return ForceEstimate(np.asarray(t, float), x, None, None, None, sol.report, contacts, friction)
    # Laplace covariance of the minimiser (F_BN, F_BT pinned where the seat contact is off),
    # with the smoother's covariance calibrated (kin_var_scale) for the band: the same terms with
    # the kinematic covariance scaled in the equations' weights and the slip moments
    fac = cholesky(_pin(D, seat_on), B)
    if opts.kin_var_scale != 1.0:
        s = opts.kin_var_scale
        # frames where the measured angle is insensitive keep their widened covariance uncalibrated
        P_band = s * P_state if P_exempt is None else s * P_state + (1.0 - s) * P_exempt
        if P_exempt is None:
            ds_band = ds_var * s
        else:
            Js = state_jacobian(q, dq, ddq, body, chair, seat_on=closed,
                                fn=lambda c: np.stack([c.ds_B, c.ds_C], 1))
            ds_band = np.einsum("nij,njk,nik->ni", Js, P_band, Js)
        Tb = replace(T, W=_eom_weights(J_eom, P_band, opts),
                     **_friction_terms(_friction_moments(st, ds_band, opts), used.mu_B, used.mu_C, xbar,
                                       seat_on, opts))
        Sig = inverse_blocks(_pin(hessian_blocks(Tb)[0], seat_on), B)
    else:
        Sig = fac.inverse_blocks()
    var_lap = np.clip(np.diagonal(Sig, axis1=1, axis2=2), 0.0, None)
    contrib = {"kinematics, force plate and friction indeterminacy": var_lap}
    # systematic parameters: first-order change of the minimiser, dx = -H^-1 (change of the gradient at x)
    grad = {}
    if friction.sd_B > 0 or friction.sd_C > 0:
        # the coefficients' (posterior) uncertainty, moved along the columns of its Cholesky factor:
        # the sum of the two squared changes is the first-order variance, correlation included
        L = friction.cholesky()
        moments = _friction_moments(st, ds_var, opts)
        for name, (dB, dC) in (("mu_B", L[:, 0]), ("mu_C", (0.0, L[1, 1]))):
            grad[name] = perturb.friction_gradient_change(
                T, x, **_friction_terms(moments, used.mu_B + dB, used.mu_C + dC, xbar, seat_on, opts))
    g0 = perturb.eom_gradient(T.W, T.M, T.rhs, x)
    for name, key, sd in body_perturbations(opts):
        grad[name] = perturb.body_gradient_change(T, x, st, body, body.scaled(**{key: 1 + sd}), used, g0=g0)
    if grad:
        R = np.stack(list(grad.values()), axis=-1)        # (n, 12, p)
        R[~seat_on, IDX["F_BN"], :] = 0.0
        R[~seat_on, IDX["F_BT"], :] = 0.0
        dX = -fac.solve(R)
        for k, name in enumerate(grad):
            contrib[name] = dX[:, :, k] ** 2
    var = sum(contrib.values())
    sd = np.sqrt(var)
    lo, hi = x - Z95 * sd, x + Z95 * sd
    for i in (IDX["F_aN"], IDX["F_BN"], IDX["F_CN"]):
        lo[:, i] = np.maximum(lo[:, i], 0.0)
    return ForceEstimate(np.asarray(t, float), x, lo, hi, sd, sol.report, contacts, friction, contrib)


PRIOR_NOTE = "trial.toml's mu_B, mu_C and mu_sd"


def friction_wanted(opts: EstimationOptions, y) -> tuple[bool, str]:
    """Whether to estimate the coefficients, and why not.  "auto": only where
    two or more quantities are measured: with one (F_aN alone, say) each frame
    has 9 equations + 1 measurement + 2 friction laws for 12 unknowns, no
    redundancy that could tell mu."""
    if opts.estimate_mu not in ("auto", "on", "off"):
        raise ValueError(f"unknown estimate_mu {opts.estimate_mu!r}")
    if opts.estimate_mu == "off":
        return False, PRIOR_NOTE + " (estimation off)"
    measured = [q for q, j in IDX.items() if np.isfinite(y[:, j]).any()]
    if opts.estimate_mu == "auto" and len(measured) < 2:
        alone = measured[0] if measured else "no measured force"
        return False, PRIOR_NOTE + f": not identifiable from {alone} alone (no redundant equation per frame)"
    return True, ""


def _friction(q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed, dt, opts, T, st, ds_var, qp, *,
              base):
    """The friction coefficients: the prior, or their posterior from the data
    (Gauss-Newton on the profile posterior, :mod:`.friction`): first on the
    problem without its bounds (block-tridiagonal solves, O(n) each), then
    with them (one QP per step) until the step is below ``opts.mu_tol``.

    Returns (FrictionEstimate, QPTerms at the coefficients used, a first
    estimate of x for the final solve, and (QPSolution, bounds) of the last
    solve at those coefficients, or None)."""
    prior = FrictionEstimate(chair.mu_B, chair.mu_C, chair.mu_sd, chair.mu_sd, "prior", PRIOR_NOTE)
    wanted, why = friction_wanted(opts, y)
    if not wanted:
        return replace(prior, note=why), T, xbar, None
    if chair.mu_sd <= 0:
        return replace(prior, note=PRIOR_NOTE + ": mu_sd = 0, the coefficients are taken as known"), T, xbar, None
    if opts.mu_method not in ("gauss-newton", "alternating"):
        raise ValueError(f"unknown mu_method {opts.mu_method!r}")
    sd0 = chair.mu_sd
    mu0 = np.array([chair.mu_B, chair.mu_C])
    th = np.stack([_tanh_moments(st.ds_B, np.sqrt(ds_var[:, 0]), opts.v_slip)[0],
                   _tanh_moments(st.ds_C, np.sqrt(ds_var[:, 1]), opts.v_slip)[0]], 1)

    def at(mu, sd, P, *, bounded, schur=True):
        """The minimiser at coefficients mu (the QP with bounds mu + 2 sd, or the
        unbounded problem) and the profile's derivatives there."""
        Tm = T if np.array_equal(mu, mu0) else _terms(
            q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed, dt, opts,
            mu_B=float(mu[0]), mu_C=float(mu[1]), W=T.W, ds_var=ds_var, base=base)[0]
        D, B, g = hessian_blocks(Tm)
        fac = cholesky(_pin(D, seat_on), B)
        last = None
        if bounded:
            bound = mu + opts.mu_bound_sds * np.maximum(sd, opts.sd_slide)
            sol = qp.solve(D, B, g, mu_B_max=bound[0], mu_C_max=bound[1], x0=xbar)
            if not sol.report.usable:
                return Tm, None, None, None
            x, last = sol.x, (sol, bound)
        else:
            x = fac.solve(-g)
        return Tm, x, fr.profile_derivatives(Tm, x, th, P, fac, schur=schur), last

    # which coefficients the data can tell: the data's information at the prior mean
    P = fr.parametrisation(opts.mu_model, (bool(seat_on.any()), True))
    Lam = fr.prior_precision(P, sd0)
    _, _, d, _ = at(mu0, sd0, P, bounded=False)
    ratio = np.diag(d.info) / np.diag(Lam) if P.shape[1] else np.zeros(0)
    keep = ratio >= opts.mu_min_information
    names = ("mu_B", "mu_C")
    weak = [names[j] for j in range(2) if not (P[j, keep] != 0).any()]
    if not keep.any():
        info = ", ".join(f"{100 * r:.0f} %" for r in ratio)
        return replace(prior, note=(PRIOR_NOTE + ": the data do not identify them (information "
                                    f"{info} of the prior's)")), T, xbar, None
    P = P[:, keep]
    Lam = fr.prior_precision(P, sd0)
    schur = opts.mu_method == "gauss-newton"

    def covariance(dd):
        # (mu_B, mu_C) posterior: Laplace in the free parameters, the prior for the others
        cov = P @ np.linalg.inv(dd.info + Lam) @ P.T
        for j in range(2):
            if not (P[j] != 0).any():
                cov[j, j] = sd0**2
        return cov

    theta = np.zeros(P.shape[1])
    steps = {False: 0, True: 0}
    converged = False
    Tm, x, last = T, xbar, None
    for bounded in (False, True):
        sd = np.full(2, sd0)
        for _ in range(opts.mu_max_iter):
            mu = mu0 + P @ theta
            T_at, x_at, d_at, last_at = at(mu, sd, P, bounded=bounded, schur=schur)
            if d_at is None:
                break
            Tm, x, d, last = T_at, x_at, d_at, last_at
            steps[bounded] += 1
            sd = np.sqrt(np.diag(covariance(d)))
            step = fr.gauss_newton_step(d, theta, Lam, max_step=sd0)
            if np.abs(step).max() < opts.mu_tol:
                converged = bounded
                break
            theta = np.linalg.lstsq(P, np.maximum(mu0 + P @ (theta + step), 0.0) - mu0, rcond=None)[0]
    if last is None:
        return replace(prior, note=PRIOR_NOTE + ": the constrained estimate failed while estimating them"), \
            T, xbar, None
    mu = mu0 + P @ theta
    if not schur:   # the posterior needs the full curvature, whichever way mu was found
        d = fr.profile_derivatives(Tm, x, th, P, cholesky(*_pinned_blocks(Tm, seat_on)))
    cov = covariance(d)
    sd = np.sqrt(np.diag(cov))
    corr = float(cov[0, 1] / (sd[0] * sd[1])) if sd.all() else 0.0
    src = tuple("prior" if names[j] in weak else "estimated" for j in range(2))
    note = (f"posterior from the data ({opts.mu_model}, {opts.mu_method}: {steps[False]} steps without the bounds, "
            f"{steps[True]} with them" + ("" if converged else ", not converged") + ")")
    if weak:
        note += "; " + " and ".join(weak) + " left at the prior: the data do not identify " + \
                ("it" if len(weak) == 1 else "them")
    est = FrictionEstimate(float(mu[0]), float(mu[1]), float(sd[0]), float(sd[1]), "estimated", note,
                           corr_BC=corr, source_B=src[0], source_C=src[1], iterations=steps[True])
    return est, Tm, xbar, last


def _pin(D, seat_on):
    """Diagonal blocks with F_BN, F_BT pinned (a large weight) where the seat contact is off (a copy)."""
    D = D.copy()
    D[~seat_on, IDX["F_BN"], IDX["F_BN"]] += 1e12
    D[~seat_on, IDX["F_BT"], IDX["F_BT"]] += 1e12
    return D


def _pinned_blocks(Tm, seat_on):
    D, B, _ = hessian_blocks(Tm)
    return _pin(D, seat_on), B


def _as_measured(y, y_var, n):
    """(n, 12) measured quantities and variances; a (n,) pair is F_aN alone."""
    y = np.asarray(y, float); y_var = np.asarray(y_var, float)
    if y.ndim == 1:
        Y = np.full((n, 12), np.nan); V = np.full((n, 12), np.inf)
        Y[:, IDX["F_aN"]] = y; V[:, IDX["F_aN"]] = y_var
        return Y, V
    return y, y_var
