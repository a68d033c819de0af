"""The standing phase of a sit-to-stand: seat-off, and the torques, cost and
ground reaction over the phase the model describes.

The sit-to-stand model (MODEL.md section 2) has no seat: while the thighs
rest on it, its torques are not the person's.  Seat-off is taken from a C3D
event when ``[lab] seat_off`` names one, else from the
seat plate when there is one (the first instant after which the seat carries
less than ``SEAT_OFF_FRACTION`` of body weight for good), else from the
kinematics (where the hip, l1 sin phi1 + l2 sin phi2 above the ankle, leaves
its seated height, the median before it first rose ``RISE_M``, by more than
``RISE_START_M``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..estimation.measurements import frame_means
from ..model.dynamics import G
from ..model.sts import ground_reaction
from .optimal import Motion, score

SEAT_OFF_FRACTION = 0.05
"""Seat-off: the seat's vertical load below this share of body weight."""
RISE_M = 0.01
"""Seat-off from kinematics: the rise of the hip that marks the standing phase (m)."""
RISE_START_M = 0.003
"""... traced back to where the hip was last within this of its seated height (m)."""


def seat_off_from_plate(t, F_up, weight_N: float, *, fraction: float = SEAT_OFF_FRACTION) -> float | None:
    """The first time after which the seat's vertical force stays below
    ``fraction`` of body weight (missing samples ignored); None if the seat
    is never unloaded, or never loaded."""
    t, F = np.asarray(t, float), np.asarray(F_up, float)
    ok = np.isfinite(F)
    t, F = t[ok], F[ok]
    loaded = F >= fraction * weight_N
    if not loaded.any() or loaded[-1]:
        return None
    last = np.flatnonzero(loaded)[-1]
    return float(t[last + 1])


def seat_off_from_kinematics(t, phi, body, *, rise: float = RISE_M, start: float = RISE_START_M) -> float | None:
    """Seat-off from the smoothed angles: where the hip begins the rise that
    first takes it ``rise`` above its starting height; None if it never does."""
    y = body.l[0] * np.sin(phi[:, 0]) + body.l[1] * np.sin(phi[:, 1])
    up = np.flatnonzero(y - y[0] > rise)
    if not up.size:
        return None
    k = up[0]
    seated = float(np.median(y[:k])) if k > 0 else float(y[0])   # the seated height, robust to noise
    while k > 0 and y[k - 1] - seated > start:
        k -= 1
    return float(t[k])


@dataclass(frozen=True)
class StandingAnalysis:
    """Torques of a measured sit-to-stand over its standing phase.

    phase : (n,) bool rows in the analysed phase (from seat-off, or all with
    whole_trial); seat_off : s or None; seat_off_from : "C3D event" |
    "seat plate" | "kinematics" | "none"; measured : the measured motion's J and mean |T|
    over the phase; grf : (n, 2) N, cop_x : (n,) m, implied by the model
    (NaN outside the phase); grf_measured, cop_measured : (n, 2), (n,) frame
    means of the feet plate, or None; residual : RMS of implied - measured
    over the phase (GRF_x, GRF_y N, COP_x m), or None.
    """

    phase: np.ndarray
    seat_off: float | None
    seat_off_from: str
    measured: Motion
    grf: np.ndarray
    cop_x: np.ndarray
    grf_measured: np.ndarray | None
    cop_measured: np.ndarray | None
    residual: dict | None = None
    report: dict = field(default_factory=dict)


def standing_phase(trial, tq, *, whole_trial: bool = False) -> StandingAnalysis:
    """Seat-off, the phase, and the ground reaction of a trial's smoothed motion.

    Parameters
    ----------
    trial : StsTrial; tq : its StsTorques (from torques_with_bands), on the
    angle rows, time from the first row.
    """
    t = tq.t
    t0 = trial.angles.time[0]
    body = trial.body
    weight = (body.m.sum() + trial.feet_mass) * G
    lab = trial.lab
    seat_off, src = None, "none"
    if lab is not None and lab.seat_off_event is not None:
        seat_off, src = lab.seat_off_event - t0, "C3D event"
    elif lab is not None and lab.seat is not None:     # an unloaded seat (empty samples) carries nothing
        seat_off = seat_off_from_plate(lab.seat.t - t0, lab.seat.vertical_or_zero(), weight)
        src = "seat plate"
    if seat_off is None and src == "none":
        seat_off = seat_off_from_kinematics(t, tq.phi, body)
        src = "kinematics" if seat_off is not None else "none"
    phase = np.ones(t.size, bool) if whole_trial or seat_off is None else t >= seat_off - 1e-9
    if phase.sum() < 2:
        phase = np.ones(t.size, bool)
    floor_y = lab.floor_y if lab is not None else 0.0
    grf, cop = ground_reaction(tq.phi, tq.dphi, tq.ddphi, body, tq.T[:, 0], feet_mass=trial.feet_mass,
                               floor_y=floor_y, support=trial.support, f=tq.f)
    grf[~phase] = np.nan
    cop[~phase] = np.nan
    target = tq.phi[-1]
    sl = np.flatnonzero(phase)
    meas = score(t[sl], tq.phi[sl], tq.dphi[sl], tq.ddphi[sl], body, target, trial.r, trial.support)
    g_meas = c_meas = res = None
    if lab is not None and lab.feet is not None:
        ft = lab.feet.t - t0
        g_meas = np.stack([frame_means(t, ft, lab.feet.force[:, k])[0] for k in range(2)], 1)
        if lab.feet.cop is not None:
            c_meas = frame_means(t, ft, lab.feet.cop[:, 0])[0]
        ok = phase & np.isfinite(g_meas).all(1)
        res = {"frames": int(ok.sum())}
        if ok.any():
            res["GRF_x"] = float(np.sqrt(np.mean((grf[ok, 0] - g_meas[ok, 0]) ** 2)))
            res["GRF_y"] = float(np.sqrt(np.mean((grf[ok, 1] - g_meas[ok, 1]) ** 2)))
            if c_meas is not None:
                okc = ok & np.isfinite(c_meas)
                res["COP_x"] = float(np.sqrt(np.mean((cop[okc] - c_meas[okc]) ** 2))) if okc.any() else None
    report = {"weight_N": weight, "floor_y": floor_y}
    for name in ("feet", "seat"):
        plate = getattr(lab, name) if lab is not None else None
        if plate is not None:     # missing plate samples are left out of the frame means, never filled
            report[f"{name}_missing"] = int((~np.isfinite(plate.force).all(1)).sum())
            report[f"{name}_samples"] = int(plate.t.size)
    return StandingAnalysis(phase, seat_off, src, meas, grf, cop, g_meas, c_meas, res, report)
