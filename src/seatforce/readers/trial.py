"""A trial directory (FORMATS.md, "A trial: a directory"): its files read and
validated (:class:`TrialFolder`), then gathered into measurements on one
clock (:meth:`TrialFolder.measurements`: a video is tracked and a CAN log
decoded there)."""
from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import TrialError
from .config import TrialConfig, load_config
from .csv import Table, check_metres, check_newtons, check_radians, read_table
from .measurements import ANGLE_COLUMNS, BODY_MARKERS, ForceSamples, Measurements, from_angles, from_markers

if TYPE_CHECKING:
    from .lab import LabTrial

_MARKER_COL = re.compile(r"^(?P<name>[A-Za-z][A-Za-z0-9]*)_(?P<axis>[xyuv])$")
VIDEO_NAMES = ("video.avi", "video.mp4", "video.mkv", "video.mov")


@dataclass(frozen=True)
class TrialFolder:
    """A trial directory's validated configuration and whichever data files it has
    (tables read and checked; a video and a CAN log only located)."""

    directory: str
    config: TrialConfig
    angles: Table | None
    markers: Table | None
    footrest: Table | None
    video: str | None
    forceplate_log: str | None
    seatback: Table | None = None       # seatback.csv: time,F_CN
    seat: Table | None = None           # seat.csv: time,F_BN
    lab: "LabTrial | None" = None       # what a C3D / TRC / MOT recording said (notes, spans, events)

    @property
    def kinematic_source(self) -> str:
        return "angles" if self.angles is not None else "markers" if self.markers is not None else "video"

    @property
    def name(self) -> str:
        return self.config.name

    def inputs(self) -> list[Path]:
        """Every file a run on this trial may read (an output must be none of them)."""
        d = Path(self.directory)
        files = [d / "trial.toml", *(d / v for v in self.config.files.values() if isinstance(v, str) and v),
                 *(d / nm for nm in VIDEO_NAMES)]
        files += [Path(p) for p in (self.video, self.forceplate_log) if p]
        fp = self.config.forceplate
        if fp is not None and fp.dbc:
            files.append(d / fp.dbc)
        return files

    def measurements(self, *, progress: bool = False) -> Measurements:
        """Kinematics and forces on one clock: angles.csv, else markers.csv
        (or a lab file), else the video (tracked here); F_aN (and F_aT) from
        footrest.csv, else forceplate.log (with the quantities [forceplate]
        signals maps); F_CN from seatback.csv, F_BN from seat.csv.  What a lab
        recording's reader said (its span, matched names, unloaded plate
        samples) is in the notes."""
        meas = self._measurements(progress)
        if self.lab is not None:
            meas = replace(meas, notes=meas.notes + tuple(self.lab.notes), events=tuple(self.lab.events),
                           span=self.lab.span)
        return meas

    def _measurements(self, progress: bool) -> Measurements:
        forces, extra = self._forces()
        if self.angles is not None:
            tab = self.angles
            return from_angles(tab.time, {c: tab.columns[c] for c in ANGLE_COLUMNS if tab.has(c)}, forces)
        cfg = self.config
        if self.markers is not None:
            tab = self.markers
            pts = {nm: _xy(tab.columns, nm) for nm in BODY_MARKERS}
            return from_markers(tab.time, pts, cfg.chair, forces, source="markers", **extra)
        from .video import markers_columns, track_video
        res, fps, _ = track_video(self.video, cfg, progress=progress)
        cols = markers_columns(res, fps)
        missing = 0
        if res.frames_declared is not None and res.frames_declared > res.led_brightness.size:
            missing = int(res.frames_declared - res.led_brightness.size)
        pts = {nm: _xy(cols, nm) for nm in BODY_MARKERS}
        return from_markers(cols["time"], pts, cfg.chair, forces, source="video", video_frames_missing=missing,
                            **extra)

    def _forces(self) -> tuple[list[ForceSamples], dict]:
        cfg = self.config
        forces, extra = [], {}
        if self.footrest is not None:
            forces += [ForceSamples(q, self.footrest.time, self.footrest.columns[q])
                       for q in ("F_aN", "F_aT") if self.footrest.has(q)]
        elif self.forceplate_log is not None:
            from .forceplate import decode_forceplate, mapped_quantities
            if cfg.forceplate is None:
                raise TrialError(cfg.path, "missing section [forceplate] (needed to decode forceplate.log)")
            plate = decode_forceplate(self.forceplate_log, cfg.forceplate, trial_dir=self.directory)
            forces.append(ForceSamples("F_aN", plate.t, plate.F_aN))
            forces += [ForceSamples(q, plate.t, v) for q, v in mapped_quantities(plate, cfg.forceplate).items()]
            extra["plate"] = plate
        for tab, q in ((self.seatback, "F_CN"), (self.seat, "F_BN")):
            if tab is not None:
                forces.append(ForceSamples(q, tab.time, tab.columns[q]))
        return forces, extra


def _xy(cols, name: str):
    import numpy as np
    return np.stack([cols[f"{name}_x"], cols[f"{name}_y"]], 1)


def check_angles(t: Table) -> Table:
    """An angles table: at least one of theta1..3, in radians."""
    if not any(t.has(c) for c in ANGLE_COLUMNS):
        raise TrialError(f"{t.path}: row 1", "no angle column (theta1, theta2 or theta3)")
    check_radians(t, ANGLE_COLUMNS)
    return t


def read_angles(path) -> Table:
    return check_angles(read_table(path, allowed=lambda h: h in ANGLE_COLUMNS, what="theta1, theta2, theta3"))


def check_markers(t: Table) -> Table:
    """A markers table: x and y of knee, hip and shoulder (more markers allowed; pixel u, v in pairs), in metres."""
    names: dict[str, set] = {}
    for h in t.columns:
        m = _MARKER_COL.match(h)
        if m:
            names.setdefault(m["name"], set()).add(m["axis"])
    for nm, axes in names.items():
        for a, b in (("x", "y"), ("u", "v")):
            if (a in axes) != (b in axes):
                missing = b if a in axes else a
                raise TrialError(f"{t.path}: row 1", f"marker {nm!r} has no column {nm}_{missing}")
    for nm in BODY_MARKERS:
        if not (t.has(f"{nm}_x") and t.has(f"{nm}_y")):
            raise TrialError(f"{t.path}: row 1", f"missing columns {nm}_x,{nm}_y")
    check_metres(t, [h for h in t.columns if h.endswith(("_x", "_y"))])
    return t


def read_markers(path) -> Table:
    return check_markers(read_table(path, allowed=lambda h: _MARKER_COL.match(h) is not None,
                                    what="<marker>_x, <marker>_y (and _u, _v pixel columns)"))


FORCE_FILES = {"footrest": (("F_aN",), ("F_aT",)), "seatback": (("F_CN",), ()), "seat": (("F_BN",), ())}
"""[data] key -> (required, optional) force columns of each force file (FORMATS.md)."""


def check_forces(t: Table, key: str) -> Table:
    """A force table of FORCE_FILES ``key``: its required columns, plausible newtons."""
    need, extra = FORCE_FILES[key]
    for c in need:
        if not t.has(c):
            raise TrialError(f"{t.path}: row 1", f"missing column {c!r}")
    check_newtons(t, need + extra)
    return t


def read_forces(path, key: str) -> Table:
    """A force file of FORCE_FILES: footrest.csv (time,F_aN[,F_aT]), seatback.csv
    (time,F_CN) or seat.csv (time,F_BN)."""
    need, extra = FORCE_FILES[key]
    cols = need + extra
    return check_forces(read_table(path, allowed=lambda h: h in cols, required=need, what=", ".join(cols)), key)


def read_footrest(path) -> Table:
    return read_forces(path, "footrest")


def _optional_forces(d: Path, cfg: TrialConfig, key: str) -> Table | None:
    """seatback.csv / seat.csv if present; a name given in [data] must exist."""
    p = d / cfg.files[key]
    if p.exists():
        return read_forces(p, key)
    if cfg.files[key] != f"{key}.csv":
        raise TrialError(f"{cfg.path}: [data] {key}", f"no such file {p}")
    return None


def lab_tables(d: Path, cfg: TrialConfig):
    """The C3D, or the TRC and MOT, that ``[data]`` names, mapped by ``[lab]``
    (:class:`seatforce.readers.lab.LabTrial`: markers.csv and footrest.csv in
    memory, the recording's notes, spans and events), or None without ``[lab]``."""
    if cfg.lab is None:
        return None
    from .lab import read_lab_trial
    return read_lab_trial(d, cfg, BODY_MARKERS)


def read_folder(directory) -> TrialFolder:
    """Read and validate a trial directory's configuration and tables; raises TrialError."""
    d = Path(directory)
    if not d.exists():
        raise TrialError(d, "no such trial directory")
    if not d.is_dir():
        raise TrialError(d, "not a directory (a trial is a directory holding trial.toml)")
    cfg = load_config(d / "trial.toml")
    files = cfg.files

    def present(key):
        p = d / files[key]
        return p if p.exists() else None

    angles = markers = footrest = None
    lab = lab_tables(d, cfg)
    lab_markers, lab_force = (lab.markers, lab.footrest) if lab is not None else (None, None)
    if lab_markers is not None:       # a C3D or TRC named in [data] is what the user asked for
        markers = lab_markers
    elif (p := present("angles")) is not None:
        angles = read_angles(p)
    elif (p := present("markers")) is not None:
        markers = read_markers(p)
    if lab_force is not None:
        footrest = lab_force
    elif (p := present("footrest")) is not None:
        footrest = read_footrest(p)
    seatback, seat = (_optional_forces(d, cfg, k) for k in ("seatback", "seat"))
    video = None
    if files.get("video"):
        vp = d / files["video"]
        if not vp.exists():
            raise TrialError(f"{cfg.path}: [data] video", f"no such file {vp}")
        video = str(vp)
    else:
        for nm in VIDEO_NAMES:
            if (d / nm).exists():
                video = str(d / nm)
                break
    log = present("forceplate")
    if angles is None and markers is None and video is None:
        raise TrialError(d, f"no kinematics: none of {files['angles']}, {files['markers']}, a lab file or a video")
    return TrialFolder(str(d), cfg, angles, markers, footrest, video, None if log is None else str(log),
                       seatback, seat, lab)
