"""The estimator's kinematic stage: measured angles or markers to the chain's
smoothed motion at the output rows, the seat contact, and the checks that
the motion fits the chair (``docs/kinematics.md``).

Pure functions of measurements and settings (no files, no printing); the
policy choices (which smoother, which measurement model, which noise) are
the :class:`~seatforce.estimation.estimator.Estimator`'s, which calls these.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TrialError
from ..kinematics.assemble import CASE2_PREFERENCE, chain_from_angles
from ..kinematics.kalman import KinematicEstimate, smooth_chain
from ..kinematics.measurement import AngleMeasurement, MarkerMeasurement
from ..kinematics.poly import poly_derivatives
from ..model.chain import HEAD_TOP_FACTOR, ChainState, chain_state, closure_gaps
from ..options import Butterworth, Kalman, Poly4, SeatContact, Smoother, Spline
from ..readers.measurements import ANGLE_COLUMNS, Measurements
from ..report import ChannelNoise, KinematicsReport

CLOSURE_TOLERANCE = 0.02
"""How far (fraction of the segment's length) the seat edge B or the seat-back
edge C may lie beyond the thigh or torso before a trial is refused: the
smoothers keep their postures physical, so only data that no physical posture
comes near (e.g. three measured angles of another chair) get that far."""


@dataclass(frozen=True)
class Motion:
    """The smoothed motion of a recording at its output rows.

    state : ChainState at the rows; smoothed : the Kalman smoother's estimate
    over every kinematic sample (None for the per-angle smoothers); closed :
    the chain closes at B; notes : warnings of the kinematic stage; report :
    what the smoother chose and counted.
    """

    state: ChainState
    smoothed: KinematicEstimate | None
    closed: bool
    notes: tuple[str, ...]
    report: KinematicsReport


def per_angle_fit(smoother: Smoother):
    """fit(t, y, t_out) -> (value, rate, acceleration) of a per-angle smoother."""
    if isinstance(smoother, Poly4):
        return poly_derivatives
    from ..kinematics.baselines import butterworth_derivatives, spline_derivatives
    if isinstance(smoother, Spline):
        return lambda tt, yy, _: spline_derivatives(tt, yy, lam=smoother.lam)
    if isinstance(smoother, Butterworth):
        return lambda tt, yy, _: butterworth_derivatives(tt, yy, cutoff_hz=smoother.cutoff_hz, order=smoother.order)
    raise ValueError(f"not a per-angle smoother: {smoother!r}")


def smooth_per_angle(cfg, meas: Measurements, rows, smoother: Smoother, *, closed: bool, use_all: bool,
                     where: str) -> Motion:
    """Each measured angle smoothed on its own over the output rows (the
    paper's poly4, or a comparison), then the chain assembled from them."""
    t = meas.t[rows]
    fit = per_angle_fit(smoother)
    sm = np.full((rows.size, 3, 3), np.nan)   # [row, angle, derivative order]
    missing = 0
    for k in range(3):
        if meas.available[k]:
            y = meas.angles[rows, k]
            missing += int(np.isnan(y).sum())
            try:
                sm[:, k, 0], sm[:, k, 1], sm[:, k, 2] = fit(t, y, t)
            except ValueError as exc:
                raise TrialError(f"{where}: {ANGLE_COLUMNS[k]}", str(exc)) from None
    state = chain_from_angles(sm[:, :, 0], sm[:, :, 1], sm[:, :, 2], meas.available, cfg.body, cfg.chair,
                              seat_on=closed, use_all=use_all)
    notes = []
    if closed and not (use_all and all(meas.available)):
        # one angle drove the chain: say where it lay beyond every closed posture
        j = next(k for k in CASE2_PREFERENCE if meas.available[k])
        off = np.abs(state.theta[:, j] - sm[:, j, 0])
        if (off > np.radians(0.05)).any():
            i = np.flatnonzero(off > np.radians(0.05))
            notes.append(f"{i.size} frames (t = {t[i[0]]:.4g} .. {t[i[-1]]:.4g} s): the smoothed "
                         f"{ANGLE_COLUMNS[j]} lies up to {np.degrees(off.max()):.2f} deg beyond every physical "
                         "posture (B on the thigh, C on the torso); the nearest is used")
    report = KinematicsReport(smoother=smoother.name, source=meas.source, missing=missing,
                              video_frames_missing=meas.video_frames_missing)
    return Motion(state, None, closed, tuple(notes), report)


def chain_model(cfg, meas: Measurements, *, closed: bool):
    """The Kalman smoother's measurement model and data: (model, y (n, m), noise sd or None, unit, scale)."""
    if meas.markers is not None:
        return (MarkerMeasurement(cfg.body, cfg.chair, seat_on=closed), meas.marker_array, cfg.noise.marker_sd,
                "mm", 1e3)
    cols = tuple(k for k in range(3) if meas.available[k])
    return (AngleMeasurement(cfg.body, cfg.chair, columns=cols, seat_on=closed), meas.angles[:, cols],
            cfg.noise.angle_sd, "deg", float(np.degrees(1.0)))


def smooth_kalman(cfg, meas: Measurements, rows, *, closed: bool, kin_noise=None, where: str,
                  order: int = 3) -> Motion:
    """The Kalman smoother through the chain over every kinematic sample
    (before time zero too); ``kin_noise`` = (process density (d,), measurement
    sd) fixes its noise instead of tuning it."""
    model, y, sd, unit, scale = chain_model(cfg, meas, closed=closed)
    try:
        if kin_noise is None:
            est = smooth_chain(meas.t, y, model, meas_sd=sd, order=order, fixed_label="trial.toml")
        else:
            est = smooth_chain(meas.t, y, model, q_c=kin_noise[0], meas_sd=kin_noise[1], order=order,
                               fixed_label="the recording's estimate")
    except ValueError as exc:
        raise TrialError(where, f"cannot smooth the kinematics: {exc}") from None
    state = chain_state(est.q[rows], est.dq[rows], est.ddq[rows], cfg.body, cfg.chair, seat_on=closed)
    channels = tuple(ChannelNoise(c, float(v) * scale, unit, str(s))
                     for c, v, s in zip(est.channels, est.meas_sd, est.meas_sd_source))
    report = KinematicsReport(
        smoother="kalman", source=meas.source, channels=channels, missing=int(est.missing[rows].any(1).sum()),
        bridged=est.bridged, rejected=int(est.rejected[rows].sum()), video_frames_missing=meas.video_frames_missing,
        process_density=tuple(float(v) for v in est.q_c), order=est.order)
    return Motion(state, est, closed, (), report)


GAP_CONTACT_SD_M = 0.0005
"""Scatter (1 sigma, m) of the thigh's clearance above B while it rests there:
the edge's penetration into the thigh and the geometry's error (the MuJoCo
bench: 0.2-0.65 mm penetration; docs/estimation.md, "Seat contact")."""

HOVER_SCALE_M = 0.01
"""Mean clearance (m) of a thigh off the seat: the prior of the lifted
thigh's gap is exponential with this mean (hovering just above B is likely)."""


def seat_gap(cfg, est: KinematicEstimate, rows) -> tuple[np.ndarray, np.ndarray]:
    """The thigh's clearance above the seat edge B at the rows, (gap (n,), sd (n,)) in m,
    from the open chain's smoothing ``est`` (sd from its covariance, to first order)."""
    from ..kinematics.derived import state_jacobian
    q, dq, ddq = est.q[rows], est.dq[rows], est.ddq[rows]
    gap = chain_state(q, dq, ddq, cfg.body, cfg.chair, seat_on=False).gap_B
    J = state_jacobian(q, dq, ddq, cfg.body, cfg.chair, seat_on=False, fn=lambda st: st.gap_B[:, None])
    return gap, np.sqrt(np.einsum("nij,njk,nik->n", J, est.cov[rows], J))


def lift_probability(gap, sd, *, contact_sd: float = GAP_CONTACT_SD_M, hover: float = HOVER_SCALE_M,
                     prior: float = 0.5) -> np.ndarray:
    """P(the thigh is off the seat | smoothed clearance gap ~ N(g, sd^2)), (n,).

    On the seat the true clearance is 0 with scatter ``contact_sd``: the
    smoothed gap is N(0, sd^2 + contact_sd^2).  Off it, the clearance is
    exponential with mean ``hover``: the smoothed gap's density is
    exp(-gap/h + sd^2/(2 h^2)) Phi(gap/sd - sd/h) / h.  ``prior``: the
    probability of being off before the data.  All lengths in m."""
    from scipy.special import log_ndtr
    gap = np.asarray(gap, float)
    sd = np.maximum(np.asarray(sd, float), 1e-6)
    v_on = sd**2 + contact_sd**2
    log_on = np.log(1.0 - prior) - 0.5 * gap**2 / v_on - 0.5 * np.log(2.0 * np.pi * v_on)
    log_off = (np.log(prior) - np.log(hover) - gap / hover + 0.5 * (sd / hover) ** 2
               + log_ndtr(gap / sd - sd / hover))
    return 1.0 / (1.0 + np.exp(np.clip(log_on - log_off, -700.0, 700.0)))


def seat_lifted(cfg, est: KinematicEstimate, rows) -> np.ndarray:
    """The "auto" seat-contact rule, (n,) bool: where the thigh, smoothed
    without the seat constraint (``est`` of the open chain), is more likely
    off the seat edge B than on it, given its clearance and that clearance's
    uncertainty (:func:`lift_probability`)."""
    gap, sd = seat_gap(cfg, est, rows)
    return lift_probability(gap, sd) > 0.5


def median_clearance(cfg, meas: Measurements, rows) -> tuple[bool, str]:
    """Seat contact "auto" for the per-angle smoothers: from the median
    clearance of the thigh above B in the measured angles."""
    gap, _, _, _ = closure_gaps(meas.angles[rows], cfg.body, cfg.chair)
    med = float(np.nanmedian(gap))
    on = med < 0.01
    return on, f"seat contact auto: median thigh clearance above B {med * 1000:.1f} mm -> {'on' if on else 'off'}"


def lift_note(lifted: np.ndarray, gap_max: float) -> tuple[bool, str]:
    """(closed, note) of the "auto" rule's outcome over the rows."""
    n = lifted.size
    if not lifted.any():
        return True, "seat contact auto: the thigh never clears the seat edge -> on"
    if lifted.all():
        return False, "seat contact auto: the thigh clears the seat edge throughout -> off"
    return False, (f"seat contact auto: off in {int(lifted.sum())} of {n} frames "
                   f"(thigh clear of the seat edge by up to {1000 * gap_max:.0f} mm)")


def mode_rows(mode: SeatContact, n: int) -> tuple[bool, np.ndarray, str] | None:
    """Seat contact fixed by trial.toml ("on", "off"): (closed, seat_on (n,), note); None for "auto"."""
    if mode == SeatContact.ON:
        return True, np.ones(n, bool), "seat contact on (trial.toml)"
    if mode == SeatContact.OFF:
        return False, np.zeros(n, bool), "seat contact off (trial.toml)"
    return None


def check_closure(state: ChainState, cfg, t, seat_on) -> None:
    """Refuse postures the chair cannot hold: B beyond the thigh or C beyond the torso
    by more than CLOSURE_TOLERANCE of the segment (TrialError, one line)."""
    L2, L3 = cfg.body.L[1], cfg.body.L[2]
    where = f"{cfg.path}: geometry"
    bad = ~np.isfinite(state.theta).all(1)
    if bad.any():
        i = np.flatnonzero(bad)
        raise TrialError(where, f"the chain cannot close at {i.size} frames (t = {t[i[0]]:.4g} .. {t[i[-1]]:.4g} s): "
                         "no posture of the segments and chair fits the measured angle")
    checks = (("the seat edge B", "thigh", state.s_B, L2, L2, seat_on),
              ("the seat-back edge C", "torso", state.s_C, HEAD_TOP_FACTOR * L3, L3, np.ones_like(seat_on)))
    for edge, seg, s, top, length, on in checks:
        beyond = np.where(on, np.maximum(-s, s - top), -np.inf)
        out = beyond > CLOSURE_TOLERANCE * length
        if out.any():
            i = np.flatnonzero(out)
            k = i[np.argmax(beyond[i])]
            raise TrialError(where, f"the chain cannot close at {i.size} frames (t = {t[i[0]]:.4g} .. "
                             f"{t[i[-1]]:.4g} s): {edge} lies up to {beyond[k] * 1000:.0f} mm beyond the {seg} "
                             f"(at t = {t[k]:.4g} s it is {s[k]:.3f} m along it from its lower joint, "
                             f"outside 0..{top:.3f} m)")


__all__ = ["Motion", "Kalman", "smooth_kalman", "smooth_per_angle", "seat_gap", "lift_probability", "seat_lifted",
           "median_clearance",
           "lift_note", "mode_rows", "check_closure", "chain_model"]
