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
from ..model.dynamics import IDX, equations_of_motion, friction_ratio_slip
from ..kinematics.derived import state_jacobian, state_jacobians
from ..linalg import cholesky, inverse_blocks
from . import friction as fr
from . import perturb, persistence, slip
from .exact import solve_tied
from .qp import ForceQP, QPTerms, friction_gradient, hessian_blocks
from .results import ContactDiagnostics, ForceEstimate, FrictionEstimate

Z95 = 1.959963984540054


from .options import EstimationOptions, body_perturbations, body_uncertainty  # noqa: F401 (re-exported)


def _terms(q, dq, ddq, P_state, xbar, y, y_var, body: Body, chair: Chair, seat_on, closed: bool,
           dt, opts: EstimationOptions, *, mu_B=None, mu_C=None, W=None, ds_var=None, base=None,
           J_eom=None, stick_time: float | None = None):
    """QPTerms for given parameters (W and the slip speeds' variance reused
    when passed: a systematic perturbation changes neither), and the
    ChainState, ds variance and Jacobian of the equations' residual used
    (None when W was given without it), and the slip law's moments at B and
    C.  ``base`` = (st, M, rhs) of the same body, when only friction changes;
    ``stick_time`` (s): static friction's persistence (None:
    :func:`stick_time_of` the options)."""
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
    moments = slip.contact_moments(st, ds_var, opts, dt)
    slip_terms = slip.friction_terms(moments, chair.mu_B if mu_B is None else mu_B,
                                     chair.mu_C if mu_C is None else mu_C, xbar, seat_on, dt, opts,
                                     stick_time=stick_time_of(opts) if stick_time is None else stick_time)
    rate_sd = np.array([opts.rate_sd_N] * 10 + [opts.rate_sd_Nm] * 2)
    rate_var = rate_sd[None, :] ** 2 * np.asarray(dt)[:, None]
    y, y_var = _as_measured(y, y_var, n)
    T = QPTerms(M, rhs, W, y, y_var, **slip_terms, seat_on=np.asarray(seat_on, bool), rate_var=rate_var)
    return T, st, ds_var, (J if W_given is None else J_eom), moments


FRAMEWISE_RATE = 100.0
"""How much weaker (in sd) the random walk is where the frames are to speak one
by one (:meth:`SpanProblem.terms_at`, ``framewise``)."""


def stick_time_of(opts: EstimationOptions) -> float:
    """The persistence of static friction (s) the options fix, or their default
    where it is to be chosen per recording (``stick_time_s`` None)."""
    return opts.stick_time_default_s if opts.stick_time_s is None else float(opts.stick_time_s)


def _eom_weights(J, P_state, opts: EstimationOptions):
    """W = (J P J^T + F)^-1: the inverse covariance of the equations' residual
    from the kinematic state's covariance P (n, 3d, 3d), J (n, 9, 3d) the
    residual's Jacobian, F the model-error floor."""
    S = J @ P_state @ np.transpose(J, (0, 2, 1))
    floor = np.array([opts.eom_floor_N, opts.eom_floor_N, opts.eom_floor_Nm] * 3) ** 2
    S[:, np.arange(9), np.arange(9)] += floor
    return np.linalg.inv(S)


@dataclass
class SpanProblem:
    """The constrained estimate over one span of frames, its numbers built once.

    The kinematics are linearised about a first estimate (the exact solve
    with friction opposing slip, :meth:`build`), which fixes the equations'
    weights, the slip speeds' uncertainty and the QP's structure; the
    friction coefficients then enter only the friction terms
    (:meth:`terms_at`), so a search over them (:func:`.friction.estimate_friction`)
    re-solves without rebuilding anything else.  ``core``: the frames of the
    span that count towards a recording's friction information (a window's
    core; None: all).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    P_state: np.ndarray
    P_exempt: np.ndarray | None
    y: np.ndarray
    y_var: np.ndarray
    body: Body
    chair: Chair
    seat_on: np.ndarray
    closed: bool
    opts: EstimationOptions
    bands: bool
    qp: ForceQP
    xbar: np.ndarray
    T: QPTerms
    st: object
    ds_var: np.ndarray
    J_eom: np.ndarray
    moments: tuple
    core: slice | None = None
    _last: tuple | None = None

    @classmethod
    def build(cls, t, q, dq, ddq, P_state, y, y_var, body: Body, chair: Chair, seat_on, *, closed: bool,
              opts: EstimationOptions = EstimationOptions(), bands: bool = True, qp: ForceQP | None = None,
              P_exempt=None, core: slice | None = None) -> "SpanProblem":
        """Linearise the span's kinematics (see the class docstring); arguments as :func:`estimate_forces`."""
        t = np.asarray(t, float)
        n = t.size
        seat_on = np.asarray(seat_on, bool)
        y, y_var = _as_measured(y, y_var, n)
        st0 = chain_state(q, dq, ddq, body, chair, seat_on=closed)
        M0, rhs0 = equations_of_motion(st0, body, chair)
        xbar = _first_estimate(t, st0, M0, rhs0, y, seat_on, chair, opts)
        T, st, ds_var, J_eom, moments = _terms(q, dq, ddq, P_state, xbar, y, y_var, body, chair, seat_on, closed,
                                               np.diff(t), opts, base=(st0, M0, rhs0))
        if qp is None or qp.n != n or not np.array_equal(qp.seat_on, seat_on):
            qp = ForceQP(seat_on)
        return cls(t, q, dq, ddq, P_state, P_exempt, y, y_var, body, chair, seat_on, closed, opts, bands, qp,
                   xbar, T, st, ds_var, J_eom, moments, core)

    @property
    def measured(self) -> list[str]:
        """The quantities measured in at least one frame of the span."""
        return [q for q, j in IDX.items() if np.isfinite(self.y[:, j]).any()]

    def terms_at(self, mu_B: float, mu_C: float, stick_time: float | None = None, *,
                 framewise: bool = False) -> QPTerms:
        """The QP's terms at friction coefficients mu_B, mu_C and static friction's
        persistence ``stick_time`` (s; None: the options'), the rest unchanged;
        ``framewise``: what the frames say one by one: no persistence, and the
        random walk 100 times weaker (FRAMEWISE_RATE), there only to keep a frame
        without a measured force determinate."""
        tau = 0.0 if framewise else stick_time_of(self.opts) if stick_time is None else float(stick_time)
        if not framewise and (mu_B, mu_C, tau) == (self.chair.mu_B, self.chair.mu_C, stick_time_of(self.opts)):
            return self.T
        T = replace(self.T, **self._friction_terms(float(mu_B), float(mu_C), tau))
        return replace(T, rate_var=T.rate_var * FRAMEWISE_RATE**2) if framewise else T

    def _friction_terms(self, mu_B: float, mu_C: float, tau: float, moments=None) -> dict:
        """The friction terms (:func:`.slip.friction_terms`) at mu_B, mu_C and
        persistence tau (s), from the span's slip moments (or ``moments``)."""
        return slip.friction_terms(self.moments if moments is None else moments, mu_B, mu_C, self.xbar,
                                   self.seat_on, np.diff(self.t), self.opts, stick_time=tau)

    def log_evidence(self, mu, stick_times) -> np.ndarray:
        """The log-evidence of the span's core (:func:`.persistence.log_evidence`) at
        coefficients mu (2,) for each persistence of ``stick_times`` (s), (m,)."""
        out = []
        for tau in stick_times:
            T = self.terms_at(mu[0], mu[1], tau)
            D, B, g = hessian_blocks(T)
            out.append(persistence.log_evidence(cholesky(_pin(D, self.seat_on), B), g, T, rows=self.core))
        return np.array(out)

    def _solve(self, mu, T: QPTerms, D, B, g, bound):
        """The QP at coefficients mu (terms T) with Coulomb bounds ``bound`` (mu_B,max,
        mu_C,max), reusing the last solve when it had exactly these coefficients and bounds."""
        key = (float(mu[0]), float(mu[1]), float(bound[0]), float(bound[1]))
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        sol = self.qp.solve(D, B, g, mu_B_max=float(bound[0]), mu_C_max=float(bound[1]), x0=self.xbar)
        self._last = (key, sol)
        return sol

    def profile(self, mu, sd, P, *, bounded: bool, schur: bool = True, stick_time: float | None = None,
                evidence: tuple = (), framewise: bool = False):
        """Profile derivatives (:func:`.friction.profile_derivatives`, over the core) at
        coefficients mu (2,) and persistence ``stick_time`` (s) (``framewise``:
        without the priors that couple frames, :meth:`terms_at`): the minimiser of
        the QP with bounds mu + k max(sd, sd_slide), or of the problem without
        bounds; with the core's log-evidence at each persistence of ``evidence``
        (s).  None when the QP fails."""
        Tm = self.terms_at(mu[0], mu[1], stick_time, framewise=framewise)
        D, B, g = hessian_blocks(Tm)
        fac = cholesky(_pin(D, self.seat_on), B)
        if bounded:
            sol = self._solve(mu, Tm, D, B, g, mu + self.opts.mu_bound_sds * np.maximum(sd, self.opts.sd_slide))
            if not sol.report.usable:
                return None
            x = sol.x
        else:
            x = fac.solve(-g)
        th = np.stack([m.e1 for m in self.moments], 1)
        d = fr.profile_derivatives(Tm, x, th, P, fac, schur=schur, rows=self.core)
        return replace(d, log_evidence=self.log_evidence(mu, evidence)) if evidence else d

    def solve(self, friction: FrictionEstimate) -> ForceEstimate:
        """The estimate (with bands if asked) at the given friction coefficients:
        the Coulomb bound is mu + k sd (an estimate's sd never below the
        friction law's own scatter)."""
        used = replace(self.chair, mu_B=friction.mu_B, mu_C=friction.mu_C)
        T = self.terms_at(used.mu_B, used.mu_C, friction.stick_time_s)
        D, B, g = hessian_blocks(T)
        floor = self.opts.sd_slide if friction.source == "estimated" else 0.0
        k = self.opts.mu_bound_sds
        sol = self._solve((used.mu_B, used.mu_C), T, D, B, g, (used.mu_B + k * max(friction.sd_B, floor),
                                       used.mu_C + k * max(friction.sd_C, floor)))
        x = sol.x.copy()
        x[~self.seat_on, IDX["F_BN"]] = 0.0
        x[~self.seat_on, IDX["F_BT"]] = 0.0
        n = self.t.size
        mB, mC = self.moments
        contacts = ContactDiagnostics(slip.slip_labels(mB, self.st.ds_B, self.seat_on, self.opts),
                                      slip.slip_labels(mC, self.st.ds_C, np.ones(n, bool), self.opts), sol.active)
        if not self.bands:
            return ForceEstimate(self.t, x, None, None, None, sol.report, contacts, friction)
        contrib = self._band_variance(T, D, B, x, friction, used)
        sd = np.sqrt(sum(contrib.values()))
        lo, hi = x - Z95 * sd, x + Z95 * sd
        for i in (IDX["F_aN"], IDX["F_BN"], IDX["F_CN"]):
            lo[:, i] = np.maximum(lo[:, i], 0.0)
        return ForceEstimate(self.t, x, lo, hi, sd, sol.report, contacts, friction, contrib)

    def _band_variance(self, T: QPTerms, D, B, x, friction: FrictionEstimate, used: Chair) -> dict:
        """The band's variance by source: the Laplace covariance of the minimiser
        (F_BN, F_BT pinned where the seat contact is off) and, to first order,
        the systematic parameters (friction coefficients, body parameters)."""
        fac = cholesky(_pin(D, self.seat_on), B)
        contrib = {"kinematics, force plate and friction indeterminacy":
                   self._laplace_variance(T, fac, used, friction.stick_time_s)}
        grad = self._gradient_changes(T, x, friction, used)
        if grad:
            R = np.stack(list(grad.values()), axis=-1)        # (n, 12, p)
            R[~self.seat_on, IDX["F_BN"], :] = 0.0
            R[~self.seat_on, IDX["F_BT"], :] = 0.0
            dX = -fac.solve(R)
            for k, name in enumerate(grad):
                contrib[name] = dX[:, :, k] ** 2
        return contrib

    def _laplace_variance(self, T: QPTerms, fac, used: Chair, tau: float):
        """diag(H^-1) with the smoother's covariance calibrated (``kin_var_scale``):
        the same terms with the kinematic covariance scaled in the equations'
        weights and the slip moments (the insensitive-angle frames exempt)."""
        o = self.opts
        if o.kin_var_scale == 1.0:
            Sig = fac.inverse_blocks()
        else:
            s = o.kin_var_scale
            P_band = s * self.P_state if self.P_exempt is None else s * self.P_state + (1.0 - s) * self.P_exempt
            if self.P_exempt is None:
                ds_band = self.ds_var * s
            else:
                Js = state_jacobian(self.q, self.dq, self.ddq, self.body, self.chair, seat_on=self.closed,
                                    fn=lambda c: np.stack([c.ds_B, c.ds_C], 1))
                ds_band = np.einsum("nij,njk,nik->ni", Js, P_band, Js)
            Tb = replace(T, W=_eom_weights(self.J_eom, P_band, o),
                         **self._friction_terms(used.mu_B, used.mu_C, tau,
                                                slip.contact_moments(self.st, ds_band, o, np.diff(self.t))))
            Db, Bb, _ = hessian_blocks(Tb)
            Sig = inverse_blocks(_pin(Db, self.seat_on), Bb)
        return np.clip(np.diagonal(Sig, axis1=1, axis2=2), 0.0, None)

    def _gradient_changes(self, T: QPTerms, x, friction: FrictionEstimate, used: Chair) -> dict:
        """The change of the cost's gradient at x per systematic parameter moved by its sd."""
        o = self.opts
        grad = {}
        if friction.sd_B > 0 or friction.sd_C > 0:
            # the coefficients' (posterior) uncertainty, moved along the columns of its Cholesky factor:
            # the sum of the two squared changes is the first-order variance, correlation included
            L = friction.cholesky()
            gf = friction_gradient(T, x)
            for name, (dB, dC) in (("mu_B", L[:, 0]), ("mu_C", (0.0, L[1, 1]))):
                grad[name] = perturb.friction_gradient_change(
                    T, x, **self._friction_terms(used.mu_B + dB, used.mu_C + dC, friction.stick_time_s), g0=gf)
        g0 = perturb.eom_gradient(T.W, T.M, T.rhs, x)
        for name, key, sd in body_perturbations(o):
            grad[name] = perturb.body_gradient_change(T, x, self.st, self.body, self.body.scaled(**{key: 1 + sd}),
                                                      used, g0=g0)
        return grad


def _first_estimate(t, st0, M0, rhs0, y, seat_on, chair: Chair, opts: EstimationOptions):
    """A first estimate to linearise around: the exact solve with friction
    opposing slip.  With the seat contact on it needs one known quantity: the
    footrest force where measured, else another measured one."""
    n = t.size
    cB0, cC0 = friction_ratio_slip(st0, chair, v_slip=opts.v_slip)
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
    return np.nan_to_num(xbar)


def span_friction(spans: list["SpanProblem"], chair: Chair, opts: EstimationOptions) -> FrictionEstimate:
    """The friction coefficients of the spans of one recording (in this process)."""
    def evaluate(mu, sd, P, **kw):
        return fr.sum_derivatives([sp.profile(mu, sd, P, **kw) for sp in spans])
    measured = sorted({q for sp in spans for q in sp.measured})
    return fr.estimate_friction(evaluate, chair, opts, measured=measured,
                                seat_any=any(bool(sp.seat_on.any()) for sp in spans))


def estimate_forces(t, q, dq, ddq, P_state, y, y_var, body: Body, chair: Chair, seat_on, *,
                    closed: bool, opts: EstimationOptions = EstimationOptions(),
                    bands: bool = True, qp: ForceQP | None = None,
                    friction: FrictionEstimate | None = None, P_exempt=None) -> ForceEstimate:
    """Constrained estimate of the twelve quantities with bands, over one span.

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
    friction : coefficients to use as they are (e.g. a recording's estimate
        for one of its windows); None: the chair's prior, estimated from this
        span's data where ``opts.estimate_mu`` says so (:func:`span_friction`).
    P_exempt : (n, 3d, 3d) the part of P_state that ``opts.kin_var_scale``
        leaves as it is (the smoother's insensitive-angle frames), or None: the
        band uses s P_state + (1 - s) P_exempt.
    """
    sp = SpanProblem.build(t, q, dq, ddq, P_state, y, y_var, body, chair, seat_on, closed=closed, opts=opts,
                           bands=bands, qp=qp, P_exempt=P_exempt)
    if friction is None:
        friction = span_friction([sp], chair, opts)
    return sp.solve(friction)


def _pin(D, seat_on):
    """Diagonal blocks with F_BN, F_BT pinned (a large weight) where the seat contact is off (a copy)."""
    D = D.copy()
    D[~seat_on, IDX["F_BN"], IDX["F_BN"]] += 1e12
    D[~seat_on, IDX["F_BT"], IDX["F_BT"]] += 1e12
    return D


def _as_measured(y, y_var, n):
    """(n, 12) measured quantities and variances; a (n,) pair is F_aN alone."""
    y = np.asarray(y, float); y_var = np.asarray(y_var, float)
    if y.ndim == 1:
        Y = np.full((n, 12), np.nan); V = np.full((n, 12), np.inf)
        Y[:, IDX["F_aN"]] = y; V[:, IDX["F_aN"]] = y_var
        return Y, V
    return y, y_var
