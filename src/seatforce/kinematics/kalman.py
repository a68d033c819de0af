"""Kalman smoothing of the chain's motion from noisy angles or markers.

Model (one block per degree of freedom q of the chain):
    x = (q, dq, ddq[, dddq]) driven by white jerk (order 3) or snap (order 4),
    y_k = h(q_k) + v_k,   v_k ~ N(0, diag(sigma_c^2)),
with h the closed chain (:mod:`.measurement`): three measured angles, one
angle, or three markers all inform the single degree of freedom (two with the
seat contact off), so the chain constraint is never lost.  Channels measured
directly and independently (:class:`.measurement.DirectMeasurement`: marker
coordinates, the sit-to-stand angles) are smoothed one by one, so the cost is
linear in channels.

Estimation (docs/kinematics.md gives the reasons):
1. Noise level sigma_c of each channel: fixed by the caller (trial.toml,
   ``--sd``), else estimated from the channel's own high-frequency content
   (:func:`channel_noise_sd`: its robust content above the motion's band,
   floored by its quantisation step and by 1e-6 of its spread), never by
   maximum likelihood (coloured noise drives the likelihood's noise level to
   zero on real recordings).
2. Gauss-Newton iterations on the whole trajectory (an iterated extended
   smoother), each a banded linear solve (:mod:`.batch`), kept inside the
   physical postures of the chain (B on the thigh, C on the torso:
   :func:`seatforce.model.chain.physical_range`).
3. Tracking glitches: iteratively reweighted with Student-t weights, then
   samples whose residual exceeds ``outlier_z`` sigmas are rejected (counted,
   treated as missing: the smoother bridges them like gaps).
4. The process spectral density of each degree of freedom by maximum
   likelihood (exact Gaussian likelihood of the linearised model, from the
   banded Cholesky factor), then the smoothest within its 95 % profile interval.
5. Means and covariances of (q, dq, ddq) at every sample from the same banded
   factor (selected inversion, :mod:`seatforce.linalg`); ``covariance="rts"``
   runs the Kalman filter and RTS smoother (:mod:`.rts`) instead, the same numbers.
   With one measured angle, where it cannot tell the posture from its mirror
   image across an extremum of theta_j(theta1), the band of theta1 is widened
   to reach the mirrored physical posture (:func:`_mirror_variance`).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from .batch import batch_smooth
from .rts import rts_smooth
from .measurement import DirectMeasurement
from .statespace import block_model, scaling

QUANT_METHOD = "estimated: floor at the channel's quantisation step / sqrt(12)"


@dataclass(frozen=True)
class KinematicEstimate:
    """Smoothed independent coordinates of the chain.

    t : (n,) s.  q, dq, ddq : (n, d).  cov : (n, 3d, 3d) covariance of
    (q_1..q_d, dq_1..dq_d, ddq_1..ddq_d).  rejected : (n, m) samples rejected as
    glitches.  missing : (n, m) samples absent in the data.  q_c : (d,) process
    spectral densities; meas_sd : (m,) measurement sigma of each channel (its
    unit: rad or m); meas_sd_source : (m,) where each came from ("trial.toml",
    "--sd", "estimated: ..."); channels : (m,) channel names; order : 3 or 4;
    loglik : of the final model; bridged : samples with no usable measurement
    (missing or rejected) that the smoother bridged.  cov_exempt : (n, 3d, 3d)
    or None, the part of cov that a calibration of the white-jerk model
    (``EstimationOptions.kin_var_scale``) must not shrink: the whole covariance
    of the samples where one measured angle is insensitive to the posture (near
    an extremum of theta_j(theta1)), where the linearised band is no
    conservative random-walk band but the only honest width there is.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    cov: np.ndarray
    rejected: np.ndarray
    missing: np.ndarray
    q_c: np.ndarray
    meas_sd: np.ndarray
    meas_sd_source: tuple[str, ...]
    channels: tuple[str, ...]
    order: int
    loglik: float
    iterations: int
    bridged: int
    cov_exempt: np.ndarray | None = None

    @property
    def meas_sd_fixed(self) -> bool:
        """Whether every channel's noise level was given rather than estimated."""
        return not any(s.startswith("estimated") for s in self.meas_sd_source)


MOTION_BAND_HZ = 4.0
"""Above this frequency a channel's content is taken as noise when its noise
level is estimated.  Seated pushes, rocking and sit-to-stand stay well below
it; walking markers are usually low-passed at 6 Hz (Winter 2009, ch. 3), and
on the real leg2d-walking recording the band 4 Hz, by counting the skin-motion
content at 4-6 Hz as noise too, brings the hip moment to the reference
analysis (docs/kinematics.md).  Faster motions: give the noise level."""


GROSS_SPREADS = 10.0
"""A sample farther than this many times its channel's robust spread (5th to
95th percentile of its values) from the median of its seven neighbours is
absurd (a 1e300 in a column of angles): it never enters a noise estimate."""


def gross_outliers(y) -> np.ndarray:
    """(n, m) bool: the absurd samples of y (n, m) (:data:`GROSS_SPREADS`);
    a smooth motion, however fast, stays within its own spread of its
    running median, tracking glitches within a fraction of it."""
    y = np.atleast_2d(np.asarray(y, float))
    spread = np.zeros(y.shape[1])
    for c, col in enumerate(y.T):
        v = col[np.isfinite(col)]
        if v.size:
            lo, hi = np.percentile(v, [5, 95])
            spread[c] = hi - lo
    with np.errstate(over="ignore", invalid="ignore"):
        return _stand_out(y, GROSS_SPREADS * np.maximum(spread, 1e-300), 1.0)


def channel_noise_sd(y, t=None, *, band_hz: float = MOTION_BAND_HZ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Noise level of each channel of y (n, m) from its own high-frequency content.

    The content above ``band_hz`` (what a zero-lag 4th-order Butterworth
    low-pass at band_hz removes, gaps bridged linearly for the filter only) is
    taken as noise: sigma = 1.4826 MAD(residual) / sqrt(mean (1 - |H|^2)^2), exact
    for white noise, and for coloured noise (skin motion, filtered IMU angles)
    far above the sample-to-sample scatter that maximum likelihood collapses
    to; robust to glitches (MAD), blind to drift.  At low sample rates
    (fs < 4 band_hz) or without times, the median absolute third difference
    (var(d^3 y) = 20 sigma^2 for white noise) is used instead.  Never zero:
    floored by the channel's quantisation (smallest step / sqrt(12)) and by
    1e-6 of its spread.  Returns sigma (m,) (NaN for a channel with too few
    samples) and where each came from.  Absurd samples (:func:`gross_outliers`)
    are left out first: one 1e300 would otherwise ring through the filter into
    every residual and set the floor by its own size.
    """
    y = np.atleast_2d(np.asarray(y, float))
    y = np.where(gross_outliers(y), np.nan, y)
    n = y.shape[0]
    fs = None
    if t is not None and n > 1:
        fs = 1.0 / float(np.median(np.diff(np.asarray(t, float))))
    spectral = fs is not None and fs >= 4 * band_hz and n >= 30
    if spectral:
        from scipy.signal import butter, sosfiltfilt, sosfreqz
        sos = butter(4, band_hz / (0.5 * fs), output="sos")
        # white noise keeps the fraction mean((1 - |H|^2)^2) of its variance in the residual
        # of the zero-lag (forward-backward, response |H|^2) filter
        _, resp = sosfreqz(sos, worN=4096)
        gain = np.sqrt(np.mean((1.0 - np.abs(resp) ** 2) ** 2))
    sd = np.full(y.shape[1], np.nan)
    src = []
    for c, col in enumerate(y.T):
        ok = np.isfinite(col)
        if ok.sum() < 8:
            src.append("estimated: too few samples")
            continue
        if spectral:
            idx = np.arange(n)
            filled = np.interp(idx, idx[ok], col[ok])
            r = (filled - sosfiltfilt(sos, filled))[ok]
            est = 1.4826 * np.median(np.abs(r - np.median(r))) / gain
            how = f"estimated: content above {band_hz:g} Hz (robust)"
        else:
            d3 = np.diff(col, 3)
            d3 = d3[np.isfinite(d3)]
            est = 1.4826 * np.median(np.abs(d3 - np.median(d3))) / np.sqrt(20.0) if d3.size >= 5 else 0.0
            how = "estimated: median absolute 3rd difference"
        steps = np.abs(np.diff(col))
        steps = steps[np.isfinite(steps) & (steps > 0)]
        quant = steps.min() / np.sqrt(12.0) if steps.size else 0.0
        v = col[ok]
        spread = 1e-6 * max(float(np.subtract(*np.percentile(v, [75, 25]))), float(np.abs(v).max()), 1e-12)
        sd[c] = max(est, quant, spread)
        src.append(how if est >= max(quant, spread) else QUANT_METHOD)
    return sd, tuple(src)


def robust_noise_sd(y) -> float:
    """One noise level for all channels of y (n, m): the median of
    :func:`channel_noise_sd` (NaN when no channel has enough samples)."""
    sd, _ = channel_noise_sd(y)
    sd = sd[np.isfinite(sd)]
    return float(np.median(sd)) if sd.size else float("nan")


@lru_cache(maxsize=16)
def _unit_model(dts: bytes, p: int, d: int, D: bytes):
    """Scaled transitions, unit process noise, its inverse and log-determinants
    for the steps ``dts`` (float64 bytes) and scaling D (x = D z): the same
    for every live window of a session, so built once (read-only arrays)."""
    dts_, D_ = np.frombuffer(dts), np.frombuffer(D)
    F, Q1 = block_model(dts_, p, np.ones(d))
    Di = 1.0 / D_
    Fz = Di[None, :, None] * F * D_[None, None, :]
    Qz1 = Di[None, :, None] * Q1 * Di[None, None, :]
    out = (Fz, Qz1, np.linalg.inv(Qz1), np.linalg.slogdet(Qz1)[1])
    for a in out:
        a.flags.writeable = False
    return out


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
            self._unit = _unit_model(self.dts.tobytes(), self.p, self.d, self.D.tobytes())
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


def _initial_q(y, model, t, sd=None) -> np.ndarray:
    """A first guess of q from the measurements sample by sample (the model's
    ``initial``, given the noise levels sd (m,)), gaps interpolated."""
    q = np.array(model.initial(y, sd=sd), float)
    for k in range(model.dof):
        ok = np.isfinite(q[:, k])
        if ok.sum() == 0:
            raise ValueError("no usable measurement")
        q[:, k] = np.interp(t, t[ok], q[ok, k])
    return q


def _running_median(y, half: int):
    """The median of each sample's 2 half + 1 neighbours (edges repeated), NaN
    ignored (NaN where all are missing): np.nanmedian over the sliding windows,
    the same numbers, from one sort (nanmedian's masked path cost a live window
    a seventh of its smoothing)."""
    pad = np.pad(y, ((half, half), (0, 0)), mode="edge")
    win = np.sort(np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0), axis=-1)   # NaN last
    cnt = np.isfinite(win).sum(-1)
    hi = np.take_along_axis(win, np.maximum(cnt // 2, 0)[..., None], -1)[..., 0]
    lo = np.take_along_axis(win, np.maximum((cnt - 1) // 2, 0)[..., None], -1)[..., 0]
    med = np.where(cnt % 2 == 1, hi, (lo + hi) / 2.0)
    return np.where(cnt > 0, med, np.nan)


def _stand_out(y, sd, z, *, half: int = 3):
    """Samples farther than z sigmas from the median of their 2 half + 1
    neighbours (a first guess of tracking glitches: a smooth motion stays
    within a fraction of a sigma of its running median at camera rates)."""
    n = y.shape[0]
    if n < 2 * half + 1:
        return np.zeros(y.shape, bool)
    med = _running_median(y, half)
    return np.abs(np.nan_to_num(y - med)) > z * sd


def _noise_levels(t, y, meas_sd, fixed_label):
    """Per-channel sigma (m,) and sources from the caller's meas_sd (None,
    scalar, or (m,) with NaN = estimate) and the data."""
    m = y.shape[1]
    given = np.full(m, np.nan) if meas_sd is None else np.broadcast_to(np.asarray(meas_sd, float), (m,)).copy()
    if np.all(np.isfinite(given)):
        est, est_src = given, ("",) * m
    else:
        est, est_src = channel_noise_sd(y, t)
    sd = np.where(np.isfinite(given), given, est)
    src = tuple(fixed_label if np.isfinite(g) else e for g, e in zip(given, est_src))
    if np.any(np.isfinite(given) & (given <= 0)):
        raise ValueError("a given noise level must be positive")
    if not np.all(np.isfinite(sd)):
        raise ValueError("too few samples to estimate the noise of channel "
                         f"{int(np.flatnonzero(~np.isfinite(sd))[0])}")
    return sd, src


def smooth_chain(t, y, model, *, meas_sd=None, order: int = 3,
                 q_c=None, outlier_z: float = 4.5, max_iter: int = 30,
                 tune: bool = True, init=None, covariance: str = "banded",
                 tune_tol: float = 1e-3, smoothest: bool = True,
                 fixed_label: str = "trial.toml", reweight_iterations: int = 8) -> KinematicEstimate:
    """Smooth the chain's motion from measurements.

    Parameters
    ----------
    t : (n,) sample times (s), strictly increasing (gaps allowed).
    y : (n, m) measurements (rad for angles, m for markers), NaN = missing.
    model : AngleMeasurement, MarkerMeasurement or DirectMeasurement.
    meas_sd : measurement sigma, one for all channels or (m,) with NaN =
        estimate that channel (:func:`channel_noise_sd`); None estimates all.
    order : 3 (white jerk) or 4 (white snap).
    q_c : process spectral density if known (scalar or (d,)); else tuned by ML.
    outlier_z : residuals beyond this many sigmas are rejected as glitches.
    init : (n, d) a first guess of q (e.g. the previous window's), else from
        the measurements.
    covariance : "banded" (selected inversion of the banded posterior
        precision; "batch" is the same) or "rts" (Kalman filter and RTS
        smoother of the final linearised model: the same numbers, slower).
    tune_tol : tolerance of the likelihood search in log spectral density.
    smoothest : of the process densities the data cannot tell apart (log-
        likelihood within 1.92 of its maximum: a 95 % profile interval), take
        the smoothest; False takes the maximum-likelihood one.
    fixed_label : how a given meas_sd is reported (meas_sd_source).
    reweight_iterations : at most this many Student-t reweighting passes
        against glitches before the outright rejection (a live window keeps it
        small: its cost must stay bounded; the rejection still runs).
    """
    t = np.asarray(t, float); y = np.asarray(y, float)
    if y.ndim == 1:
        y = y[:, None]
    sd, src = _noise_levels(t, y, meas_sd, fixed_label)
    names = tuple(getattr(model, "names", ())) or tuple(f"y{k}" for k in range(y.shape[1]))
    kw = dict(order=order, outlier_z=outlier_z, max_iter=max_iter, tune=tune, covariance=covariance,
              tune_tol=tune_tol, smoothest=smoothest, reweight_iterations=reweight_iterations)
    if isinstance(model, DirectMeasurement) and model.dof > 1:
        # independent channels: one small problem each, linear in channels
        qcs = np.broadcast_to(np.asarray(q_c, float), (model.dof,)) if q_c is not None else [None] * model.dof
        parts = [_smooth(t, y[:, [k]], DirectMeasurement((nm,), angles=model.angles), sd[k:k + 1],
                         q_c=qcs[k], init=None if init is None else np.asarray(init, float)[:, [k]], **kw)
                 for k, nm in enumerate(model.names)]
        d, n = model.dof, t.size
        cov = np.zeros((n, 3 * d, 3 * d))
        for k, pt in enumerate(parts):
            idx = np.array([k, d + k, 2 * d + k])
            cov[:, idx[:, None], idx[None, :]] = pt["cov"]
        cat = lambda key: np.concatenate([pt[key] for pt in parts], 1)  # noqa: E731
        return KinematicEstimate(t, cat("q"), cat("dq"), cat("ddq"), cov, cat("rejected"), cat("missing"),
                                 np.concatenate([pt["q_c"] for pt in parts]), sd, src, names, order,
                                 float(sum(pt["loglik"] for pt in parts)), sum(pt["iterations"] for pt in parts),
                                 int(sum(pt["bridged"] for pt in parts)))
    r = _smooth(t, y, model, sd, q_c=q_c, init=init, **kw)
    return KinematicEstimate(t, r["q"], r["dq"], r["ddq"], r["cov"], r["rejected"], r["missing"], r["q_c"],
                             sd, src, names, order, r["loglik"], r["iterations"], r["bridged"], r["cov_exempt"])


MIRROR_MIN_RAD = 0.05
"""A run of samples whose mirror postures all lie nearer than this (rad) is not
tried on the other side of the extremum (the smoother's band covers both)."""


def _mirror_postures(model, q, bounds, *, grid: int = 2001):
    """The mirror image of each posture q (n,) across the nearest extremum of
    the one measured angle h(theta1) inside the physical postures ``bounds``:
    q' on the other side of the extremum with h(q') = h(q), or the physical end
    on that side when h never gets back there.  Returns (mirror (n,), NaN
    where h has no extremum; h(q) (n,); h'(q) (n,); h at the extremum (n,))."""
    lo, hi = bounds
    g = np.linspace(lo, hi, grid)
    hg = model(g[:, None])[0][:, 0]
    dh = np.diff(hg)
    ext = np.flatnonzero(dh[:-1] * dh[1:] <= 0) + 1
    hq, J = model(q[:, None])
    hq, Jq = hq[:, 0], J[:, 0, 0]
    mirror = np.full_like(q, np.nan)
    if ext.size == 0:
        return mirror, hq, Jq, np.full_like(q, np.nan)
    near = ext[np.argmin(np.abs(g[ext][None, :] - q[:, None]), axis=1)]
    edges = np.concatenate([[0], ext, [grid - 1]])
    for e in np.unique(near):
        k = int(np.flatnonzero(edges == e)[0])
        rows = np.flatnonzero(near == e)
        for side_lo, side_hi, sel in ((edges[k - 1], e, q[rows] > g[e]), (e, edges[k + 1], q[rows] <= g[e])):
            # samples on one side of the extremum mirror into the segment on the other
            r = rows[sel]
            if r.size == 0:
                continue
            seg = np.arange(side_lo, side_hi + 1)
            order = np.argsort(hg[seg])
            hs, gs = hg[seg][order], g[seg][order]
            far = g[side_lo] if side_hi == e else g[side_hi]     # the physical end on that side
            mirror[r] = np.where((hq[r] >= hs[0]) & (hq[r] <= hs[-1]), np.interp(hq[r], hs, gs), far)
    return mirror, hq, Jq, hg[near]


def _mirror_variance(model, q, var_q, bounds, *, z: float = 1.959963984540054):
    """Extra variance of q (n,) where one measured angle cannot tell q from its
    mirror image across an extremum of h (theta2 of a near-horizontal thigh):
    when the extremum's value lies inside the measurement-space band
    |h(q) - h(q_e)| < z |h'(q)| sd, the band of q is widened to reach the
    mirrored posture q' (:func:`_mirror_postures`): var += ((q - q') / z)^2.
    Also returns how insensitive the angle is at each sample, (n,) in 0..1:
    1 where it is ambiguous so, falling to 0 where the extremum lies twice as
    far as the band reaches (the part of the covariance exempt from the
    white-jerk calibration: :class:`KinematicEstimate`)."""
    mirror, hq, Jq, h_ext = _mirror_postures(model, q, bounds)
    reach = z * np.abs(Jq) * np.sqrt(np.maximum(var_q, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(reach > 0, np.abs(hq - h_ext) / reach, np.inf)
    amb = np.isfinite(mirror) & (ratio < 1.0)
    exempt = np.where(np.isfinite(mirror), np.clip(2.0 - ratio, 0.0, 1.0), 0.0)
    return np.where(amb, ((q - np.where(amb, mirror, q)) / z) ** 2, 0.0), exempt


def _side_runs(q, mirror):
    """Maximal runs (start, stop) of consecutive samples on one side of their
    extremum (the side: q above or below the midpoint of q and its mirror)."""
    side = np.where(np.isfinite(mirror), np.sign(q - mirror), 0.0)
    cut = np.flatnonzero(np.diff(side) != 0) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [q.size]])
    return [(int(a), int(b)) for a, b in zip(starts, stops) if side[a] != 0]


# -- the smoother's steps: named pure functions over an explicit state --------------------------
#
# ``_Setup`` is what one smoothing problem fixes (data, model, noise, bounds, prior covariance,
# options); ``_State`` is what the iterations carry (postures, the last Gauss-Newton iterate, the
# prior mean, counts).  Every step takes them and returns a new state; none keeps anything of its
# own (the ``_Problem`` caches its matrices per process density, a memo of a pure function).


@dataclass(frozen=True)
class _Setup:
    """What one smoothing problem fixes.

    pb : the scaled state-space problem; model : the measurement model; y :
    (n, m) measurements; sd : (m,) their noise levels; bounds : (lo, hi) of
    theta1's physical postures or None; P0, P0i : the prior covariance of the
    first state and its inverse; step_tol : Gauss-Newton's convergence step
    (rad or m); the rest are :func:`smooth_chain`'s options."""

    pb: _Problem
    model: object
    y: np.ndarray
    sd: np.ndarray
    bounds: tuple | None
    P0: np.ndarray
    P0i: np.ndarray
    step_tol: float
    outlier_z: float
    max_iter: int
    tune: bool
    tune_tol: float
    smoothest: bool
    reweight_iterations: int


@dataclass(frozen=True)
class _State:
    """What the smoother's iterations carry.

    zq : (n, d) postures (the independent coordinates q); x : (n, s) the last
    Gauss-Newton iterate, the whole scaled state (None before the first); m0 :
    (s,) the prior mean of the first state; iters : Gauss-Newton steps so far;
    ml_prev : the last maximum-likelihood log density (one dof; the next
    search starts there) or None."""

    zq: np.ndarray
    x: np.ndarray | None
    m0: np.ndarray
    iters: int = 0
    ml_prev: float | None = None


def _setup(t, y, model, sd, *, order, init, **opts) -> tuple[_Setup, _State]:
    """The problem's fixed parts and its first state (postures from ``init`` or the data, clipped)."""
    tau = float(np.median(np.diff(t)))
    pb = _Problem(t, y, model, order, tau)
    sd = np.asarray(sd, float)
    zq = _initial_q(y, model, t, sd) if init is None else np.array(init, float)
    bounds = model.physical_range(np.nanmedian(zq[:, 0])) if hasattr(model, "physical_range") else None
    if bounds is not None:
        zq[:, 0] = np.clip(zq[:, 0], *bounds)
    pb.set_coupling(zq)
    m0, P0 = pb.prior(zq[0])
    s = _Setup(pb, model, y, sd, bounds, P0, np.linalg.inv(P0), 2e-3 * float(np.min(sd)), **opts)
    return s, _State(zq, None, m0)


def _solve(s: _Setup, m0, qc, lin, w, *, loglik: bool = True):
    """The linearised MAP trajectory (banded solve) at process densities qc and
    weights w (n, m); with ``loglik`` also its objective and likelihood."""
    F, Q, Qi, ld = s.pb.matrices(qc)
    H, ylin, _ = lin
    return batch_smooth(F, Q, H, w / s.sd**2, ylin, m0, s.P0, Qi=Qi, logdet_Q=ld, P0i=s.P0i, loglik=loglik)


def _objective(s: _Setup, m0, xz, qc, w, prior: bool = True) -> float:
    """The nonlinear MAP objective of the scaled state xz: prior (of the first
    state, unless ``prior`` is False), process and the measurements through the
    chain (the weights w)."""
    pb = s.pb
    F, _, Qi, _ = pb.matrices(qc)
    r0 = (xz[0] - m0) if prior else np.zeros(pb.s)
    wk = xz[1:] - np.einsum("nij,nj->ni", F, xz[:-1])
    hq = _points(s.model, xz[:, pb.pos])
    v = np.nan_to_num(s.model.residual(s.y, hq)) / s.sd
    return float(r0 @ s.P0i @ r0 + np.einsum("ni,nij,nj->", wk, Qi, wk) + np.sum(w * v**2))


def _project(s: _Setup, xz):
    """xz with the posture kept where the chain closes physically (projected Gauss-Newton); in place."""
    if s.bounds is not None:
        xz[:, s.pb.pos[0]] = np.clip(xz[:, s.pb.pos[0]], *s.bounds)
    return xz


def _line_search(s: _Setup, m0, cur, new, qc, w):
    """The step from cur towards new, halved until the nonlinear objective does not rise (at most 6 times)."""
    f0 = _objective(s, m0, cur, qc, w)
    alpha = 1.0
    while True:
        cand = _project(s, cur + alpha * (new - cur))
        if _objective(s, m0, cand, qc, w) <= f0 * (1 + 1e-12) + 1e-12 or alpha < 1 / 64:
            return cand
        alpha *= 0.5


def _gauss_newton(s: _Setup, st: _State, qc, w, its: int | None = None) -> _State:
    """Gauss-Newton from the postures st.zq (and the last iterate's whole
    state): each step the linearised MAP solution, shortened (halving) until
    the nonlinear objective does not rise, so that near an extremum of the
    measured angle, where the linearisation says little, the state does not
    jump to a worse, mirrored posture."""
    pb = s.pb
    zq, iters = st.zq, st.iters
    cur = None if st.x is None else st.x.copy()
    for _ in range(s.max_iter if its is None else its):
        iters += 1
        res = _solve(s, st.m0, qc, pb.linearise(zq), w, loglik=False)
        new = _project(s, res.mean.copy())
        if cur is not None:
            new = _line_search(s, st.m0, cur, new, qc, w)
        step = np.max(np.abs(new[:, pb.pos] - zq))
        zq, cur = new[:, pb.pos], new
        # converged far below the noise: the normal equations of the stiff
        # white-snap model carry ~1e-5 rad of rounding
        if step < s.step_tol:
            break
    return replace(st, zq=zq, x=cur, iters=iters)


def _flip_runs(s: _Setup, best: _State, f_best: float, iters: int, qc, w, tries: int):
    """One round of the branch search: each of the longest runs of samples on
    one side of the extremum flipped to its mirror postures and refitted.
    Returns (best state, its objective, Gauss-Newton steps so far, improved)."""
    mirror = _mirror_postures(s.model, best.zq[:, 0], s.bounds)[0]
    runs = _side_runs(best.zq[:, 0], mirror)
    if len(runs) < 2:
        return best, f_best, iters, False
    improved = False
    # runs whose mirror lies near (wandering across the extremum at rest) change nothing
    far = [r for r in runs if np.max(np.abs(best.zq[r[0]:r[1], 0] - mirror[r[0]:r[1]])) > MIRROR_MIN_RAD]
    for a, b in sorted(far, key=lambda r: r[0] - r[1])[:tries]:
        z_try = best.zq.copy()
        z_try[a:b, 0] = mirror[a:b]
        tried = _gauss_newton(s, replace(best, zq=z_try, x=None, m0=s.pb.prior(z_try[0])[0], iters=iters), qc, w,
                              its=10)
        iters = tried.iters
        f = _objective(s, tried.m0, tried.x, qc, w, prior=False)
        if f < f_best - 1e-6 * max(1.0, abs(f_best)):
            best, f_best, improved = tried, f, True
    return best, f_best, iters, improved


def _branch_search(s: _Setup, st: _State, qc, w, *, rounds: int = 2, tries: int = 4) -> _State:
    """One measured angle with an extremum inside the physical postures (theta2
    near a horizontal thigh): a run of samples may sit on the mirror side of
    the extremum (at rest the angle cannot tell), from where Gauss-Newton
    does not come back.  Each of the longest runs on one side is flipped to
    its mirror postures (when they lie more than MIRROR_MIN_RAD away) and
    refitted; the fit of the lowest objective (process and measurements) is
    kept, a few rounds."""
    if s.bounds is None or s.y.shape[1] != 1 or s.pb.d != 1 or st.x is None:
        return st
    best, f_best, iters, changed = st, _objective(s, st.m0, st.x, qc, w, prior=False), st.iters, False
    for _ in range(rounds):
        best, f_best, iters, improved = _flip_runs(s, best, f_best, iters, qc, w, tries)
        changed = changed or improved
        if not improved:
            break
    best = replace(best, iters=iters)
    return _gauss_newton(s, best, qc, w) if changed else best


def _nll(s: _Setup, m0, lin, w):
    """The negative log-likelihood of log process densities (the linearised model at ``lin``)."""
    def nll(lx):
        try:
            return -_solve(s, m0, np.exp(lx), lin, w).loglik
        except np.linalg.LinAlgError:
            # a density so small that the banded precision is not numerically
            # positive definite (its process part ~1/q_c swamps the data): no fit
            return np.inf
    return nll


def _ml_density(s: _Setup, nll, qc, ml_prev):
    """The maximum-likelihood log densities (d,) and their nll; one dof: a
    bounded search near the previous one (all of it when it ends at an edge)."""
    if s.pb.d != 1:
        r = minimize(nll, np.log(qc), method="Nelder-Mead",
                     options={"xatol": s.tune_tol, "fatol": 1e-4, "maxiter": 400})
        return r.x, r.fun, ml_prev
    full = (np.log(1e-6), np.log(1e12))
    lo_b, hi_b = full if ml_prev is None else (max(full[0], ml_prev - 3.0), min(full[1], ml_prev + 3.0))
    r = minimize_scalar(lambda v: nll(np.array([v])), bounds=(lo_b, hi_b), method="bounded",
                        options={"xatol": s.tune_tol})
    if ml_prev is not None and min(r.x - lo_b, hi_b - r.x) < 10 * s.tune_tol:   # at an edge: search it all
        r = minimize_scalar(lambda v: nll(np.array([v])), bounds=full, method="bounded",
                            options={"xatol": s.tune_tol})
    return np.array([r.x]), r.fun, float(r.x)


def _smoothest_within(nll, lx, best):
    """The likelihood is flat over a range of process densities that differ in
    how rough the accelerations are: the smoothest within its 95 % profile
    interval (log-likelihood within 1.92 of the maximum), all densities scaled together."""
    lo, hi = -np.log(1e3), 0.0
    inside = lambda a: nll(lx + a) <= best + 1.92  # noqa: E731
    if inside(lo):
        return lx + lo
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if inside(mid) else (mid, hi)
    return lx + hi


def _tune_q(s: _Setup, st: _State, qc, w):
    """Process densities by maximum likelihood at the postures st.zq (then the
    smoothest the data cannot tell from it, with ``smoothest``); returns
    (q_c (d,), the state with the search's last log density)."""
    if not s.tune:
        return qc, st
    nll = _nll(s, st.m0, s.pb.linearise(st.zq), w)
    lx, best, ml_prev = _ml_density(s, nll, qc, st.ml_prev)
    if s.smoothest:
        lx = _smoothest_within(nll, lx, best)
    return np.exp(lx), replace(st, ml_prev=ml_prev)


def _points(model, q):
    """h(q) without its Jacobian where the model offers that (markers), else from h itself."""
    return model.points(q) if hasattr(model, "points") else model(q)[0]


def _reject(s: _Setup, zq):
    """Samples whose residual exceeds outlier_z sigmas (n, m), and the weights without them."""
    hq = _points(s.model, zq)
    r = np.abs(np.nan_to_num(s.model.residual(s.y, hq))) / s.sd
    rej = (~s.pb.missing) & (r > s.outlier_z)
    return rej, np.where(s.pb.missing | rej, 0.0, 1.0)


def _is_clean(s: _Setup, zq) -> bool:
    """No residual beyond outlier_z sigmas: nothing to reweight."""
    if not np.isfinite(s.y).any():
        return True
    hq = _points(s.model, zq)
    return np.nanmax(np.abs(s.model.residual(s.y, hq)) / s.sd) < s.outlier_z


def _reweight(s: _Setup, st: _State, qc, w, *, nu: float = 4.0):
    """Iteratively reweighted fits with Student-t weights (nu) against glitches,
    at most reweight_iterations passes; returns (state, weights)."""
    for _ in range(s.reweight_iterations):
        hq = _points(s.model, st.zq)
        r = s.model.residual(s.y, hq) / s.sd
        new_w = np.where(s.pb.missing, 0.0, (nu + 1.0) / (nu + np.nan_to_num(r) ** 2))
        if np.max(np.abs(new_w - w)) < 1e-3:
            break
        w = new_w
        st = _gauss_newton(s, st, qc, w, its=10)
    return st, w


def _robust_fit(s: _Setup, st: _State, qc, q_c_given: bool):
    """Steps 1-2 of the module docstring: a first fit without the samples that
    stand out of their running median (tuned when no q_c is given), reweighting
    against glitches, outright rejection, then tuning on the clean samples.
    Returns (state, q_c, weights, rejected)."""
    w = np.where(s.pb.missing, 0.0, 1.0)
    w = np.where(_stand_out(s.y, s.sd, s.outlier_z), 0.0, w)
    st = _gauss_newton(s, st, qc, w)
    if not q_c_given:
        qc, st = _tune_q(s, st, qc, w)
        st = _gauss_newton(s, st, qc, w)
    st = _branch_search(s, st, qc, w)
    clean = _is_clean(s, st.zq)
    if not clean:
        st, w = _reweight(s, st, qc, w)
    rejected, w = _reject(s, st.zq)
    if not clean or rejected.any():
        st = _gauss_newton(s, st, qc, w)
    if not q_c_given and s.tune:
        qc, st = _tune_q(s, st, qc, w)
        st = _gauss_newton(s, st, qc, w)
        rejected, w = _reject(s, st.zq)
        st = _gauss_newton(s, st, qc, w)
    return _branch_search(s, st, qc, w), qc, w, rejected


def _moments(s: _Setup, st: _State, qc, w, covariance: str):
    """Step 5: means (n, s) and covariances (n, s, s) of the scaled state of
    the final linearised model, and its log-likelihood."""
    pb = s.pb
    H, ylin, _ = pb.linearise(st.zq)
    if covariance == "rts":
        F, Q, _, _ = pb.matrices(qc)
        R = np.where(w > 0, 1.0, np.inf) * s.sd**2
        yv = np.where(w > 0, ylin, np.nan)
        rts = rts_smooth(F, Q, H, R, yv, st.m0, s.P0)
        mean_z, cov_z, loglik = rts.mean, rts.cov, rts.loglik
    elif covariance in ("banded", "batch"):
        res = _solve(s, st.m0, qc, (H, ylin, None), w)
        mean_z, cov_z, loglik = res.mean, res.marginals(), res.loglik
    else:
        raise ValueError(f"covariance must be 'banded' or 'rts', not {covariance!r}")
    # the last Gauss-Newton iterate (the final linear solve's mean when converged)
    return (mean_z if st.x is None else st.x), cov_z, loglik


def _unscaled(s: _Setup, mean_z, cov_z, order: int):
    """Unscaled q, dq, ddq (n, d) each, their covariance (n, 3d, 3d) in that
    order, and its part exempt from calibration (or None): postures clipped to
    the physical ones, one measured angle's band widened to its mirror."""
    pb, d, p = s.pb, s.pb.d, order
    x = mean_z * pb.D
    Px = cov_z * pb.D[None, :, None] * pb.D[None, None, :]
    exempt = None
    if s.bounds is not None:
        x[:, 0] = np.clip(x[:, 0], *s.bounds)
        if s.y.shape[1] == 1 and d == 1:
            extra, frac = _mirror_variance(s.model, x[:, 0], Px[:, 0, 0], s.bounds)
            Px[:, 0, 0] += extra
            exempt = frac[:, None, None] * Px
    idx = np.concatenate([np.arange(d) * p + j for j in range(3)])   # (q.., dq.., ddq..)
    q = [x[:, np.arange(d) * p + j] for j in range(3)]
    return q, Px[:, idx][:, :, idx], None if exempt is None else exempt[:, idx][:, :, idx]


def _smooth(t, y, model, sd, *, order, q_c, outlier_z, max_iter, tune, init, covariance, tune_tol, smoothest,
            reweight_iterations=8):
    """The smoother for one coupled problem with noise levels sd (m,) fixed
    (steps 2-5 of the module docstring)."""
    s, st = _setup(t, y, model, sd, order=order, init=init, outlier_z=outlier_z, max_iter=max_iter, tune=tune,
                   tune_tol=tune_tol, smoothest=smoothest, reweight_iterations=reweight_iterations)
    qc = np.broadcast_to(np.asarray(1e3 if q_c is None else q_c, float), (s.pb.d,)).copy()
    st, qc, w, rejected = _robust_fit(s, st, qc, q_c is not None)
    mean_z, cov_z, loglik = _moments(s, st, qc, w, covariance)
    (q, dq, ddq), cov, exempt = _unscaled(s, mean_z, cov_z, order)
    return {"q": q, "dq": dq, "ddq": ddq, "cov": cov, "rejected": rejected, "cov_exempt": exempt,
            "missing": s.pb.missing, "q_c": qc, "loglik": float(loglik), "iterations": st.iters,
            "bridged": int(np.sum(s.pb.missing | rejected))}
