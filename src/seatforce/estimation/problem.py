"""The estimation core: one problem, built once from a trial's configuration,
that ``identify`` (a whole trial, or overlapping windows of a long one) and
``live`` (a moving window) both call.

The problem holds the policy a session must not re-implement: the body and
chair, the seat-contact mode, the estimator's options, and the noise level
of every measured force with where it came from.  Its methods turn raw force
samples into per-frame measurements (one binning rule) and per-frame
kinematics and measurements into the twelve quantities
(:meth:`ForceProblem.estimate`, the constrained QP with bands;
:meth:`ForceProblem.exact`, the paper's G1/G2).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..quantities import QUANTITIES

from ..model.body import Body, Chair
from ..model.dynamics import IDX, equations_of_motion, friction_ratio_paper
from ..readers.measurements import ForceSamples
from .constrained import EstimationOptions, SpanProblem, body_uncertainty, span_friction
from .exact import solve_exact
from .measurements import frame_means
from .qp import ForceQP
from .results import ForceEstimate, FrictionEstimate

DEFAULT_FORCE_SD_N = 5.0
"""Force noise (1 sigma, N) used only when trial.toml gives none and the data
are too few to estimate it; the report says so."""

MIN_SAMPLES_FOR_NOISE = 10


@dataclass(frozen=True)
class QuantityNoise:
    """Noise (1 sigma) of one measured quantity: name (seatforce.QUANTITIES),
    sd (N or N m; None = not yet known) and where it came from."""

    name: str
    sd: float | None
    source: str


@dataclass(frozen=True)
class MeasuredForces:
    """Per-frame measurements: y (n, 12) frame means (NaN = not measured in
    that frame), var (n, 12) their variances (inf = none), count (n, 12)
    valid samples per frame."""

    y: np.ndarray
    var: np.ndarray
    count: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.y[:, IDX[name]]

    def frames_without(self, name: str) -> int:
        return int((self.count[:, IDX[name]] == 0).sum())


@dataclass(frozen=True)
class KinematicRows:
    """Smoothed independent coordinates of the chain at the frames to estimate:
    q, dq, ddq (n, d) and their covariance cov (n, 3d, 3d) ordered
    (q.., dq.., ddq..); closed : the chain closes at B (d = 1) or not (d = 2);
    cov_exempt : the part of cov the kinematic calibration must not shrink
    (``KinematicEstimate.cov_exempt``), or None."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    cov: np.ndarray
    closed: bool
    cov_exempt: np.ndarray | None = None

    @classmethod
    def from_estimate(cls, est, rows, *, closed: bool) -> "KinematicRows":
        ex = getattr(est, "cov_exempt", None)
        return cls(est.q[rows], est.dq[rows], est.ddq[rows], est.cov[rows], closed,
                   None if ex is None else ex[rows])

    @classmethod
    def from_state(cls, state, *, closed: bool) -> "KinematicRows":
        """From a ChainState without covariance (the per-angle smoothers)."""
        d = 1 if closed else 2
        n = state.theta.shape[0]
        return cls(state.theta[:, :d], state.dtheta[:, :d], state.ddtheta[:, :d], np.zeros((n, 3 * d, 3 * d)), closed)


def noise_from_samples(values) -> float | None:
    """Noise sd from the sample-to-sample scatter: median absolute first
    difference / sqrt 2 (robust; a smooth force changes little between 1 kHz
    samples).  None when fewer than MIN_SAMPLES_FOR_NOISE differences exist."""
    d = np.diff(np.asarray(values, float))
    d = d[np.isfinite(d)]
    if d.size < MIN_SAMPLES_FOR_NOISE:
        return None
    sd = float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))
    return sd if sd > 0 else None


def bin_forces(t_frames, samples: Sequence[ForceSamples], sd: dict[str, float]) -> MeasuredForces:
    """The frame mean of each measured quantity's valid samples within each
    frame's interval (half-way to the neighbouring frames; :func:`frame_means`),
    with variance sd^2 / count.  Missing samples are left out, never filled."""
    t_frames = np.asarray(t_frames, float)
    n = t_frames.size
    y = np.full((n, 12), np.nan); var = np.full((n, 12), np.inf); count = np.zeros((n, 12))
    for s in samples:
        j = IDX[s.name]
        m, c, _ = frame_means(t_frames, s.t, s.values)
        y[:, j] = m
        count[:, j] = c
        with np.errstate(divide="ignore"):
            var[:, j] = np.where(c > 0, sd[s.name] ** 2 / np.maximum(c, 1), np.inf)
    return MeasuredForces(y, var, count)


@dataclass(frozen=True)
class ForceProblem:
    """What every estimate of a session shares.

    body, chair : the model; seat_mode : "on", "off" or "auto" (trial.toml);
    options : EstimationOptions (body-parameter uncertainty already chosen for
    [segments] or [subject]); noise : one QuantityNoise per quantity that may
    be measured; bands : whether estimates carry 95 % bands.
    """

    body: Body
    chair: Chair
    seat_mode: str
    options: EstimationOptions
    noise: tuple[QuantityNoise, ...]
    bands: bool = True

    @classmethod
    def from_config(cls, cfg, *, bands: bool = True, options: EstimationOptions | None = None) -> "ForceProblem":
        """Build the problem of a validated trial.toml (:class:`seatforce.readers.config.TrialConfig`)."""
        opts = options or replace(EstimationOptions(), **body_uncertainty(cfg.body_from))
        noise = []
        for name in QUANTITIES:
            sd = cfg.noise.force_sd_of(name)
            noise.append(QuantityNoise(name, sd, "trial.toml" if sd is not None else "unknown"))
        return cls(cfg.body, cfg.chair, cfg.seat_contact, opts, tuple(noise), bands)

    def noise_of(self, name: str) -> QuantityNoise:
        return next(q for q in self.noise if q.name == name)

    def with_noise_from(self, samples: Sequence[ForceSamples]) -> "ForceProblem":
        """The same problem with every unknown noise level estimated from the
        samples (:func:`noise_from_samples`), or the default where too few."""
        by_name = {s.name: s for s in samples}
        out = []
        for q in self.noise:
            if q.sd is None and q.name in by_name:
                sd = noise_from_samples(by_name[q.name].values)
                q = (QuantityNoise(q.name, sd, "estimated from the data (first differences)") if sd is not None
                     else QuantityNoise(q.name, DEFAULT_FORCE_SD_N,
                                        f"default {DEFAULT_FORCE_SD_N:g} N: too few samples to estimate it"))
            out.append(q)
        return replace(self, noise=tuple(out))

    def bin(self, t_frames, samples: Sequence[ForceSamples]) -> MeasuredForces:
        """Per-frame measurements of the samples (the one binning rule)."""
        sd = {q.name: (q.sd if q.sd is not None else DEFAULT_FORCE_SD_N) for q in self.noise}
        return bin_forces(t_frames, samples, sd)

    def prior_friction(self) -> FrictionEstimate:
        c = self.chair
        return FrictionEstimate(c.mu_B, c.mu_C, c.mu_sd, c.mu_sd, "prior", "trial.toml's mu_B, mu_C and mu_sd")

    def span_problem(self, t, kin: KinematicRows, forces: MeasuredForces, seat_on, *,
                     qp: ForceQP | None = None, core: slice | None = None) -> SpanProblem:
        """The constrained estimate's problem over frames t (built once: see
        :class:`.constrained.SpanProblem`); ``core``: the frames that count
        towards a recording's friction information."""
        return SpanProblem.build(np.asarray(t, float), kin.q, kin.dq, kin.ddq, kin.cov, forces.y, forces.var,
                                 self.body, self.chair, np.asarray(seat_on, bool), closed=kin.closed,
                                 opts=self.options, bands=self.bands, qp=qp, P_exempt=kin.cov_exempt, core=core)

    def friction(self, spans) -> FrictionEstimate:
        """The friction coefficients of the given span problems (one recording)."""
        return span_friction(list(spans), self.chair, self.options)

    def estimate(self, t, kin: KinematicRows, forces: MeasuredForces, seat_on, *,
                 qp: ForceQP | None = None, friction: FrictionEstimate | None = None) -> ForceEstimate:
        """The constrained estimate (QP with bands) of frames t from their
        kinematics and measurements; seat_on (n,) bool.

        friction : coefficients to use as given (a recording's estimate, for
        its windows or live blocks); None: estimated from these frames where
        ``options.estimate_mu`` says so, else trial.toml's prior.
        """
        sp = self.span_problem(t, kin, forces, seat_on, qp=qp)
        return sp.solve(self.friction([sp]) if friction is None else friction)

    def exact(self, t, state, F_aN, seat_on) -> ForceEstimate:
        """The paper's method: G2 with the measured F_aN (read at each frame's
        time) where the seat contact is on, G1 where it is off; friction tied
        with the paper's fixed sign.  Rows that cannot be solved are NaN."""
        seat_on = np.asarray(seat_on, bool)
        n = seat_on.size
        M, rhs = equations_of_motion(state, self.body, self.chair)
        c_B, c_C = friction_ratio_paper(n, self.chair)
        x = np.full((n, 12), np.nan)
        if seat_on.any():
            x[seat_on] = solve_exact(M[seat_on], rhs[seat_on], c_B=c_B[seat_on], c_C=c_C[seat_on],
                                     F_aN=np.asarray(F_aN)[seat_on], seat_on=True).x
        if (~seat_on).any():
            off = ~seat_on
            x[off] = solve_exact(M[off], rhs[off], c_B=c_B[off], c_C=c_C[off], seat_on=False).x
        fr = FrictionEstimate(self.chair.mu_B, self.chair.mu_C, 0.0, 0.0, "prior",
                              "trial.toml's mu_B, mu_C with the paper's fixed sign")
        return ForceEstimate(np.asarray(t, float), x, None, None, None, None, None, fr)
