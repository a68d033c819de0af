"""Kalman (RTS) smoothing of the chain's motion from noisy angles or markers.

Model (one block per degree of freedom q of the chain):
    x = (q, dq, ddq[, dddq]) driven by white jerk (order 3) or snap (order 4),
    y_k = h(q_k) + v_k,   v_k ~ N(0, sigma^2 I),
with h the closed chain (:mod:`.measurement`): three measured angles, one
angle, or three markers all inform the single degree of freedom (two with the
seat contact off), so the chain constraint is never lost.

Estimation:
1. Gauss-Newton iterations on the whole trajectory (an iterated extended RTS
   smoother), each a banded linear solve (:mod:`.batch`).
2. Tracking glitches: iteratively reweighted with Student-t weights, then
   samples whose residual exceeds ``outlier_z`` sigmas are rejected (counted,
   treated as missing: the smoother bridges them like gaps).
3. Noise levels by maximum likelihood: the process spectral density of each
   degree of freedom always, the measurement sigma unless trial.toml fixes it
   (exact Gaussian likelihood of the linearised model, from the banded
   Cholesky factor).
4. Means and covariances of (q, dq, ddq) at every sample by the RTS smoother
   of the final linearised model (:mod:`.rts`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from .batch import batch_smooth
from .rts import rts_smooth
from .statespace import block_model, scaling


@dataclass(frozen=True)
class KinematicEstimate:
    """Smoothed independent coordinates of the chain.

    t : (n,) s.  q, dq, ddq : (n, d).  cov : (n, 3d, 3d) covariance of
    (q_1..q_d, dq_1..dq_d, ddq_1..ddq_d).  rejected : (n, m) samples rejected as
    glitches.  missing : (n, m) samples absent in the data.  q_c : (d,) process
    spectral densities; meas_sd : measurement sigma (rad or m); meas_sd_fixed :
    whether trial.toml fixed it; order : 3 or 4; loglik : of the final model.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    cov: np.ndarray
    rejected: np.ndarray
    missing: np.ndarray
    q_c: np.ndarray
    meas_sd: float
    meas_sd_fixed: bool
    order: int
    loglik: float
    iterations: int


def robust_noise_sd(y) -> float:
    """Measurement noise from the median absolute third difference (a smooth
    motion's third differences at camera rates are mostly noise:
    var(d^3 y) = 20 sigma^2)."""
    d3 = []
    for col in np.asarray(y).T:
        d = np.diff(col, 3)
        d3.append(d[np.isfinite(d)])
    d3 = np.concatenate(d3) if d3 else np.array([])
    if d3.size < 5:
        return float("nan")
    return float(1.4826 * np.median(np.abs(d3 - np.median(d3))) / np.sqrt(20.0))


class _Problem:
    def __init__(self, t, y, model, order, tau):
        self.t, self.y, self.h, self.p = t, y, model, order
        self.n, self.m = y.shape
        self.d = model.dof
        self.s = self.d * order
        self.D = np.tile(scaling(order, tau), self.d)          # x = D z
        self.dts = np.diff(t)
        self.missing = ~np.isfinite(y)
        self.pos = np.arange(self.d) * order                   # indices of q in the state
        self.L = np.broadcast_to(np.eye(self.d), (self.n - 1, self.d, self.d))

    def set_coupling(self, zq):
        """Process-noise mixing between degrees of freedom, w = L w' with w'
        independent, from the model at the postures zq (one L per step)."""
        if hasattr(self.h, "coupling"):
            L = np.asarray(self.h.coupling(zq), float)
            self.L = 0.5 * (L[:-1] + L[1:])
            self._key = None

    def matrices(self, q_c):
        """Scaled F, Q and Q's inverse and log-determinant for spectral densities q_c."""
        key = tuple(np.round(np.log(np.asarray(q_c, float)), 12))
        if getattr(self, "_key", None) == key:
            return self._mats
        if getattr(self, "_unit", None) is None:
            F, Q1 = block_model(self.dts, self.p, np.ones(self.d))
            Di = 1.0 / self.D
            Fz = Di[None, :, None] * F * self.D[None, None, :]
            Qz1 = Di[None, :, None] * Q1 * Di[None, None, :]
            self._unit = (Fz, Qz1, np.linalg.inv(Qz1), np.linalg.slogdet(Qz1)[1])
        Fz, Qz1, Qi1, ld1 = self._unit
        p, d = self.p, self.d
        U, Ui = Qz1[:, :p, :p], Qi1[:, :p, :p]                   # the same unit block for every dof
        Sw = self.L @ np.diag(np.asarray(q_c, float)) @ np.transpose(self.L, (0, 2, 1))   # (n-1, d, d)
        Qz = np.einsum("nij,nab->niajb", Sw, U).reshape(-1, d * p, d * p)
        Qi = np.einsum("nij,nab->niajb", np.linalg.inv(Sw), Ui).reshape(-1, d * p, d * p)
        ld = ld1 + p * np.linalg.slogdet(Sw)[1]
        self._key, self._mats = key, (Fz, Qz, Qi, ld)
        return self._mats

    def linearise(self, zq):
        """Linearised measurements around the positions zq (n, d) (= q)."""
        hq, J = self.h(zq)
        H = np.zeros((self.n, self.m, self.s))
        H[:, :, self.pos] = J
        ylin = self.h.residual(self.y, hq) + np.einsum("nmd,nd->nm", J, zq)
        return H, ylin, hq

    def prior(self, z_first):
        m0 = np.zeros(self.s)
        m0[self.pos] = z_first
        sd = np.tile([0.5, 10.0, 100.0, 1000.0][: self.p], self.d) / self.D
        return m0, np.diag(sd**2)


def _initial_q(y, model, t) -> np.ndarray:
    """A first guess of q from the measurements sample by sample (the model's
    ``initial``), gaps interpolated."""
    q = np.array(model.initial(y), float)
    for k in range(model.dof):
        ok = np.isfinite(q[:, k])
        if ok.sum() == 0:
            raise ValueError("no usable measurement")
        q[:, k] = np.interp(t, t[ok], q[ok, k])
    return q


def smooth_chain(t, y, model, *, meas_sd: float | None = None, order: int = 3,
                 q_c: float | None = None, outlier_z: float = 4.5, max_iter: int = 30,
                 tune: bool = True, init=None, covariance: str = "rts",
                 tune_tol: float = 1e-3, smoothest: bool = True) -> KinematicEstimate:
    """Smooth the chain's motion from measurements.

    Parameters
    ----------
    t : (n,) sample times (s), strictly increasing (gaps allowed).
    y : (n, m) measurements (rad for angles, m for markers), NaN = missing.
    model : AngleMeasurement or MarkerMeasurement.
    meas_sd : measurement sigma if known (trial.toml); else tuned by ML.
    order : 3 (white jerk) or 4 (white snap).
    q_c : process spectral density if known; else tuned by ML.
    outlier_z : residuals beyond this many sigmas are rejected as glitches.
    init : (n, d) a first guess of q (e.g. the previous window's), else from
        the measurements.
    covariance : "rts" (Kalman filter and RTS smoother of the final linearised
        model) or "batch" (selected inversion of the same posterior precision:
        the same numbers, cheaper for short live windows).
    tune_tol : tolerance of the likelihood search in log spectral density.
    smoothest : of the process densities the data cannot tell apart (log-
        likelihood within 1.92 of its maximum: a 95 % profile interval), take
        the smoothest; False takes the maximum-likelihood one.
    """
    t = np.asarray(t, float); y = np.asarray(y, float)
    tau = float(np.median(np.diff(t)))
    pb = _Problem(t, y, model, order, tau)
    d = pb.d
    fixed_sd = meas_sd is not None
    sd = float(meas_sd) if fixed_sd else robust_noise_sd(y)
    if not np.isfinite(sd) or sd <= 0:
        sd = 1e-3
    qc = np.full(d, 1e3 if q_c is None else q_c, float)
    w_base = np.where(pb.missing, 0.0, 1.0)
    weights = w_base.copy()
    zq = _initial_q(y, model, t) if init is None else np.array(init, float)
    pb.set_coupling(zq)
    m0, P0 = pb.prior(zq[0])
    iters = 0

    def solve(qc_, sd_, lin, w_):
        F, Q, Qi, ld = pb.matrices(qc_)
        H, ylin, _ = lin
        return batch_smooth(F, Q, H, w_ / sd_**2, ylin, m0, P0, Qi=Qi, logdet_Q=ld)

    def gauss_newton(qc_, sd_, zq_, w_, its=max_iter):
        nonlocal iters
        res = None
        for _ in range(its):
            iters += 1
            res = solve(qc_, sd_, pb.linearise(zq_), w_)
            new = res.mean[:, pb.pos]
            step = np.max(np.abs(new - zq_))
            zq_ = new
            # converged far below the noise: the normal equations of the stiff
            # white-snap model carry ~1e-5 rad of rounding (the final pass is RTS)
            if step < 2e-3 * sd_:
                break
        return zq_, res

    def tune_params(qc_, sd_, zq_, w_):
        if not tune:
            return qc_, sd_
        free_sd = not fixed_sd
        x0 = np.log(np.concatenate([qc_, [sd_]])) if free_sd else np.log(qc_)
        lin = pb.linearise(zq_)

        def nll(lx):
            qv = np.exp(lx[:d]); sv = np.exp(lx[d]) if free_sd else sd_
            return -solve(qv, sv, lin, w_).loglik

        if x0.size == 1:
            r = minimize_scalar(lambda v: nll(np.array([v])), bounds=(np.log(1e-6), np.log(1e12)),
                                method="bounded", options={"xatol": tune_tol})
            lx, best = np.array([r.x]), r.fun
        else:
            r = minimize(nll, x0, method="Nelder-Mead", options={"xatol": tune_tol, "fatol": 1e-4, "maxiter": 400})
            lx, best = r.x, r.fun
        if smoothest:
            # the likelihood is flat over a range of process densities that differ in how rough
            # the accelerations are: take the smoothest within its 95 % profile interval
            # (log-likelihood within 1.92 of the maximum), scaling all densities together
            lo, hi = -np.log(1e3), 0.0
            inside = lambda a: nll(np.concatenate([lx[:d] + a, lx[d:]])) <= best + 1.92  # noqa: E731
            if not inside(lo):
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (lo, mid) if inside(mid) else (mid, hi)
                lx = np.concatenate([lx[:d] + hi, lx[d:]])
            else:
                lx = np.concatenate([lx[:d] + lo, lx[d:]])
        return np.exp(lx[:d]), (float(np.exp(lx[d])) if free_sd else sd_)

    # 1. a first fit, then reweighting against glitches (Student-t, nu = 4)
    zq, res = gauss_newton(qc, sd, zq, weights)
    if q_c is None:
        qc, sd = tune_params(qc, sd, zq, weights)
        zq, res = gauss_newton(qc, sd, zq, weights)
    nu = 4.0
    hq, _ = model(zq)
    clean = np.nanmax(np.abs(model.residual(y, hq))) < outlier_z * sd if np.isfinite(y).any() else True
    for _ in range(0 if clean else 8):
        hq, _ = model(zq)
        r = model.residual(y, hq) / sd
        new_w = np.where(pb.missing, 0.0, (nu + 1.0) / (nu + np.nan_to_num(r) ** 2))
        if np.max(np.abs(new_w - weights)) < 1e-3:
            break
        weights = new_w
        zq, res = gauss_newton(qc, sd, zq, weights, its=10)
    # 2. reject glitches outright, then tune the noise on the clean samples
    hq, _ = model(zq)
    r = np.abs(np.nan_to_num(model.residual(y, hq))) / sd
    rejected = (~pb.missing) & (r > outlier_z)
    weights = np.where(pb.missing | rejected, 0.0, 1.0)
    if not clean or rejected.any():
        zq, res = gauss_newton(qc, sd, zq, weights)
    if q_c is None or not fixed_sd:
        qc, sd = tune_params(qc, sd, zq, weights)
        zq, res = gauss_newton(qc, sd, zq, weights)
        hq, _ = model(zq)
        r = np.abs(np.nan_to_num(model.residual(y, hq))) / sd
        rejected = (~pb.missing) & (r > outlier_z)
        weights = np.where(pb.missing | rejected, 0.0, 1.0)
        zq, res = gauss_newton(qc, sd, zq, weights)
    # 3. covariances from the RTS smoother of the final linearised model
    F, Q, _, _ = pb.matrices(qc)
    H, ylin, _ = pb.linearise(zq)
    if covariance == "batch":
        res = solve(qc, sd, (H, ylin, None), weights)
        mean_z, cov_z, loglik = res.mean, res.marginals(), res.loglik
    else:
        R = np.where(weights > 0, sd**2, np.inf)
        yv = np.where(weights > 0, ylin, np.nan)
        rts = rts_smooth(F, Q, H, R, yv, m0, P0)
        mean_z, cov_z, loglik = rts.mean, rts.cov, rts.loglik
    x = mean_z * pb.D
    Px = cov_z * pb.D[None, :, None] * pb.D[None, None, :]
    p = order
    idx = np.concatenate([np.arange(d) * p + j for j in range(3)])   # (q.., dq.., ddq..)
    cov = Px[:, idx][:, :, idx]
    return KinematicEstimate(t, x[:, np.arange(d) * p], x[:, np.arange(d) * p + 1],
                             x[:, np.arange(d) * p + 2], cov, rejected, pb.missing, qc, sd,
                             fixed_sd, order, loglik, iters)
