"""The one estimation core: :class:`Estimator`.

It holds every policy an identification applies (which smoother and how its
noise is set, the seat-contact rule, the force noise levels, the friction
coefficients, the bands) and offers them as steps that the drivers call:

- :meth:`Estimator.motion`: the smoothed kinematics of a recording at its
  output rows, with the seat contact decided (each chain model smoothed
  once, tuned once on the whole recording);
- :meth:`Estimator.with_noise_from` and :meth:`Estimator.measure`: the force
  noise levels of the recording, and its forces binned per frame;
- :meth:`Estimator.span`: the inputs of one estimate (a whole trial, a
  window of a long one, a live block);
- :meth:`Estimator.friction`: the recording's friction coefficients, from the
  profile derivatives of any number of spans (:func:`span_profile`), so a
  recording cut into windows has the coefficients of the whole;
- :meth:`Estimator.forces`: the twelve quantities of one span at those
  coefficients (the constrained QP with bands, or the paper's exact solve).

The drivers (``seatforce.offline`` for whole trials and windows, in this
process or on Dask; ``seatforce.live.core`` for the rig) only cut the data
and call these.  Nothing here reads files, prints or plots.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import TrialError
from ..model.chain import ChainState
from ..options import Kalman, Method, SeatContact, Smoother
from ..readers.measurements import ANGLE_COLUMNS, ForceSamples, Measurements
from ..report import KinematicsReport
from . import friction as fr
from . import motion
from .constrained import EstimationOptions
from .fit import check_fit, smoother_counts
from .measurements import interpolate_at
from .problem import ForceProblem, KinematicRows, MeasuredForces
from .results import ForceEstimate, FrictionEstimate
from .windows import Window, take


class EstimationError(RuntimeError):
    """The estimator could not give a trustworthy answer (not a user's input error)."""


@dataclass(frozen=True)
class RecordingMotion:
    """The smoothed motion of a recording at its output rows and its seat contact.

    t : (n,) row times (s); rows : (n,) indices into the measurements;
    motion : the smoothed chain (:class:`.motion.Motion`); seat_on : (n,) bool;
    seat_note : how the contact was decided.
    """

    t: np.ndarray
    rows: np.ndarray
    motion: motion.Motion
    seat_on: np.ndarray
    seat_note: str

    @property
    def state(self) -> ChainState:
        return self.motion.state

    @property
    def closed(self) -> bool:
        return self.motion.closed

    def kinematic_rows(self) -> KinematicRows:
        """The chain's coordinates and their covariance at the rows (zero covariance without a Kalman smoother)."""
        est = self.motion.smoothed
        if est is not None:
            return KinematicRows.from_estimate(est, self.rows, closed=self.closed)
        return KinematicRows.from_state(self.state, closed=self.closed)


@dataclass(frozen=True)
class Span:
    """The inputs of one estimate: frames t (n,), their kinematics, measured
    forces and seat contact, the chain state, the core (the frames kept, a
    slice of the span's own) and, for the exact method, F_aN read at each
    frame's time."""

    t: np.ndarray
    kin: KinematicRows
    measured: MeasuredForces
    seat_on: np.ndarray
    state: ChainState
    core: slice
    F_aN_at: np.ndarray | None = None


@dataclass(frozen=True)
class SpanResult:
    """What one span gives back, over its core: the estimate, the measured
    forces per frame, the chain state and the seat contact."""

    estimate: ForceEstimate
    measured: MeasuredForces
    state: ChainState
    seat_on: np.ndarray


@dataclass(frozen=True)
class Estimator:
    """The estimation core of one recording (module docstring).

    problem : the force side (body, chair, options, noise per quantity,
    bands); method : QP or the paper's EXACT; smoother : Kalman or a
    per-angle smoother; use_all_angles : with three measured angles and a
    per-angle smoother, use them all (the paper's case 1; False: case 2);
    config : the trial's settings (seat contact, noise, body and chair).
    """

    config: object
    problem: ForceProblem
    method: Method = Method.QP
    smoother: Smoother = Kalman()
    use_all_angles: bool = True

    @classmethod
    def for_config(cls, cfg, *, method: Method = Method.QP, smoother: Smoother = Kalman(), bands: bool = True,
                   options: EstimationOptions | None = None, use_all_angles: bool = True) -> "Estimator":
        """The estimator of a validated trial configuration (:class:`seatforce.readers.config.TrialConfig`)."""
        problem = ForceProblem.from_config(cfg, bands=bands and method is Method.QP, options=options)
        return cls(cfg, problem, method, smoother, use_all_angles)

    @property
    def seat_mode(self) -> SeatContact:
        return SeatContact(self.config.seat_contact)

    # ------------------------------------------------------------ kinematics

    def motion(self, meas: Measurements, rows, *, kin_noise=None) -> RecordingMotion:
        """The recording's smoothed motion at the output rows (indices into meas.t)
        and the seat contact: from trial.toml, or ("auto") where the thigh,
        smoothed without the seat constraint, clears the seat edge; the open
        chain's smoothing is then the motion itself when the contact is lost
        somewhere.  ``kin_noise`` fixes the Kalman smoother's noise levels."""
        cfg = self.config
        rows = np.asarray(rows)
        closed, seat_on, note, mot = self._contact(meas, rows, kin_noise)
        if not closed and not (meas.available[0] and meas.available[1]):
            raise TrialError(cfg.path, "seat contact off needs theta1 and theta2 (or markers): the angles file "
                             "has only " + ",".join(c for c, a in zip(ANGLE_COLUMNS, meas.available) if a))
        if mot is None or mot.closed != closed:
            mot = self._smooth(meas, rows, closed=closed, kin_noise=kin_noise)
        t = meas.t[rows]
        motion.check_closure(mot.state, cfg, t, seat_on)
        # kinematics that do not fit the declared body and chair are refused before any force is estimated
        check_fit(meas.t, cfg.body, cfg.chair, markers=meas.markers, angles=meas.angles, seat_on=closed,
                  lab=_lab_hint(cfg.lab), where=str(cfg.path), **smoother_counts(mot.smoothed))
        return RecordingMotion(t, rows, mot, seat_on, note)

    def _smooth(self, meas: Measurements, rows, *, closed: bool, kin_noise=None) -> motion.Motion:
        cfg = self.config
        where = str(getattr(cfg, "path", "trial"))
        if isinstance(self.smoother, Kalman):
            return motion.smooth_kalman(cfg, meas, rows, closed=closed, kin_noise=kin_noise, where=where,
                                        order=self.smoother.order)
        # the QP needs the chain's coordinates: a per-angle smoother drives it from one angle
        use_all = self.use_all_angles and self.method is Method.EXACT
        return motion.smooth_per_angle(cfg, meas, rows, self.smoother, closed=closed, use_all=use_all, where=where)

    def _contact(self, meas: Measurements, rows, kin_noise):
        """(closed, seat_on (n,), note, the open chain's motion or None)."""
        n = rows.size
        fixed = motion.mode_rows(self.seat_mode, n)
        if fixed is not None:
            return (*fixed, None)
        if not (meas.available[0] and meas.available[1]):
            return True, np.ones(n, bool), ("seat contact auto: one measured angle cannot show lift-off; "
                                            "taken as on"), None
        if not isinstance(self.smoother, Kalman):
            on, note = motion.median_clearance(self.config, meas, rows)
            return on, np.full(n, on), note, None
        mot = self._smooth(meas, rows, closed=False, kin_noise=kin_noise)
        lifted = motion.seat_lifted(self.config, mot.smoothed, rows)
        closed, note = motion.lift_note(lifted, float(np.max(mot.state.gap_B)))
        return closed, ~lifted if not closed else np.ones(n, bool), note, mot

    def seat_on_rows(self, est, rows) -> np.ndarray:
        """Seat contact per row of a window smoothed with the chain closed as
        trial.toml says (live): "on"/"off" as given, "auto" from the open
        chain's smoothing ``est``."""
        fixed = motion.mode_rows(self.seat_mode, len(rows))
        return fixed[1] if fixed is not None else ~motion.seat_lifted(self.config, est, rows)

    def window_motion(self, t, y, *, q_c=None, init=None, iterations: int = 3, reweight: int = 2):
        """The live smoother over one short window of marker samples y (n, 6):
        started from ``init`` (the previous window's trajectory), its process
        density tuned by maximum likelihood when ``q_c`` is None (the first
        full window), else kept; the chain closed as trial.toml's seat contact
        says ("auto" smooths the open chain: :meth:`seat_on_rows` decides)."""
        from ..kinematics.kalman import smooth_chain
        from ..kinematics.measurement import MarkerMeasurement
        cfg = self.config
        model = MarkerMeasurement(cfg.body, cfg.chair, seat_on=self.seat_mode == SeatContact.ON)
        tune = q_c is None
        return smooth_chain(t, y, model, meas_sd=cfg.noise.marker_sd, q_c=None if tune else q_c, tune=tune,
                            max_iter=iterations, init=init, covariance="batch", tune_tol=0.05, smoothest=False,
                            reweight_iterations=reweight)

    # ------------------------------------------------------------ forces

    def with_noise_from(self, samples) -> "Estimator":
        """The same estimator with every force noise level trial.toml leaves
        open estimated from the recording's samples (once per recording)."""
        return replace(self, problem=self.problem.with_noise_from(samples))

    def measure(self, t, samples) -> MeasuredForces:
        """The samples of every measured quantity binned per frame (the one binning rule)."""
        return self.problem.bin(t, samples)

    def span(self, mot: RecordingMotion, measured: MeasuredForces, window: Window | None = None,
             F_aN: ForceSamples | None = None) -> Span:
        """The inputs of one estimate over ``window`` of the recording's rows (None: all)."""
        sl = slice(None) if window is None else slice(window.start, window.stop)
        core = slice(None) if window is None else window.core
        t = mot.t[sl]
        Fi = None
        if self.method is Method.EXACT:
            # the paper reads the plate at each frame's time (linear interpolation, gaps not bridged)
            Fi = interpolate_at(t, F_aN.t, F_aN.values) if F_aN is not None else np.full(t.size, np.nan)
        kin = take(mot.kinematic_rows(), sl)
        return Span(t, kin, MeasuredForces(measured.y[sl], measured.var[sl], measured.count[sl]),
                    mot.seat_on[sl], take(mot.state, sl), core, Fi)

    def span_problem(self, span: Span, *, qp=None):
        """The constrained estimate's problem of a span (:class:`.constrained.SpanProblem`)."""
        return self.problem.span_problem(span.t, span.kin, span.measured, span.seat_on, qp=qp, core=span.core)

    def friction(self, evaluate, *, measured, seat_any: bool) -> FrictionEstimate:
        """The recording's friction coefficients: the prior, or their posterior
        from ``evaluate`` (profile derivatives summed over the recording's
        spans, :func:`span_profile`); the exact method ties them with the
        paper's fixed sign."""
        if self.method is Method.EXACT:
            c = self.problem.chair
            return FrictionEstimate(c.mu_B, c.mu_C, 0.0, 0.0, "prior",
                                    "trial.toml's mu_B, mu_C with the paper's fixed sign")
        return fr.estimate_friction(evaluate, self.problem.chair, self.problem.options, measured=measured,
                                    seat_any=seat_any)

    def forces(self, span: Span, friction: FrictionEstimate, *, problem=None, strict: bool = True) -> SpanResult:
        """The twelve quantities of a span at the recording's friction, over its core
        (``problem``: the span's SpanProblem when already built; ``strict``: a
        failed QP raises EstimationError, else its result is returned with its status)."""
        if self.method is Method.EXACT:
            est = self.problem.exact(span.t, span.state, span.F_aN_at, span.seat_on)
            measured = span.measured
            y = measured.y.copy(); y[:, 0] = span.F_aN_at
            cnt = measured.count.copy(); cnt[:, 0] = np.isfinite(span.F_aN_at)
            measured = MeasuredForces(y, measured.var, cnt)
        else:
            try:
                est = (problem or self.span_problem(span)).solve(friction)
            except np.linalg.LinAlgError as exc:   # a Hessian no data of this model can give: not a user's typo
                raise EstimationError(f"the constrained estimate failed: {exc} (the kinematics and forces do not "
                                      "make a well-posed problem for this body and chair)") from None
            if strict and not est.solver.usable:
                raise EstimationError(f"the constrained estimate failed: the QP solver ended "
                                      f"{est.solver.status.value} ({est.solver.iterations} iterations)")
            measured = span.measured
        c = span.core
        return SpanResult(core_of(est, c), MeasuredForces(measured.y[c], measured.var[c], measured.count[c]),
                          take(span.state, c), span.seat_on[c])


def _lab_hint(lab) -> bool | str:
    """What the fit test's hint names: the origin marker's label, True for [lab] origin_m, False without [lab]."""
    if lab is None:
        return False
    return lab.origin if isinstance(lab.origin, str) else True


@dataclass(frozen=True)
class ProfileQuery:
    """Where the friction search asks for the profile derivatives: coefficients
    mu (2,), their current sd (2,), the parametrisation P (2, p), and the rest
    of :meth:`.constrained.SpanProblem.profile`'s keywords (bounds, Schur term,
    persistence, evidence)."""

    mu: np.ndarray
    sd: np.ndarray
    P: np.ndarray
    keywords: dict


def span_profile(span: Span, estimator: Estimator, query: ProfileQuery):
    """One span's profile derivatives (a task: the span's problem built where it runs)."""
    return estimator.span_problem(span).profile(query.mu, query.sd, query.P, **query.keywords)


def span_forces(span: Span, estimator: Estimator, friction: FrictionEstimate) -> SpanResult:
    """One span's forces (a task)."""
    return estimator.forces(span, friction)


def core_of(e: ForceEstimate, core: slice) -> ForceEstimate:
    """An estimate's rows ``core``."""
    from .results import ContactDiagnostics
    contacts = None if e.contacts is None else ContactDiagnostics(e.contacts.slip_B[core], e.contacts.slip_C[core],
                                                                  e.contacts.active[core])
    return replace(e, t=e.t[core], x=e.x[core], lo=take(e.lo, core), hi=take(e.hi, core), sd=take(e.sd, core),
                   contacts=contacts, contributions=take(e.contributions, core))


__all__ = ["Estimator", "EstimationError", "ProfileQuery", "RecordingMotion", "Span", "SpanResult", "span_profile", "span_forces",
           "KinematicsReport"]
