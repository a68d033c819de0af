"""Identify a trial: measurements -> kinematics -> forces.

Ties the rooms together (io, kinematics, model, estimation) but neither prints
nor plots: what the command line reports comes back in ``report``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .io.errors import TrialError
from .estimation.qp import BOUND_NAMES


class EstimationError(RuntimeError):
    """The estimator could not give a trustworthy answer (not a user's input error)."""
from .io.trial import ANGLE_COLUMNS, Trial
from .kinematics.assemble import CASE2_PREFERENCE, chain_from_angles
from .kinematics.derived import chain_with_covariance
from .kinematics.kalman import smooth_chain
from .kinematics.measurement import AngleMeasurement, MarkerMeasurement
from .kinematics.measure import angles_from_markers
from .kinematics.poly import poly_derivatives
from .estimation.exact import solve_exact
from .estimation.measurements import frame_means, interpolate_at
from .model.chain import HEAD_TOP_FACTOR, ChainState
from .model.dynamics import equations_of_motion, friction_ratio_paper

METHODS = ("qp", "exact")
SMOOTHERS = ("kalman", "poly4")


@dataclass(frozen=True)
class Measurements:
    """Raw measurements of a trial on a common clock (time zero = force start).

    t : (n,) kinematic sample times (s); angles : (n, 3) measured angles (rad),
    NaN = missing; available : which angle columns exist; t_force, force :
    footrest samples (s, N), NaN = missing, or None.
    """

    t: np.ndarray
    angles: np.ndarray
    available: tuple[bool, bool, bool]
    source: str
    t_force: np.ndarray | None
    force: np.ndarray | None
    markers: dict[str, np.ndarray] | None = None
    plate: object | None = None         # ForcePlateSamples when decoded from a CAN log


@dataclass(frozen=True)
class Identification:
    """Result of identifying a trial.

    time : (n,) output rows; x : (n, 12) the twelve quantities (seatforce.QUANTITIES);
    lo, hi : (n, 12) central 95 % bands, or None; state : ChainState of the
    smoothed kinematics; F_aN_measured : (n,) frame means of the footrest force
    (NaN where none); seat_on : (n,) bool; report : facts for the user.
    """

    time: np.ndarray
    x: np.ndarray
    lo: np.ndarray | None
    hi: np.ndarray | None
    state: ChainState
    F_aN_measured: np.ndarray
    seat_on: np.ndarray
    method: str
    smoother: str
    report: dict = field(default_factory=dict)


def measurements(trial: Trial) -> Measurements:
    """Gather kinematics and force of a trial (angles.csv, else markers.csv, else video)."""
    cfg = trial.config
    markers = None
    if trial.angles is not None:
        tab = trial.angles
        t = tab.time
        ang = np.full((len(tab), 3), np.nan)
        avail = []
        for k, c in enumerate(ANGLE_COLUMNS):
            avail.append(tab.has(c))
            if tab.has(c):
                ang[:, k] = tab.columns[c]
        source = "angles"
    elif trial.markers is not None:
        tab = trial.markers
        t = tab.time
        pts = {nm: np.stack([tab.columns[f"{nm}_x"], tab.columns[f"{nm}_y"]], 1)
               for nm in ("knee", "hip", "shoulder")}
        ang = angles_from_markers(pts["knee"], pts["hip"], pts["shoulder"], cfg.chair)
        avail = [True, True, True]
        source = "markers"
        markers = pts
    else:
        from .io.video import markers_columns, track_video
        res, fps, _ = track_video(trial.video, cfg)
        cols = markers_columns(res, fps)
        t = cols["time"]
        pts = {nm: np.stack([cols[f"{nm}_x"], cols[f"{nm}_y"]], 1) for nm in ("knee", "hip", "shoulder")}
        ang = angles_from_markers(pts["knee"], pts["hip"], pts["shoulder"], cfg.chair)
        avail = [True, True, True]
        source = "video"
        markers = pts
    plate = None
    if trial.footrest is not None:
        tf, f = trial.footrest.time, trial.footrest.columns["F_aN"]
    elif trial.forceplate_log is not None:
        from .io.forceplate import decode_forceplate
        if cfg.forceplate is None:
            raise TrialError(cfg.path, "missing section [forceplate] (needed to decode forceplate.log)")
        plate = decode_forceplate(trial.forceplate_log, cfg.forceplate, trial_dir=trial.directory)
        tf, f = plate.t, plate.F_aN
    else:
        tf = f = None
    return Measurements(t, ang, tuple(avail), source, tf, f, markers, plate)


def output_rows(meas: Measurements) -> np.ndarray:
    """Rows of forces.csv: kinematic samples from time zero to the end of the force recording."""
    keep = meas.t >= 0
    if meas.t_force is not None:
        keep &= meas.t <= meas.t_force[-1] + 1e-9
    return np.flatnonzero(keep)


CLOSURE_TOLERANCE = 0.02
"""How far (fraction of the segment's length) the seat edge B or the seat-back
edge C may lie beyond the thigh or torso before a trial is refused: the
smoothers keep their postures physical, so only data that no physical posture
comes near (e.g. three measured angles of another chair) get that far."""


def _check_closure(state: ChainState, trial: Trial, t, seat_on) -> None:
    L2, L3 = trial.config.body.L[1], trial.config.body.L[2]
    where = f"{trial.config.path}: geometry"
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


def seat_contact(trial: Trial, meas: Measurements, rows) -> tuple[bool, str]:
    """Seat contact for the exact method: from trial.toml, or decided from the
    data ("auto") by the thigh's clearance above the seat edge."""
    mode = trial.config.seat_contact
    if mode != "auto":
        return mode == "on", f"seat contact {mode} (trial.toml)"
    if not all(meas.available):
        return True, "seat contact auto: one measured angle cannot show lift-off; taken as on"
    from .model.chain import closure_gaps
    gap, _, _, _ = closure_gaps(meas.angles[rows], trial.config.body, trial.config.chair)
    med = float(np.nanmedian(gap))
    on = med < 0.01
    return on, f"seat contact auto: median thigh clearance above B {med * 1000:.1f} mm -> {'on' if on else 'off'}"


def smooth_kinematics(trial: Trial, meas: Measurements, rows, *, smoother: str, seat_on: bool,
                      use_all_angles: bool = True):
    """Smoothed kinematics of the chain at the output rows.

    Returns
    -------
    state : ChainState at the rows; cov : (n, 9, 9) covariance of
    (theta, dtheta, ddtheta) or None (poly4 gives none); notes : warnings;
    report : what the smoother chose and counted.
    """
    cfg = trial.config
    t = meas.t[rows]
    notes = []
    if smoother != "kalman":
        # per-angle smoothers: the paper's poly4, or (API only) the usual alternatives
        if smoother == "poly4":
            fit = poly_derivatives
        else:   # the baselines pull in scipy.signal: imported only when asked for
            from .kinematics.baselines import butterworth_derivatives, spline_derivatives
            if smoother == "spline":
                fit = lambda tt, yy, _: spline_derivatives(tt, yy)  # noqa: E731
            else:
                fc = float(smoother.split(":", 1)[1])
                fit = lambda tt, yy, _: butterworth_derivatives(tt, yy, cutoff_hz=fc)  # noqa: E731
        sm = np.full((rows.size, 3, 3), np.nan)   # [row, angle, derivative order]
        missing = 0
        for k in range(3):
            if meas.available[k]:
                y = meas.angles[rows, k]
                missing += int(np.isnan(y).sum())
                try:
                    sm[:, k, 0], sm[:, k, 1], sm[:, k, 2] = fit(t, y, t)
                except ValueError as exc:
                    raise TrialError(f"{trial.directory}: {ANGLE_COLUMNS[k]}", str(exc)) from None
        state = chain_from_angles(sm[:, :, 0], sm[:, :, 1], sm[:, :, 2], meas.available,
                                  cfg.body, cfg.chair, seat_on=seat_on, use_all=use_all_angles)
        if seat_on and not (use_all_angles and all(meas.available)):
            # one angle drove the chain: say where it lay beyond every closed posture
            j = next(k for k in CASE2_PREFERENCE if meas.available[k])
            off = np.abs(state.theta[:, j] - sm[:, j, 0])
            if (off > np.radians(0.05)).any():
                i = np.flatnonzero(off > np.radians(0.05))
                notes.append(f"{i.size} frames (t = {t[i[0]]:.4g} .. {t[i[-1]]:.4g} s): the smoothed "
                             f"{ANGLE_COLUMNS[j]} lies up to {np.degrees(off.max()):.2f} deg beyond every physical "
                             "posture (B on the thigh, C on the torso); the nearest is used")
        return state, None, notes, {"smoother": smoother, "missing": missing}, None
    # Kalman smoother on every kinematic sample (before time zero too), through the chain
    if meas.source in ("markers", "video"):
        model = MarkerMeasurement(cfg.body, cfg.chair, seat_on=seat_on)
        y = np.concatenate([meas.markers[nm] for nm in ("knee", "hip", "shoulder")], 1)
        sd = cfg.noise.marker_sd
        unit, scale = "mm", 1e3
    else:
        cols = tuple(k for k in range(3) if meas.available[k])
        model = AngleMeasurement(cfg.body, cfg.chair, columns=cols, seat_on=seat_on)
        y = meas.angles[:, cols]
        sd = cfg.noise.angle_sd
        unit, scale = "deg", np.degrees(1.0)
    try:
        est = smooth_chain(meas.t, y, model, meas_sd=sd, fixed_label="trial.toml")
    except ValueError as exc:
        raise TrialError(trial.directory, f"cannot smooth the kinematics: {exc}") from None
    state, cov = chain_with_covariance(est, rows, cfg.body, cfg.chair, seat_on=seat_on)
    missing = int(est.missing[rows].any(1).sum())
    rejected = int(est.rejected[rows].sum())
    sources = sorted(set(est.meas_sd_source))
    report = {"smoother": "kalman", "missing": missing, "rejected_glitches": rejected,
              "bridged_samples": est.bridged,
              "q_c": [float(v) for v in est.q_c], "meas_sd": float(np.median(est.meas_sd)) * scale,
              "meas_sd_unit": unit, "meas_sd_from": "; ".join(sources),
              "meas_sd_channels": {c: float(v) * scale for c, v in zip(est.channels, est.meas_sd)},
              "meas_sd_sources": dict(zip(est.channels, est.meas_sd_source)),
              "order": est.order, "measured": model.names}
    return state, cov, notes, report, est


def force_noise_sd(trial: Trial, meas: Measurements) -> tuple[float | None, str]:
    """Footrest noise (1 sigma, N): from trial.toml, else from the data's
    sample-to-sample scatter (median absolute first difference / sqrt 2)."""
    if trial.config.noise.force_sd is not None:
        return trial.config.noise.force_sd, "trial.toml"
    if meas.force is None:
        return None, ""
    d = np.diff(meas.force)
    d = d[np.isfinite(d)]
    if d.size < 10:
        return None, ""
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0)), "estimated from the data"


def decide_contact(trial: Trial, meas: Measurements, rows, *, smoother: str):
    """Seat contact per output row, and whether the kinematics close the chain at B.

    "auto": with at least theta1 and theta2 (or markers), the thigh's motion is
    smoothed without the seat constraint and the contact is taken as lost
    where the thigh clears the seat edge B by more than max(3 mm, 3 sigma).
    Returns (closed, seat_on (n,), note).
    """
    n = rows.size
    mode = trial.config.seat_contact
    if mode == "on":
        return True, np.ones(n, bool), "seat contact on (trial.toml)"
    if mode == "off":
        return False, np.zeros(n, bool), "seat contact off (trial.toml)"
    if not (meas.available[0] and meas.available[1]):
        return True, np.ones(n, bool), "seat contact auto: one measured angle cannot show lift-off; taken as on"
    if smoother != "kalman":
        on, note = seat_contact(trial, meas, rows)
        return on, np.full(n, on), note
    state, cov, _, _, est = smooth_kinematics(trial, meas, rows, smoother="kalman", seat_on=False)
    cfg = trial.config
    from .kinematics.derived import state_jacobian
    J = state_jacobian(est.q[rows], est.dq[rows], est.ddq[rows], cfg.body, cfg.chair, seat_on=False,
                       fn=lambda st: st.gap_B[:, None])
    gap_sd = np.sqrt(np.einsum("nij,njk,nik->n", J, est.cov[rows], J))
    lifted = state.gap_B > np.maximum(0.003, 3 * gap_sd)
    if not lifted.any():
        return True, np.ones(n, bool), "seat contact auto: the thigh never clears the seat edge -> on"
    if lifted.all():
        return False, np.zeros(n, bool), "seat contact auto: the thigh clears the seat edge throughout -> off"
    return False, ~lifted, (f"seat contact auto: off in {int(lifted.sum())} of {n} frames "
                            f"(thigh clear of the seat edge by up to {1000 * state.gap_B.max():.0f} mm)")


def identify(trial: Trial, *, method: str = "qp", smoother: str = "kalman", bands: bool = True,
             use_all_angles: bool = True, options=None) -> Identification:
    """Identify the forces of a trial.

    Parameters
    ----------
    method : "qp" (constrained estimate with bands) or "exact" (the paper's
        G1/G2 solve, friction tied with the paper's fixed sign).
    smoother : "kalman", "poly4" (the paper's polynomial fits); for comparisons
        also "butter:<cut-off Hz>" (Butterworth and finite differences) and
        "spline" (smoothing spline, GCV).
    use_all_angles : with three measured angles and a per-angle smoother, use
        them all (the paper's case 1); False drives the closed chain from one
        (case 2).
    options : EstimationOptions for the QP.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}")
    if smoother not in SMOOTHERS and smoother != "spline" and not smoother.startswith("butter:"):
        raise ValueError(f"unknown smoother {smoother!r}")
    cfg = trial.config
    meas = measurements(trial)
    rows = output_rows(meas)
    if rows.size < 6:
        raise TrialError(trial.directory, f"only {rows.size} kinematic samples between time zero and "
                         "the end of the force recording")
    t = meas.t[rows]
    closed, seat_mask, seat_note = decide_contact(trial, meas, rows, smoother=smoother)
    if not closed and not (meas.available[0] and meas.available[1]):
        raise TrialError(cfg.path, "seat contact off needs theta1 and theta2 (or markers): "
                         "the angles file has only " + ",".join(
                             c for c, a in zip(ANGLE_COLUMNS, meas.available) if a))
    if method == "qp" and smoother != "kalman":
        use_all_angles = False      # the QP needs the chain's coordinates: drive it from one angle
    state, kin_cov, notes, kin_report, est = smooth_kinematics(
        trial, meas, rows, smoother=smoother, seat_on=closed, use_all_angles=use_all_angles)
    _check_closure(state, trial, t, seat_mask)

    if meas.force is not None:
        F_meas, count, _ = frame_means(t, meas.t_force, meas.force)
        lost_force = int(np.isnan(meas.force).sum())
    else:
        F_meas, count, lost_force = np.full(rows.size, np.nan), np.zeros(rows.size), 0
    if seat_mask.any() and meas.force is None:
        raise TrialError(trial.directory, "with the seat contact on, the footrest force (footrest.csv "
                         "or forceplate.log) is needed to make the problem determinate")
    report = {
        "trial": cfg.name, "frames": int(rows.size), "source": meas.source, "seat": seat_note,
        "missing_angle_samples": kin_report["missing"], "kinematics": kin_report,
        "force_samples": 0 if meas.force is None else int(meas.force.size),
        "missing_force_samples": lost_force,
        "frames_without_force": int((count == 0).sum()) if meas.force is not None else None,
        "warnings": list(cfg.warnings) + notes,
    }
    lo = hi = None
    if method == "exact":
        # the paper reads the plate at each frame's time (linear interpolation, gaps not bridged)
        if meas.force is not None:
            F_meas = interpolate_at(t, meas.t_force, meas.force)
            count = np.isfinite(F_meas).astype(float)
            report["frames_without_force"] = int((count == 0).sum())
        M, rhs = equations_of_motion(state, cfg.body, cfg.chair)
        c_B, c_C = friction_ratio_paper(rows.size, cfg.chair)
        x = np.full((rows.size, 12), np.nan)
        if seat_mask.any():
            x[seat_mask] = solve_exact(M[seat_mask], rhs[seat_mask], c_B=c_B[seat_mask], c_C=c_C[seat_mask],
                                       F_aN=F_meas[seat_mask], seat_on=True).x
        if (~seat_mask).any():
            off = ~seat_mask
            x[off] = solve_exact(M[off], rhs[off], c_B=c_B[off], c_C=c_C[off], seat_on=False).x
        report["solve"] = "G2" if seat_mask.all() else "G1" if not seat_mask.any() else "G2/G1"
        report["unsolved_frames"] = int(np.isnan(x).any(1).sum())
    else:
        from dataclasses import replace as _replace
        from .estimation.constrained import EstimationOptions, body_uncertainty, estimate_forces
        opts = options or _replace(EstimationOptions(), **body_uncertainty(cfg.body_from))
        sd_F, sd_from = force_noise_sd(trial, meas)
        with np.errstate(divide="ignore"):
            y_var = np.where(count > 0, (sd_F or 1.0) ** 2 / np.maximum(count, 1), np.inf)
        if est is not None:
            qs, dqs, ddqs, P = est.q[rows], est.dq[rows], est.ddq[rows], est.cov[rows]
        else:
            d = 1 if closed else 2
            qs = state.theta[:, :d]; dqs = state.dtheta[:, :d]; ddqs = state.ddtheta[:, :d]
            P = np.zeros((rows.size, 3 * d, 3 * d))
        res = estimate_forces(t, qs, dqs, ddqs, P, F_meas, y_var, cfg.body, cfg.chair, seat_mask,
                              closed=closed, opts=opts, bands=bands)
        if res.status not in ("Solved",):
            if res.status == "AlmostSolved":
                report["warnings"].append("the QP solver reached only reduced accuracy (AlmostSolved)")
            else:
                raise EstimationError(f"{trial.directory}: the constrained estimate failed: solver status "
                                      f"{res.status}")
        x = res.x
        if bands:
            lo, hi = res.lo, res.hi
        report["solve"] = f"QP ({res.status}, {res.iterations} iterations, {res.solve_time:.2f} s)"
        report["unsolved_frames"] = 0
        report["qp"] = {
            "status": res.status, "iterations": res.iterations, "force_sd_N": sd_F, "force_sd_from": sd_from,
            "slip_B": {k: int((res.slip_B == k).sum()) for k in ("slide+", "slide-", "stick", "off")},
            "slip_C": {k: int((res.slip_C == k).sum()) for k in ("slide+", "slide-", "stick")},
            "active": {name: int(res.active[:, j].sum()) for j, name in enumerate(BOUND_NAMES)},
            "band_share": ({k: float(np.sum(v) / max(np.sum(sum(res.contributions.values())), 1e-30))
                            for k, v in res.contributions.items()} if bands else {}),
        }
        report["diagnostics"] = {"slip_B": res.slip_B, "slip_C": res.slip_C, "active": res.active}
    if (~seat_mask).any() and meas.force is not None:
        off = ~seat_mask & np.isfinite(F_meas) & np.isfinite(x[:, 0])
        if off.any():
            report["F_aN_rmse_vs_measured"] = float(np.sqrt(np.mean((x[off, 0] - F_meas[off]) ** 2)))
    return Identification(t, x, lo, hi, state, F_meas, seat_mask, method, smoother, report)
