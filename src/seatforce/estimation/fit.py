"""Do the kinematics fit the declared body and chair?  Checked before the
forces are estimated, so that no force is invented from data of another
chair, another body, a wrong lab frame or a wrong marker mapping (issue 23).

The smoother keeps every posture physical and rejects what does not fit as
tracking glitches; data that do not fit at all would then be mostly
"rejected" and the rest bridged, and forces written from almost nothing.
This module measures the fit and refuses beyond documented tolerances
(docs/kinematics.md, "Does the trial fit its chair?"):

- **Segment lengths** from markers (ankle pin A to the knee marker, knee to
  hip, hip to shoulder; medians over the frames) against trial.toml's L1, L2,
  L3: refused when two markers coincide (below :data:`COINCIDENT_M`: one
  marker mapped to two roles) or a length is off by more than
  :data:`LENGTH_TOL` of the declared one.
- **The chain through the chair**, frame by frame: the thigh's line (knee to
  hip) through the seat edge B within the thigh (only B not above it while the
  seat contact may be off), the torso's line (hip to shoulder) through the
  seat-back edge C between the hip and the top of the head, and (markers) the
  three lengths; a frame misfits by the largest of these distances (m).
  Refused when more than :data:`MISFIT_SHARE` of the frames misfit by more
  than :data:`FRAME_TOL_M`.  With angles the points are built from theta1..3
  through the chain, so only the two lines are tested (theta1 and theta2 at
  least); one angle misfits by how far it lies beyond every physical posture
  of the closed chain (the segment's length times the angle).
- **Samples rejected** by the smoother as tracking glitches: refused above
  :data:`REJECTED_SHARE` of the samples present.

When the frames do not fit, a few likely slips are tried (the markers
mirrored front to back, knee and hip or hip and shoulder swapped, the angles
negated) and one that fits is named in the message.

Pure: arrays in, a :class:`FitReport` out, :class:`seatforce.errors.TrialError`
beyond the tolerances; no files, no printing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TrialError
from ..model.body import Body, Chair

FRAME_TOL_M = 0.04
"""A frame misfits when a segment length, or the distance of B or C from its
segment's line, is off by more than this (m)."""

MISFIT_SHARE = 0.5
"""Refused when more than this share of the frames misfit."""

LENGTH_TOL = 0.25
"""Refused when a median segment length from markers is off the declared one
by more than this fraction of it."""

COINCIDENT_M = 0.02
"""Two markers whose median distance is below this (m) are one marker."""

REJECTED_SHARE = 0.3
"""Refused when the smoother rejects more than this share of the samples present."""

SEGMENTS = (("ankle pin A", "knee", "shank"), ("knee", "hip", "thigh"), ("hip", "shoulder", "torso"))


@dataclass(frozen=True)
class FitReport:
    """How the kinematics fit the body and chair.

    source : "markers", "angles", "one angle" (its distance beyond every
        physical posture is the misfit) or "angles (chain not testable)"
        (theta2 and theta3 without theta1).
    frames : frames with every value the geometric test needs.
    lengths_m : (3,) median A-knee, knee-hip, hip-shoulder distances (m;
        markers only, else None); declared_m : (3,) trial.toml's L1, L2, L3.
    misfit_m : median per-frame misfit (m) or None; misfit_share : share of
        the frames misfitting by more than FRAME_TOL_M; gap_B_m, gap_C_m :
        median distance of B (C) from the thigh (torso) line (m) or None.
    samples, rejected, bridged : the smoother's samples present, rejected as
        glitches and bridged (missing or rejected); 0 without a smoother count.
    """

    source: str
    frames: int
    lengths_m: tuple[float, float, float] | None
    declared_m: tuple[float, float, float]
    misfit_m: float | None
    misfit_share: float
    gap_B_m: float | None
    gap_C_m: float | None
    samples: int = 0
    rejected: int = 0
    bridged: int = 0

    @property
    def rejected_share(self) -> float:
        """Share of the samples present that the smoother rejected."""
        return self.rejected / self.samples if self.samples else 0.0


def _unit(d):
    n = np.linalg.norm(d, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return d / n[:, None], n


def _line_distance(P, u, base):
    """(signed distance of P from the line base + s u, positive below it; s) per frame."""
    r = P - base
    up = np.stack([-u[:, 1], u[:, 0]], 1)
    return -(r * up).sum(1), (r * u).sum(1)


def geometry(K, H, S, body: Body, chair: Chair, *, seat_on=True) -> dict[str, np.ndarray]:
    """Per frame: the three segment lengths (n, 3), the signed distances of B
    and C from the thigh and torso lines and how far along them they lie
    beyond the segment (n,), and the frame's misfit (n,) (m; NaN where a
    point is missing).  K, H, S : (n, 2) knee, hip, shoulder in the chair
    frame; seat_on : bool or (n,), where the thigh must rest on B (elsewhere
    only B above the thigh's line misfits)."""
    from ..model.chain import HEAD_TOP_FACTOR

    K, H, S = (np.asarray(p, float) for p in (K, H, S))
    A, B, C = np.asarray(chair.A, float), np.zeros(2), np.asarray(chair.C, float)
    L = body.L
    u2, l2 = _unit(H - K)
    u3, l3 = _unit(S - H)
    lengths = np.stack([np.linalg.norm(K - A, axis=1), l2, l3], 1)
    gap_B, s_B = _line_distance(B, u2, K)
    gap_C, s_C = _line_distance(C, u3, H)
    beyond_B = np.maximum(np.maximum(-s_B, s_B - L[1]), 0.0)
    beyond_C = np.maximum(np.maximum(-s_C, s_C - HEAD_TOP_FACTOR * L[2]), 0.0)
    off_B = np.where(seat_on, np.abs(gap_B) + beyond_B, np.maximum(-gap_B, 0.0))
    terms = np.column_stack([np.abs(lengths - L), off_B, np.abs(gap_C) + beyond_C])
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(K).all(1) & np.isfinite(H).all(1) & np.isfinite(S).all(1)
        misfit = np.where(ok, np.nanmax(np.where(np.isfinite(terms), terms, -np.inf), axis=1), np.nan)
    return {"lengths": lengths, "gap_B": gap_B, "gap_C": gap_C, "misfit": misfit}


def points_from_angles(angles, body: Body, chair: Chair):
    """Knee, hip and shoulder (n, 2) through the chain from theta1..3 (n, 3)
    (rad; a missing angle gives NaN points from it on)."""
    th = np.asarray(angles, float)
    u = np.stack([np.cos(th), np.sin(th)], -1)
    K = chair.A + body.L[0] * u[:, 0]
    H = K + body.L[1] * u[:, 1]
    return K, H, H + body.L[2] * u[:, 2]


def one_angle_misfit(theta, index: int, body: Body, chair: Chair) -> np.ndarray:
    """(n,) how far (m) one measured angle theta_{index+1} (n,) (rad, NaN =
    missing) lies beyond every physical posture of the closed chain: the
    segment's length times the angle to the nearest posture's (theta1: to the
    nearest interval where the chain closes physically)."""
    from ..model.chain import dependent_angles, independent_from_angle, physical_intervals

    theta = np.asarray(theta, float)
    ok = np.isfinite(theta)
    out = np.full(theta.shape, np.nan)
    if not ok.any():
        return out
    if index == 0:
        iv = physical_intervals(body, chair)
        if not iv.size:
            return np.where(ok, np.inf, np.nan)
        x = theta[ok, None]
        out[ok] = np.min(np.maximum(np.maximum(iv[None, :, 0] - x, x - iv[None, :, 1]), 0.0), axis=1)
    else:
        th1 = independent_from_angle(theta[ok], index, body, chair)
        th, _ = dependent_angles(th1[:, None], body, chair)
        with np.errstate(invalid="ignore"):
            out[ok] = np.abs(np.angle(np.exp(1j * (th[:, index] - theta[ok]))))
        out[ok] = np.where(np.isfinite(th1), out[ok], np.inf)
    return body.L[index] * out


def _median(x) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def _share(misfit) -> tuple[int, float, float | None]:
    """(frames with a misfit, share above FRAME_TOL_M, median misfit)."""
    m = np.asarray(misfit, float)
    m = m[np.isfinite(m)]
    return int(m.size), (float(np.mean(m > FRAME_TOL_M)) if m.size else 0.0), _median(m)


def measure_fit(body: Body, chair: Chair, *, markers=None, angles=None, seat_on: bool = True,
                samples: int = 0, rejected: int = 0, bridged: int = 0) -> FitReport:
    """The :class:`FitReport` of markers ({"knee", "hip", "shoulder": (n, 2)},
    chair frame, m) or else angles ((n, 3) rad, NaN = missing or not measured),
    with the smoother's counts; nothing is refused here."""
    declared = tuple(float(v) for v in body.L)
    counts = dict(samples=int(samples), rejected=int(rejected), bridged=int(bridged))
    if markers is not None:
        g = geometry(markers["knee"], markers["hip"], markers["shoulder"], body, chair, seat_on=seat_on)
        lengths = tuple(_median(g["lengths"][:, k]) or 0.0 for k in range(3))
        frames, share, med = _share(g["misfit"])
        return FitReport("markers", frames, lengths, declared, med, share, _median(np.abs(g["gap_B"])),
                         _median(np.abs(g["gap_C"])), **counts)
    ang = np.asarray(angles, float)
    measured = [k for k in range(3) if np.isfinite(ang[:, k]).any()]
    if len(measured) == 1 and seat_on is True:
        frames, share, med = _share(one_angle_misfit(ang[:, measured[0]], measured[0], body, chair))
        return FitReport("one angle", frames, None, declared, med, share, None, None, **counts)
    if not (np.isfinite(ang[:, 0]).any() and np.isfinite(ang[:, 1]).any()):
        return FitReport("angles (chain not testable)", 0, None, declared, None, 0.0, None, None, **counts)
    g = geometry(*points_from_angles(ang, body, chair), body, chair, seat_on=seat_on)
    if not np.isfinite(ang[:, 2]).any():     # theta1, theta2 only: the thigh's line alone
        off_B = np.where(seat_on, np.abs(g["gap_B"]), np.maximum(-g["gap_B"], 0.0))
        g["misfit"] = np.where(np.isfinite(ang[:, :2]).all(1), off_B, np.nan)
    frames, share, med = _share(g["misfit"])
    return FitReport("angles", frames, None, declared, med, share, _median(np.abs(g["gap_B"])),
                     _median(np.abs(g["gap_C"])), **counts)


def _alternatives(body, chair, markers, angles, seat_on) -> list[tuple[str, dict]]:
    """Likely slips, each as the inputs that would undo it."""
    if markers is not None:
        k, h, s = (np.asarray(markers[n], float) for n in ("knee", "hip", "shoulder"))
        flip = lambda p: p * np.array([-1.0, 1.0])  # noqa: E731
        return [("the markers fit mirrored front to back: is forward reversed (the person faces the chair's -x)?",
                 {"markers": {"knee": flip(k), "hip": flip(h), "shoulder": flip(s)}}),
                ("the markers fit with knee and hip swapped: are their columns or labels swapped?",
                 {"markers": {"knee": h, "hip": k, "shoulder": s}}),
                ("the markers fit with hip and shoulder swapped: are their columns or labels swapped?",
                 {"markers": {"knee": k, "hip": s, "shoulder": h}})]
    return [("the angles fit negated: are they measured clockwise? (MODEL.md: counter-clockwise from +x)",
             {"angles": -np.asarray(angles, float)})]


def _slip(body, chair, markers, angles, seat_on) -> str | None:
    """The likely slip (:func:`_alternatives`) whose undoing makes the frames fit, or None."""
    for text, kw in _alternatives(body, chair, markers, angles, seat_on):
        if measure_fit(body, chair, seat_on=seat_on, **kw).misfit_share <= MISFIT_SHARE / 2:
            return text
    return None


def _frame_hint(markers, lab: bool | str) -> str:
    if markers is not None:
        if isinstance(lab, str):
            return f"is origin = {lab!r} the marker at the seat edge B, and forward and up right?"
        return ("is origin_m right (the chair's B in lab coordinates), and forward and up?" if lab else
                "are the markers in the chair frame (origin at the seat edge B, +x towards the seat back)?")
    return "are the angles of this chair and body (trial.toml's [chair] and segment lengths)?"


def _flat_axis(markers) -> str | None:
    """"forward" ("up") when the three markers' chair x (y) coordinates span
    less than 2 COINCIDENT_M in most frames: the sagittal plane taken across
    the body (a lateral lab axis given for forward or up)."""
    if markers is None:
        return None
    pts = np.stack([np.asarray(markers[n], float) for n in ("knee", "hip", "shoulder")], 1)   # (n, 3, 2)
    with np.errstate(invalid="ignore"):
        spread = np.nanmax(pts, 1) - np.nanmin(pts, 1) if np.isfinite(pts).any() else np.full((1, 2), np.nan)
    for k, axis in enumerate(("forward", "up")):
        med = _median(spread[:, k])
        if med is not None and med < 2 * COINCIDENT_M:
            return axis
    return None


def _length_problem(rep: FitReport, markers, lab: bool | str) -> tuple[str, str] | None:
    """(what was measured against what was declared, a hint) of the first
    segment length that does not fit, or None."""
    if rep.lengths_m is None:
        return None
    flat = _flat_axis(markers)
    across = (f"is {flat} a lateral axis of the lab? (the markers' {flat} coordinates hardly differ)" if lab else
              f"are the markers' {'x' if flat == 'forward' else 'y'} columns the chair's? (they hardly differ)")
    for (a, b, seg), got, want in zip(SEGMENTS, rep.lengths_m, rep.declared_m):
        if got < COINCIDENT_M and a != "ankle pin A":
            return (f"{a}-{b} distance {got:.2f} m, {seg} {want:.2f} m (trial.toml)",
                    across if flat and got > 1e-3 else f"are {a} and {b} mapped to one marker?")
    for (a, b, seg), got, want in zip(SEGMENTS, rep.lengths_m, rep.declared_m):
        if abs(got - want) > LENGTH_TOL * want:
            hint = (across if flat else _frame_hint(True, lab) if seg == "shank" else
                    f"are {a} and {b} the right markers, and the {seg}'s length_m right?")
            return (f"{a}-{b} distance {got:.2f} m (median over {rep.frames} frames), {seg} {want:.2f} m "
                    f"(trial.toml), off by more than {LENGTH_TOL:.0%}", hint)
    return None


def _frames_problem(rep: FitReport, t, markers, lab: bool | str) -> tuple[str, str] | None:
    if rep.frames and rep.misfit_share > MISFIT_SHARE:
        t = np.asarray(t, float)
        span = f" ({t[0]:.3g} .. {t[-1]:.3g} s)" if t.size else ""
        gaps = ", ".join(f"{e} {v:.3f} m from the {s}'s line" for e, v, s in
                         (("B", rep.gap_B_m, "thigh"), ("C", rep.gap_C_m, "torso")) if v is not None)
        return (f"{rep.misfit_share:.0%} of the {rep.frames} frames{span} do not fit the chair and body "
                f"(median misfit {rep.misfit_m:.3f} m, tolerance {FRAME_TOL_M:g} m; {gaps})",
                _frame_hint(markers, lab))
    if rep.rejected_share > REJECTED_SHARE:
        return (f"{rep.rejected_share:.0%} of the kinematic samples ({rep.rejected} of {rep.samples}) do not fit "
                f"the chair and body (rejected as tracking glitches; at most {REJECTED_SHARE:.0%})",
                _frame_hint(markers, lab))
    return None


def check_fit(t, body: Body, chair: Chair, *, markers=None, angles=None, seat_on: bool = True,
              samples: int = 0, rejected: int = 0, bridged: int = 0, lab: bool | str = False,
              where: str = "kinematics") -> FitReport:
    """Refuse kinematics that do not fit the body and chair (module docstring).

    Parameters
    ----------
    t : (n,) sample times (s), for the message.
    markers : {"knee", "hip", "shoulder": (n, 2)} chair-frame positions (m), or None.
    angles : (n, 3) theta1..3 (rad; NaN = missing or not measured), used without markers.
    seat_on : the chain closes at B (else only B above the thigh's line is refused).
    samples, rejected, bridged : the smoother's counts (:func:`smoother_counts`).
    lab : the markers come through a [lab] map (the hint names origin_m), or the
        origin marker's label when [lab] origin names one (the hint names it).
    where : the label of the refusal (the trial).

    Returns the FitReport; raises TrialError beyond the tolerances, saying
    what was measured against what was declared and what is likely wrong.
    """
    rep = measure_fit(body, chair, markers=markers, angles=angles, seat_on=seat_on, samples=samples,
                      rejected=rejected, bridged=bridged)
    problem = _length_problem(rep, markers, lab) or _frames_problem(rep, t, markers, lab)
    if problem is not None:
        text, hint = problem
        if "one marker" not in hint and "hardly differ" not in hint:
            hint = _slip(body, chair, markers, angles, seat_on) or hint
        raise TrialError(where, f"{text}: {hint}")
    return rep


def smoother_counts(est) -> dict[str, int]:
    """samples, rejected, bridged of a KinematicEstimate (all 0 for None: a
    smoother that counts nothing)."""
    if est is None:
        return {"samples": 0, "rejected": 0, "bridged": 0}
    missing = np.asarray(est.missing, bool)
    return {"samples": int((~missing).sum()), "rejected": int(np.asarray(est.rejected, bool).sum()),
            "bridged": int(est.bridged)}


PAIR_TIME_TOL_S = 1e-6
"""A forces.csv row belongs to a kinematic row of the trial when their times
differ by less than this (s; forces.csv writes 10 significant digits)."""

PAIR_MEDIAN_M = 0.01
PAIR_MAX_M = FRAME_TOL_M
"""A forces.csv's angles close this trial's chain when B and C lie off the
thigh and torso lines by at most PAIR_MEDIAN_M (median over its rows) and
PAIR_MAX_M (any row), m.  The smoother's kinematics close it to 1e-9 m; the
paper's method (three angles, each its own polynomial) to 5 mm (median, 17
mm at worst on the simulated trials); 1 cm more chair already gives 15 mm."""

PAIR_RESIDUAL = 0.02
"""A forces.csv's loads and kinematics keep this trial's equations of motion
(eq. (1)) when the median over its rows of the largest residual is at most
this share of the body weight (force rows in N, moment rows in N m per m).
The QP's estimates leave 0.1 % at most (its dynamics are weighted, not
exact), the exact solves 1e-10; another footrest angle (10 deg) leaves 7.7 %,
a thigh 20 % lighter 5.6 %."""


def _pair_times(t, t_rows, where: str) -> None:
    t, t_rows = np.asarray(t, float), np.asarray(t_rows, float)
    same = t.size == t_rows.size and bool(np.all(np.abs(t - t_rows) <= PAIR_TIME_TOL_S * (1 + np.abs(t_rows))))
    if not same:
        span = lambda x: f"{x.size} rows" + (f" at {x[0]:.4g} .. {x[-1]:.4g} s" if x.size else "")  # noqa: E731
        raise TrialError(where, f"{span(t)}, this trial's kinematics give {span(t_rows)}: "
                         "is it the forces.csv of this trial?")


PAIR_ANGLE_DEG = 2.5
PAIR_ANGLE_SHARE = 0.5
"""A forces.csv's angles are this trial's motion unless they differ from the
trial's measured angles by more than PAIR_ANGLE_DEG (median over rows and
angles) and by more than PAIR_ANGLE_SHARE of the measured angle's own
spread (RMS difference over standard deviation): the smoother stays within
0.35 deg of simulated measurements, the paper's polynomials within 1.3 deg
(median), a push's forces.csv on a thrust differs by 5.4 deg."""


def _pair_motion(theta, measured, where: str) -> None:
    """Refuse angles (n, 3) that are not the measured motion (n, 3) (rad; NaN = not measured)."""
    d = np.angle(np.exp(1j * (np.asarray(measured, float) - np.asarray(theta, float))))
    cols = [k for k in range(3) if np.isfinite(d[:, k]).sum() >= 3]
    if not cols:
        return
    med = float(np.degrees(np.nanmedian(np.abs(d[:, cols]))))
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = [float(np.sqrt(np.nanmean(d[:, k] ** 2)) / np.nanstd(measured[:, k])) for k in cols]
    if med > PAIR_ANGLE_DEG and np.median(rel) > PAIR_ANGLE_SHARE:
        raise TrialError(where, f"its angles differ from this trial's measured ones by {med:.1f} deg (median; at "
                         f"most {PAIR_ANGLE_DEG:g}), {np.median(rel):.1f} times their own spread: is it the "
                         "forces.csv of this trial?")


def check_forces_fit(cols: dict, t_rows, body: Body, chair: Chair, *, measured=None,
                     where: str = "--forces") -> None:
    """Refuse a forces.csv (its columns ``cols``: time, the twelve quantities,
    theta, dtheta, ddtheta) that does not belong to this trial: its times are
    not the trial's kinematic rows ``t_rows`` (s), its angles are not the
    trial's ``measured`` angles at those rows ((n, 3) rad, NaN = not measured;
    :data:`PAIR_ANGLE_DEG`), do not close this chair's chain with this body
    (:data:`PAIR_MEDIAN_M`), or its loads and kinematics break this body's
    and chair's equations of motion (:data:`PAIR_RESIDUAL`)."""
    from ..quantities import QUANTITIES
    from ..model.chain import chain_state
    from ..model.dynamics import equations_of_motion

    _pair_times(cols["time"], t_rows, where)
    th = [np.column_stack([np.asarray(cols[f"{p}theta{k}"], float) for k in (1, 2, 3)]) for p in ("", "d", "dd")]
    if measured is not None:
        _pair_motion(th[0], measured, where)
    x = np.column_stack([np.asarray(cols[q], float) for q in QUANTITIES])
    seat = (x[:, QUANTITIES.index("F_BN")] != 0) | (x[:, QUANTITIES.index("F_BT")] != 0)
    g = geometry(*points_from_angles(th[0], body, chair), body, chair, seat_on=seat)
    med, worst = float(np.median(g["misfit"])), float(np.max(g["misfit"]))
    if med > PAIR_MEDIAN_M or worst > PAIR_MAX_M:
        raise TrialError(where, f"its angles do not close this trial's chain (B and C off the thigh and torso by "
                         f"{med:.3f} m median, {worst:.3f} m at worst; at most {PAIR_MEDIAN_M:g} and {PAIR_MAX_M:g}):"
                         " was it identified with another chair or body?")
    M, rhs = equations_of_motion(chain_state(*th, body, chair, close_torso=False), body, chair)
    res = np.abs(np.einsum("nij,nj->ni", M, x) - rhs).max(1) / (9.81 * float(body.m.sum()))
    if float(np.median(res)) > PAIR_RESIDUAL:
        raise TrialError(where, f"its loads break this trial's equations of motion (median residual "
                         f"{np.median(res):.1%} of the body weight, at most {PAIR_RESIDUAL:.0%}): was it identified "
                         "with another chair (footrest_deg, ...) or body (masses, inertias)?")
