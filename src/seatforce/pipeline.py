"""Identify a trial: measurements -> kinematics -> forces.

Ties the rooms together (io, kinematics, model, estimation) but neither prints
nor plots: what the command line reports comes back in ``report``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ._version import __version__

from .errors import TrialError

from .readers.trial import ANGLE_COLUMNS, Trial

from .kinematics.assemble import CASE2_PREFERENCE, chain_from_angles
from .kinematics.derived import chain_with_covariance
from .kinematics.kalman import smooth_chain
from .kinematics.measurement import AngleMeasurement, MarkerMeasurement
from .kinematics.measure import angles_from_markers
from .kinematics.poly import poly_derivatives
from .estimation.fit import check_fit, smoother_counts
from .estimation.measurements import interpolate_at
from .estimation.problem import ForceProblem, ForceSamples, KinematicRows, MeasuredForces
from .estimation.results import ForceEstimate
from .model.chain import HEAD_TOP_FACTOR, ChainState
from .report import ChannelNoise, ForceDataReport, IdentifyReport, KinematicsReport


class EstimationError(RuntimeError):
    """The estimator could not give a trustworthy answer (not a user's input error)."""


METHODS = ("qp", "exact")
SMOOTHERS = ("kalman", "poly4")


@dataclass(frozen=True)
class Measurements:
    """Raw measurements of a trial on a common clock (time zero = force start).

    t : (n,) kinematic sample times (s); angles : (n, 3) measured angles (rad),
    NaN = missing; available : which angle columns exist; source : "angles",
    "markers", "video", ...; forces : the raw samples of every measured force
    (footrest F_aN first); markers : {name: (n, 2)} chair-frame positions when
    the kinematics came from markers; plate : the decoded CAN log, if any;
    video_frames_missing : frames a video's header declares that could not be read.
    """

    t: np.ndarray
    angles: np.ndarray
    available: tuple[bool, bool, bool]
    source: str
    forces: tuple[ForceSamples, ...] = ()
    markers: dict[str, np.ndarray] | None = None
    plate: object | None = None         # ForcePlateSamples when decoded from a CAN log
    video_frames_missing: int | None = None

    def samples_of(self, name: str) -> ForceSamples | None:
        return next((s for s in self.forces if s.name == name), None)

    @property
    def t_end_force(self) -> float | None:
        """Time of the last force sample of any measured quantity (None: no force recorded)."""
        return max((float(s.t[-1]) for s in self.forces if s.t.size), default=None)


@dataclass(frozen=True)
class Identification:
    """Result of identifying a trial.

    time : (n,) output rows; x : (n, 12) the twelve quantities (seatforce.QUANTITIES);
    lo, hi : (n, 12) central 95 % bands, or None; state : ChainState of the
    smoothed kinematics; measured : MeasuredForces per frame (frame means);
    seat_on : (n,) bool; estimate : ForceEstimate (solver, contacts, friction,
    band contributions); report : IdentifyReport, the run's facts;
    kinematics : the Kalman smoother's KinematicEstimate over every kinematic
    sample (None for the per-angle smoothers and for a windowed run).
    """

    time: np.ndarray
    x: np.ndarray
    lo: np.ndarray | None
    hi: np.ndarray | None
    state: ChainState
    measured: MeasuredForces
    seat_on: np.ndarray
    method: str
    smoother: str
    estimate: ForceEstimate
    report: IdentifyReport
    kinematics: object | None = None

    @property
    def F_aN_measured(self) -> np.ndarray:
        """(n,) frame means of the measured footrest force (NaN where none)."""
        return self.measured.column("F_aN")


@dataclass(frozen=True)
class FixedChoices:
    """Choices made once for a whole recording that each of its windows reuses
    (:mod:`seatforce.windowed`) instead of making them again from its own span.

    problem : ForceProblem with every force's noise level already set;
    kin_noise : (q_c (d,), meas_sd) of the Kalman smoother, or None to tune;
    closed : the chain closes at B; seat_on : (rows,) bool over the window's
    output rows; seat_note : how the contact was decided.
    """

    problem: ForceProblem
    kin_noise: tuple | None
    closed: bool
    seat_on: np.ndarray
    seat_note: str


def measurements(trial: Trial) -> Measurements:
    """Gather kinematics and forces of a trial: angles.csv, else markers.csv,
    else video; F_aN (and F_aT) from footrest.csv, else forceplate.log (with
    the quantities [forceplate] signals maps); F_CN from seatback.csv, F_BN
    from seat.csv."""
    cfg = trial.config
    markers = None
    video_missing = 0 if trial.angles is None and trial.markers is None else None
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
        from .readers.video import markers_columns, track_video

        res, fps, _ = track_video(trial.video, cfg)
        cols = markers_columns(res, fps)
        t = cols["time"]
        pts = {nm: np.stack([cols[f"{nm}_x"], cols[f"{nm}_y"]], 1) for nm in ("knee", "hip", "shoulder")}
        ang = angles_from_markers(pts["knee"], pts["hip"], pts["shoulder"], cfg.chair)
        avail = [True, True, True]
        source = "video"
        markers = pts
        if res.frames_declared is not None and res.frames_declared > res.led_brightness.size:
            video_missing = int(res.frames_declared - res.led_brightness.size)
    plate = None
    forces = []
    if trial.footrest is not None:
        forces += [ForceSamples(q, trial.footrest.time, trial.footrest.columns[q])
                   for q in ("F_aN", "F_aT") if trial.footrest.has(q)]
    elif trial.forceplate_log is not None:
        from .readers.forceplate import decode_forceplate, mapped_quantities

        if cfg.forceplate is None:
            raise TrialError(cfg.path, "missing section [forceplate] (needed to decode forceplate.log)")
        plate = decode_forceplate(trial.forceplate_log, cfg.forceplate, trial_dir=trial.directory)
        forces.append(ForceSamples("F_aN", plate.t, plate.F_aN))
        forces += [ForceSamples(q, plate.t, v) for q, v in mapped_quantities(plate, cfg.forceplate).items()]
    for tab, q in ((trial.seatback, "F_CN"), (trial.seat, "F_BN")):
        if tab is not None:
            forces.append(ForceSamples(q, tab.time, tab.columns[q]))
    return Measurements(t, ang, tuple(avail), source, tuple(forces), markers, plate, video_missing)


def output_rows(meas: Measurements) -> np.ndarray:
    """Rows of forces.csv: kinematic samples from time zero to the end of the force recording."""
    keep = meas.t >= 0
    if meas.t_end_force is not None:
        keep &= meas.t <= meas.t_end_force + 1e-9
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
                      use_all_angles: bool = True, kin_noise=None):
    """Smoothed kinematics of the chain at the output rows; ``kin_noise`` =
    (process density (d,), measurement sd) fixes the Kalman smoother's noise
    instead of tuning it.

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
        est = (smooth_chain(meas.t, y, model, meas_sd=sd, fixed_label="trial.toml") if kin_noise is None else
               smooth_chain(meas.t, y, model, q_c=kin_noise[0], meas_sd=kin_noise[1],
                            fixed_label="the first window's estimate"))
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
    lifted = ForceProblem.from_config(trial.config).seat_lifted(est, rows)
    if not lifted.any():
        return True, np.ones(n, bool), "seat contact auto: the thigh never clears the seat edge -> on"
    if lifted.all():
        return False, np.zeros(n, bool), "seat contact auto: the thigh clears the seat edge throughout -> off"
    return False, ~lifted, (f"seat contact auto: off in {int(lifted.sum())} of {n} frames "
                            f"(thigh clear of the seat edge by up to {1000 * state.gap_B.max():.0f} mm)")


def identify(trial: Trial, *, method: str = "qp", smoother: str = "kalman", bands: bool = True,
             use_all_angles: bool = True, options=None, windows=None) -> Identification:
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
    windows : :class:`seatforce.windowed.WindowOptions` to identify a long
        trial in overlapping windows (bounded memory, Dask); None windows
        in-process above :data:`seatforce.windowed.AUTO_WINDOW_FRAMES` frames.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}")
    if smoother not in SMOOTHERS and smoother != "spline" and not smoother.startswith("butter:"):
        raise ValueError(f"unknown smoother {smoother!r}")
    clock = time.perf_counter
    t_start = clock()
    meas = measurements(trial)
    t_read = clock() - t_start
    rows = output_rows(meas)
    if rows.size < 6:
        raise TrialError(trial.directory, f"only {rows.size} kinematic samples between time zero and "
                         "the end of the force recording")
    from .windowed import use_windows
    win = use_windows(windows, rows.size)
    kw = dict(method=method, smoother=smoother, bands=bands, use_all_angles=use_all_angles, options=options)
    if win is not None:
        from .windowed import identify_windowed
        return identify_windowed(trial, meas, rows, windows=win, t_start=t_start, **kw)
    return identify_measured(trial, meas, rows, t_start=t_start, t_read=t_read, **kw)


def identify_measured(trial: Trial, meas: Measurements, rows, *, method: str, smoother: str, bands: bool,
                      use_all_angles: bool, options, fixed: FixedChoices | None = None,
                      t_start: float | None = None, t_read: float = 0.0) -> Identification:
    """:func:`identify` from the trial's measurements at the output rows
    (indices into meas.t); ``fixed`` imposes the choices of a whole recording
    on one of its windows."""
    clock = time.perf_counter
    t_start = clock() if t_start is None else t_start
    timings = {"read": t_read}
    cfg = trial.config
    t = meas.t[rows]
    problem = (fixed.problem if fixed is not None else
               ForceProblem.from_config(cfg, bands=bands and method == "qp", options=options))
    t0 = clock()
    if fixed is not None:
        closed, seat_mask, seat_note = fixed.closed, np.asarray(fixed.seat_on, bool), fixed.seat_note
    else:
        closed, seat_mask, seat_note = decide_contact(trial, meas, rows, smoother=smoother)
    if not closed and not (meas.available[0] and meas.available[1]):
        raise TrialError(cfg.path, "seat contact off needs theta1 and theta2 (or markers): "
                         "the angles file has only " + ",".join(
                             c for c, a in zip(ANGLE_COLUMNS, meas.available) if a))
    if method == "qp" and smoother != "kalman":
        use_all_angles = False      # the QP needs the chain's coordinates: drive it from one angle
    state, kin_cov, notes, kin_report, est = smooth_kinematics(
        trial, meas, rows, smoother=smoother, seat_on=closed, use_all_angles=use_all_angles,
        kin_noise=fixed.kin_noise if fixed is not None else None)
    _check_closure(state, trial, t, seat_mask)
    check_fit(meas.t, cfg.body, cfg.chair, markers=meas.markers, angles=meas.angles, seat_on=closed,
              lab=cfg.lab is not None, where=trial.directory, **smoother_counts(est))
    timings["kinematics"] = clock() - t0

    # measured forces: every quantity's samples, binned per frame
    if fixed is None:
        problem = problem.with_noise_from(meas.forces)
    measured = problem.bin(t, meas.forces)
    F_aN = meas.samples_of("F_aN")
    usable = [s for s in meas.forces if np.isfinite(measured.column(s.name)).any()]
    if seat_mask.any() and not usable:
        if not meas.forces:
            raise TrialError(trial.directory, "with the seat contact on, the footrest force (footrest.csv "
                             "or forceplate.log) is needed to make the problem determinate")
        if method == "qp":
            s0 = meas.forces[0]
            raise TrialError(trial.directory, f"no valid {s0.name} sample within the kinematics' frames "
                             f"({s0.missing} of {s0.t.size} samples missing, recording "
                             f"{s0.t[0]:.3g}-{s0.t[-1]:.3g} s, frames {t[0]:.3g}-{t[-1]:.3g} s): "
                             "nothing to estimate the forces from")
    t0 = clock()
    if method == "exact":
        # the paper reads the plate at each frame's time (linear interpolation, gaps not bridged)
        Fi = interpolate_at(t, F_aN.t, F_aN.values) if F_aN is not None else np.full(rows.size, np.nan)
        estimate = problem.exact(t, state, Fi, seat_mask)
        y = measured.y.copy(); y[:, 0] = Fi
        cnt = measured.count.copy(); cnt[:, 0] = np.isfinite(Fi)
        measured = MeasuredForces(y, measured.var, cnt)
        solve = "G2" if seat_mask.all() else "G1" if not seat_mask.any() else "G2/G1"
        frames_without = {"F_aN": int((~np.isfinite(Fi)).sum())} if F_aN is not None else {}
    else:
        kin = (KinematicRows.from_estimate(est, rows, closed=closed) if est is not None
               else KinematicRows.from_state(state, closed=closed))
        estimate = problem.estimate(t, kin, measured, seat_mask)
        if not estimate.solver.usable:
            raise EstimationError(f"{trial.directory}: the constrained estimate failed: the QP solver ended "
                                  f"{estimate.solver.status.value} ({estimate.solver.iterations} iterations)")
        solve = f"QP ({estimate.solver.describe()})"
        frames_without = {}
    timings["forces"] = clock() - t0
    x = estimate.x
    warnings = list(cfg.warnings) + list(notes)
    if estimate.solver is not None and estimate.solver.status.value != "solved":
        warnings.append(f"the QP solver reached only reduced accuracy ({estimate.solver.describe()})")
    rmse, contacts = run_summary(x, seat_mask, measured, estimate.contacts, has_F_aN=F_aN is not None)
    force_reports = tuple(
        ForceDataReport(s.name, int(s.t.size), s.missing, frames_without.get(s.name, measured.frames_without(s.name)),
                        problem.noise_of(s.name).sd, problem.noise_of(s.name).source)
        for s in meas.forces)
    timings["total"] = clock() - t_start
    report = IdentifyReport(
        trial=cfg.name, method=method, smoother=smoother, frames=int(rows.size),
        kinematics=_kinematics_report(kin_report, meas, est),
        forces=force_reports, seat=seat_note, solve=solve, solver=estimate.solver, friction=estimate.friction,
        contacts=contacts, band_share=estimate.band_share() if estimate.lo is not None else None,
        unsolved_frames=int(np.isnan(x).any(1).sum()), F_aN_rmse_vs_measured=rmse,
        warnings=tuple(warnings), timings_s=timings, version=__version__)
    lo, hi = (estimate.lo, estimate.hi) if bands else (None, None)
    return Identification(t, x, lo, hi, state, measured, seat_mask, method, smoother, estimate, report, est)


def run_summary(x, seat_mask, measured: MeasuredForces, contacts, *, has_F_aN: bool):
    """The report's G1 validation (RMSE of the estimated against the measured
    F_aN where the seat contact is off; None without such frames) and the
    contact counts ({"B": .., "C": .., "active": ..}; None without diagnostics)."""
    rmse = None
    if (~seat_mask).any() and has_F_aN:
        Fm = measured.column("F_aN")
        off = ~seat_mask & np.isfinite(Fm) & np.isfinite(x[:, 0])
        if off.any():
            rmse = float(np.sqrt(np.mean((x[off, 0] - Fm[off]) ** 2)))
    counts = None
    if contacts is not None:
        counts = {"B": contacts.slip_counts("B"), "C": contacts.slip_counts("C"), "active": contacts.active_counts()}
    return rmse, counts


def _kinematics_report(kin: dict, meas: Measurements, est) -> KinematicsReport:
    """The smoother's facts as a typed report (per measured channel)."""
    channels = ()
    if est is not None:
        names = tuple(getattr(est, "channels", None) or kin.get("measured", ()))
        sd = np.broadcast_to(np.asarray(est.meas_sd, float), (len(names),))
        src = getattr(est, "meas_sd_source", None) or (("trial.toml" if est.meas_sd_fixed
                                                        else "maximum likelihood"),) * len(names)
        unit, scale = (("mm", 1e3) if meas.source != "angles" else ("deg", np.degrees(1.0)))
        channels = tuple(ChannelNoise(c, float(v) * scale, unit, str(s)) for c, v, s in zip(names, sd, src))
    return KinematicsReport(
        smoother=kin.get("smoother", ""), source=meas.source, channels=channels,
        missing=int(kin.get("missing", 0)), bridged=int(kin.get("bridged_samples", 0)),
        rejected=int(kin.get("rejected_glitches", 0)), video_frames_missing=meas.video_frames_missing,
        process_density=tuple(float(v) for v in kin.get("q_c", ())), order=kin.get("order"))
