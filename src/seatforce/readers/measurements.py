"""A trial's measurements on one clock: what the readers hand the estimator.

Kinematics (angles, or markers in the chair frame) at their sample times and
the raw samples of every measured force, time zero at the start of force
recording (FORMATS.md, "Time and synchronisation").  Missing samples are NaN:
counted, never filled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ANGLE_COLUMNS = ("theta1", "theta2", "theta3")
BODY_MARKERS = ("knee", "hip", "shoulder")


@dataclass(frozen=True)
class ForceSamples:
    """Raw samples of one measured quantity on the trial's clock.

    name : one of seatforce.QUANTITIES; t : (m,) s; values : (m,) N or N m,
    NaN = lost or invalid (never filled).
    """

    name: str
    t: np.ndarray
    values: np.ndarray

    @property
    def valid(self) -> int:
        return int(np.isfinite(self.values).sum())

    @property
    def missing(self) -> int:
        return int((~np.isfinite(self.values)).sum())


@dataclass(frozen=True)
class Measurements:
    """Raw measurements of a trial on a common clock (time zero = force start).

    t : (n,) kinematic sample times (s); angles : (n, 3) measured angles (rad),
    NaN = missing; available : which angle columns exist; source : "angles",
    "markers", "video", "c3d", ...; forces : the raw samples of every measured
    force (footrest F_aN first); markers : {name: (n, 2)} chair-frame
    positions (m) when the kinematics came from markers; plate : the decoded
    CAN log, if any; video_frames_missing : frames a video's header declares
    that could not be read; notes : what the readers said about the data
    (warnings for the report); events : a lab recording's events
    ((context, label, time_s), the recording's clock), empty without;
    span : (first_s, last_s), the analysed span where a lab recording sees
    every mapped marker (None: all samples): nothing is estimated outside it.
    """

    t: np.ndarray
    angles: np.ndarray
    available: tuple[bool, bool, bool]
    source: str
    forces: tuple[ForceSamples, ...] = ()
    markers: dict[str, np.ndarray] | None = None
    plate: object | None = None         # ForcePlateSamples when decoded from a CAN log
    video_frames_missing: int | None = None
    notes: tuple[str, ...] = ()
    events: tuple = ()
    span: tuple[float, float] | None = None

    def samples_of(self, name: str) -> ForceSamples | None:
        return next((s for s in self.forces if s.name == name), None)

    @property
    def t_end_force(self) -> float | None:
        """Time of the last force sample of any measured quantity (None: no force recorded)."""
        return max((float(s.t[-1]) for s in self.forces if s.t.size), default=None)

    @property
    def marker_array(self) -> np.ndarray | None:
        """(n, 6) knee, hip, shoulder x and y (m), or None without markers."""
        if self.markers is None:
            return None
        return np.concatenate([self.markers[nm] for nm in BODY_MARKERS], 1)

    def within_span(self) -> "Measurements":
        """The measurements of the analysed span only (the kinematic samples inside it; forces as they are)."""
        if self.span is None:
            return self
        from dataclasses import replace
        keep = (self.t >= self.span[0] - 1e-9) & (self.t <= self.span[1] + 1e-9)
        markers = None if self.markers is None else {k: v[keep] for k, v in self.markers.items()}
        return replace(self, t=self.t[keep], angles=self.angles[keep], markers=markers, span=None)

    def output_rows(self) -> np.ndarray:
        """Rows of forces.csv: kinematic samples from time zero to the end of the force recording."""
        keep = self.t >= 0
        if self.t_end_force is not None:
            keep &= self.t <= self.t_end_force + 1e-9
        return np.flatnonzero(keep)


def from_angles(t, angles: dict[str, np.ndarray], forces=(), *, source: str = "angles") -> Measurements:
    """Measurements from angle columns ({"theta1": (n,), ...}, any subset)."""
    t = np.asarray(t, float)
    ang = np.full((t.size, 3), np.nan)
    avail = []
    for k, c in enumerate(ANGLE_COLUMNS):
        avail.append(c in angles)
        if c in angles:
            ang[:, k] = angles[c]
    return Measurements(t, ang, (avail[0], avail[1], avail[2]), source, tuple(forces))


def from_markers(t, markers: dict[str, np.ndarray], chair, forces=(), *, source: str = "markers",
                 **extra) -> Measurements:
    """Measurements from knee, hip and shoulder positions ({name: (n, 2)} m, chair frame)."""
    from ..model.markers import angles_from_markers
    pts = {nm: np.asarray(markers[nm], float) for nm in BODY_MARKERS}
    ang = angles_from_markers(pts["knee"], pts["hip"], pts["shoulder"], chair)
    return Measurements(np.asarray(t, float), ang, (True, True, True), source, tuple(forces), pts, **extra)
