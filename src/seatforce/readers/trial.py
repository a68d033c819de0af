"""A trial directory (FORMATS.md, "A trial: a directory")."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from .config import TrialConfig, load_config
from .csv import Table, check_metres, check_newtons, check_radians, read_table

from ..errors import TrialError


ANGLE_COLUMNS = ("theta1", "theta2", "theta3")
BODY_MARKERS = ("knee", "hip", "shoulder")
_MARKER_COL = re.compile(r"^(?P<name>[A-Za-z][A-Za-z0-9]*)_(?P<axis>[xyuv])$")
VIDEO_NAMES = ("video.avi", "video.mp4", "video.mkv", "video.mov")


@dataclass(frozen=True)
class Trial:
    """A validated trial: its configuration and whichever data files it has."""

    directory: str
    config: TrialConfig
    angles: Table | None
    markers: Table | None
    footrest: Table | None
    video: str | None
    forceplate_log: str | None
    seatback: Table | None = None       # seatback.csv: time,F_CN
    seat: Table | None = None           # seat.csv: time,F_BN

    @property
    def kinematic_source(self) -> str:
        return "angles" if self.angles is not None else "markers" if self.markers is not None else "video"

    @property
    def name(self) -> str:
        return self.config.name


def read_angles(path) -> Table:
    t = read_table(path, allowed=lambda h: h in ANGLE_COLUMNS, what="theta1, theta2, theta3")
    if not any(t.has(c) for c in ANGLE_COLUMNS):
        raise TrialError(f"{path}: row 1", "no angle column (theta1, theta2 or theta3)")
    check_radians(t, ANGLE_COLUMNS)
    return t


def read_markers(path) -> Table:
    t = read_table(path, allowed=lambda h: _MARKER_COL.match(h) is not None,
                   what="<marker>_x, <marker>_y (and _u, _v pixel columns)")
    names = {}
    for h in t.columns:
        m = _MARKER_COL.match(h)
        if m:
            names.setdefault(m["name"], set()).add(m["axis"])
    for nm, axes in names.items():
        for a, b in (("x", "y"), ("u", "v")):
            if (a in axes) != (b in axes):
                missing = b if a in axes else a
                raise TrialError(f"{path}: row 1", f"marker {nm!r} has no column {nm}_{missing}")
    for nm in BODY_MARKERS:
        if not (t.has(f"{nm}_x") and t.has(f"{nm}_y")):
            raise TrialError(f"{path}: row 1", f"missing columns {nm}_x,{nm}_y")
    check_metres(t, [h for h in t.columns if h.endswith(("_x", "_y"))])
    return t


FORCE_FILES = {"footrest": (("F_aN",), ("F_aT",)), "seatback": (("F_CN",), ()), "seat": (("F_BN",), ())}
"""[data] key -> (required, optional) force columns of each force file (FORMATS.md)."""


def read_forces(path, key: str) -> Table:
    """A force file of FORCE_FILES: footrest.csv (time,F_aN[,F_aT]), seatback.csv
    (time,F_CN) or seat.csv (time,F_BN)."""
    need, extra = FORCE_FILES[key]
    cols = need + extra
    t = read_table(path, allowed=lambda h: h in cols, required=need, what=", ".join(cols))
    check_newtons(t, cols)
    return t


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


def lab_tables(d: Path, cfg: TrialConfig) -> tuple[Table | None, Table | None]:
    """markers.csv and footrest.csv in memory from the C3D, or the TRC and MOT,
    that ``[data]`` names, mapped by ``[lab]`` (None where there is none)."""
    lab, files = cfg.lab, cfg.files
    if lab is None:
        return None, None
    from .lab import chair_forces, chair_markers, read_lab_files
    rec, storage = read_lab_files(d, cfg.path, files, lab)
    markers = chair_markers(rec, lab, BODY_MARKERS) if rec is not None else None
    force = None
    if "footrest" in lab.forces:
        force = chair_forces(rec, storage, lab, cfg.chair.footrest)
    return markers, force


def load_trial(directory) -> Trial:
    """Read and validate a trial directory; raises TrialError."""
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
    lab_markers, lab_force = lab_tables(d, cfg)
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
    return Trial(str(d), cfg, angles, markers, footrest, video, None if log is None else str(log), seatback, seat)
