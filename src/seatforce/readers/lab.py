"""Lab recordings: C3D (ezc3d), and TRC / MOT / STO as OpenSim writes them.

A reader returns the recording in the lab's own frame and units converted to
SI (marker units from the file: C3D ``POINT:UNITS``, the TRC header's
``Units``); :func:`chair_markers` and :func:`chair_forces` map it to the
tables the rest of seatforce uses (``markers.csv`` and ``footrest.csv`` in
memory) with the trial's ``[lab]`` table (:class:`seatforce.readers.config.LabMap`).

Every malformed file, unknown label or channel gives one :class:`TrialError`
naming the file and the label or channel.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .csv import Table

from ..errors import TrialError


LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "millimeters": 1e-3, "meters": 1.0}
FORCE_UNITS = {"N": 1.0, "n": 1.0, "kN": 1e3}


@dataclass(frozen=True)
class Signals:
    """Channels sampled at one clock: ``t`` (n,) s, ``values[label]`` (n,) in SI
    units (``units[label]`` as the file gave it, '' when it gives none)."""

    path: str
    t: np.ndarray
    values: dict[str, np.ndarray]
    units: dict[str, str]

    def get(self, label: str, *, what: str = "channel") -> np.ndarray:
        """A channel by label; a leading '-' negates it."""
        sign, name = (-1.0, label[1:]) if label.startswith("-") else (1.0, label)
        if name not in self.values:
            known = ", ".join(list(self.values)[:20])
            raise TrialError(f"{self.path}: {what} {name!r}", f"not in the file (it has: {known})")
        return sign * self.values[name]


@dataclass(frozen=True)
class LabRecording:
    """A lab recording: markers (label -> (n, 3) m, lab frame, NaN = missing)
    at ``t_markers``, and analog channels at their own rate (or None)."""

    path: str
    t_markers: np.ndarray
    markers: dict[str, np.ndarray]
    analog: Signals | None

    def marker(self, label: str) -> np.ndarray:
        if label not in self.markers:
            known = ", ".join(list(self.markers)[:30])
            raise TrialError(f"{self.path}: marker {label!r}", f"not in the file (it has: {known})")
        return self.markers[label]


# ---------------------------------------------------------------- C3D

def _c3d_param(c, group, name, path, *, required=True):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        if required:
            raise TrialError(f"{path}: parameter {group}:{name}", "missing") from None
        return None


def read_c3d(path, *, platforms=()) -> LabRecording:
    """Read a C3D file with ezc3d: markers (POINT, units from POINT:UNITS,
    residual < 0 = missing) and analog channels (ANALOG, their own rate, units
    from ANALOG:UNITS).  Time zero is the first frame of both.

    platforms : force platform numbers (1-based) to extract with ezc3d
        (FORCE_PLATFORM parameters): each adds the channels ``FP<n>.Fx, .Fy,
        .Fz`` (N, the force on the plate, lab axes) and ``FP<n>.Cx, .Cy, .Cz``
        (m, its centre of pressure, lab coordinates) at the analog rate.
    """
    path = Path(path)
    if not path.is_file():
        raise TrialError(path, "no such file")
    try:
        import ezc3d
    except ImportError:  # pragma: no cover - ezc3d is in the [lab] extra
        raise TrialError(path, "reading C3D needs ezc3d (pip install 'seatforce[lab]')") from None
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:   # ezc3d raises RuntimeError/IOError of several kinds on a bad file
        raise TrialError(path, f"not a readable C3D file ({exc})") from None
    labels = [str(s).strip() for s in _c3d_param(c, "POINT", "LABELS", path)]
    pts = np.asarray(c["data"]["points"], float)
    rate = _c3d_param(c, "POINT", "RATE", path)
    if not len(rate) or not rate[0] > 0:
        raise TrialError(f"{path}: parameter POINT:RATE", f"must be > 0, got {list(rate)}")
    rate = float(rate[0])
    units = _c3d_param(c, "POINT", "UNITS", path, required=False)
    unit = str(units[0]).strip() if units is not None and len(units) else ""
    if labels and unit not in LENGTH_UNITS:
        raise TrialError(f"{path}: parameter POINT:UNITS", f"unknown length unit {unit!r} (expected mm, cm or m)")
    scale = LENGTH_UNITS.get(unit, 1.0)
    n = pts.shape[2]
    res = c["data"].get("meta_points", {}).get("residuals")
    markers = {}
    for j, lab in enumerate(labels):
        p = pts[:3, j, :].T * scale
        if res is not None:
            p[np.asarray(res)[0, j, :] < 0] = np.nan
        markers[lab] = p
    announced = _header_frames(path)
    if announced is not None and announced != n:
        raise TrialError(path, f"truncated or inconsistent: its header announces {announced} frames, "
                         f"the file holds {n}")
    t_m = np.arange(n) / rate
    analog = None
    an = np.asarray(c["data"]["analogs"], float)
    if an.size:
        a_labels = [str(s).strip() for s in _c3d_param(c, "ANALOG", "LABELS", path)]
        a_rate = float(_c3d_param(c, "ANALOG", "RATE", path)[0])
        a_units = list(_c3d_param(c, "ANALOG", "UNITS", path, required=False) or [])
        a_units = [str(u).strip() for u in a_units] + [""] * (len(a_labels) - len(a_units))
        vals = {lab: an[0, j, :].copy() for j, lab in enumerate(a_labels)}
        units = dict(zip(a_labels, a_units))
        if platforms:
            _add_platforms(ezc3d, path, sorted(set(platforms)), vals, units)
        analog = Signals(str(path), np.arange(an.shape[2]) / a_rate, vals, units)
    elif platforms:
        raise TrialError(f"{path}: force platform {min(platforms)}", "the file has no analog channels")
    return LabRecording(str(path), t_m, markers, analog)


def _add_platforms(ezc3d, path, numbers, vals, units) -> None:
    try:
        plates = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"]
    except Exception as exc:   # ezc3d raises ValueError/RuntimeError on inconsistent FORCE_PLATFORM parameters
        raise TrialError(f"{path}: FORCE_PLATFORM", f"cannot read the force platforms ({exc})") from None
    for n in numbers:
        if n > len(plates):
            raise TrialError(f"{path}: force platform {n}", f"not in the file (it has {len(plates)})")
        pf = plates[n - 1]
        fu, pu = str(pf["unit_force"]).strip(), str(pf["unit_position"]).strip()
        if fu not in FORCE_UNITS:
            raise TrialError(f"{path}: force platform {n}", f"force unit {fu!r} is not N")
        if pu not in LENGTH_UNITS:
            raise TrialError(f"{path}: force platform {n}", f"unknown length unit {pu!r} (expected mm or m)")
        F = np.asarray(pf["force"], float) * FORCE_UNITS[fu]
        C = np.asarray(pf["center_of_pressure"], float) * LENGTH_UNITS[pu]
        for k, a in enumerate("xyz"):
            vals[f"FP{n}.F{a}"], units[f"FP{n}.F{a}"] = F[k], "N"
            vals[f"FP{n}.C{a}"], units[f"FP{n}.C{a}"] = C[k], "m"


def _header_frames(path) -> int | None:
    """The frame count a C3D header announces (words 4-5: first and last
    frame, in the processor's byte order), or None where it cannot say (more
    than 65535 frames)."""
    import struct
    with open(path, "rb") as fh:
        head = fh.read(10)
        if len(head) < 10 or head[0] < 2:
            return None
        fh.seek((head[0] - 1) * 512 + 3)
        proc = fh.read(1)
    order = ">" if proc == b"\x56" else "<"     # 86: MIPS (big-endian); 84 Intel, 85 DEC: little-endian
    first, last = struct.unpack(order + "HH", head[6:10])
    if last >= 65535 or last < first:
        return None
    return last - first + 1


# ---------------------------------------------------------------- TRC

def _float(field: str, where: str) -> float:
    s = field.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    try:
        v = float(s)
    except ValueError:
        raise TrialError(where, f"not a number: {s!r}") from None
    if math.isinf(v):
        raise TrialError(where, f"not a finite number: {s!r}")
    return v


def _text(path) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise TrialError(path, "no such file")
    try:
        return path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError:
        raise TrialError(path, "not a UTF-8 text file") from None


def _check_time(t, where, lines):
    """Time present and strictly increasing; ``lines``: the file line of each row."""
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise TrialError(f"{where}: line {lines[i]}", "missing time")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = bad[0] + 1
        raise TrialError(f"{where}: line {lines[i]}", f"time not strictly increasing ({t[i]:g} after {t[i - 1]:g})")


def read_trc(path) -> LabRecording:
    """Read a TRC marker file (OpenSim's / Motion Analysis' layout: tab-separated,
    five header lines, marker names on line 4 every third column, units in
    the header's ``Units``)."""
    where = str(path)
    lines = _text(path)
    if len(lines) < 6:
        raise TrialError(where, "too short for a TRC file (five header lines and data rows)")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    head = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    unit = head.get("Units")
    if unit is None:
        raise TrialError(f"{where}: line 2", "no 'Units' in the TRC header")
    if unit not in LENGTH_UNITS:
        raise TrialError(f"{where}: line 3, Units", f"unknown length unit {unit!r} (expected mm, cm or m)")
    names = lines[3].split("\t")
    if len(names) < 3 or names[0].strip() != "Frame#" or names[1].strip() != "Time":
        raise TrialError(f"{where}: line 4", "expected 'Frame#<tab>Time<tab>marker names'")
    labels = []
    for k in range(2, len(names), 3):
        nm = names[k].strip()
        if nm:
            labels.append((nm, k))
    if not labels:
        raise TrialError(f"{where}: line 4", "no marker names")
    rows = [(i + 1, ln) for i, ln in enumerate(lines) if i >= 5 and ln.strip()]
    if not rows:
        raise TrialError(where, "no data rows")
    width = 2 + 3 * len(labels)
    data = np.full((len(rows), width), np.nan)
    for r, (line, ln) in enumerate(rows):
        f = ln.split("\t")
        if len(f) < 2 or len(f) > width + 1:
            raise TrialError(f"{where}: line {line}", f"has {len(f)} fields, expected {width}")
        for c, s in enumerate(f[:width]):
            data[r, c] = _float(s, f"{where}: line {line}, column {c + 1}")
    t = data[:, 1]
    _check_time(t, where, [ln for ln, _ in rows])
    scale = LENGTH_UNITS[unit]
    markers = {}
    for j, (nm, col) in enumerate(labels):
        markers[nm] = data[:, 2 + 3 * j:5 + 3 * j] * scale
    return LabRecording(where, t, markers, None)


# ---------------------------------------------------------------- MOT / STO

@dataclass(frozen=True)
class Storage:
    """An OpenSim .mot/.sto file: header ``metadata``, ``labels`` (first: time)
    and ``data`` (n, len(labels))."""

    path: str
    metadata: dict[str, str]
    labels: tuple[str, ...]
    data: np.ndarray

    def signals(self) -> Signals:
        t = self.data[:, 0]
        return Signals(self.path, t, {lab: self.data[:, j] for j, lab in enumerate(self.labels) if j},
                       {lab: "" for lab in self.labels[1:]})


def read_storage(path) -> Storage:
    """Read an OpenSim .mot or .sto file: header lines (``key=value``) up to
    ``endheader``, a line of tab-separated column labels starting with
    ``time``, then numbers."""
    where = str(path)
    lines = _text(path)
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise TrialError(where, "no 'endheader' line (not an OpenSim .mot/.sto file)") from None
    meta = {}
    for ln in lines[:end]:
        if "=" in ln:
            k, v = ln.split("=", 1)
            meta[k.strip()] = v.strip()
    if end + 1 >= len(lines):
        raise TrialError(where, "no column labels after 'endheader'")
    labels = tuple(s.strip() for s in lines[end + 1].split("\t") if s.strip()) if "\t" in lines[end + 1] \
        else tuple(lines[end + 1].split())
    if not labels or labels[0].lower() != "time":
        raise TrialError(f"{where}: line {end + 2}", f"the first column must be 'time', got {labels[:1]}")
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise TrialError(f"{where}: line {end + 2}", f"column {dup!r} appears twice")
    rows, where_rows = [], []
    for i in range(end + 2, len(lines)):
        ln = lines[i]
        if not ln.strip():
            continue
        where_rows.append(i + 1)
        f = ln.split("\t") if "\t" in ln else ln.split()
        if len(f) != len(labels):
            raise TrialError(f"{where}: line {i + 1}", f"has {len(f)} fields, the header has {len(labels)}")
        rows.append([_float(s, f"{where}: line {i + 1}, column {labels[c]}") for c, s in enumerate(f)])
    if not rows:
        raise TrialError(where, "no data rows")
    data = np.array(rows)
    _check_time(data[:, 0], where, where_rows)
    return Storage(where, meta, labels, data)


def read_lab_files(d, where: str, files: dict, lab=None) -> tuple[LabRecording | None, Signals | None]:
    """The C3D (or TRC) and the MOT that ``[data]`` names, relative to the
    trial folder ``d``: (recording or None, MOT signals or None); the force
    platforms ``lab`` (a LabMap) names are extracted from the C3D."""
    def named(key):
        if files.get(key) is None:
            return None
        p = Path(d) / files[key]
        if not p.is_file():
            raise TrialError(f"{where}: [data] {key}", f"no such file {p}")
        return p

    plates = [fm.plate for fm in (lab.forces.values() if lab is not None else ()) if fm.plate is not None]
    if plates and files.get("c3d") is None:
        raise TrialError(f"{where}: [lab] plate", "force platforms are read from a C3D file ([data] c3d)")
    rec = None
    if (p := named("c3d")) is not None:
        rec = read_c3d(p, platforms=plates)
    elif (p := named("trc")) is not None:
        rec = read_trc(p)
    storage = read_storage(p).signals() if (p := named("mot")) is not None else None
    return rec, storage


# ---------------------------------------------------------------- to the chair frame

def lab_to_plane(p, lab, origin) -> np.ndarray:
    """Lab points (..., 3) -> sagittal-plane coordinates (..., 2):
    (forward, up) components of p - origin (m)."""
    d = np.asarray(p, float) - origin
    f = lab.forward_sign * d[..., lab.forward_axis]
    u = lab.up_sign * d[..., lab.up_axis]
    return np.stack([f, u], -1)


def lab_vector_to_plane(v, lab) -> np.ndarray:
    """Lab vectors (..., 3) -> (forward, up) components (..., 2)."""
    return lab_to_plane(v, lab, 0.0)


def origin_of(rec: LabRecording, lab) -> np.ndarray:
    """The origin in lab coordinates, (3,) m: given, or a marker's median position."""
    if isinstance(lab.origin, str):
        p = rec.marker(lab.origin)
        if not np.isfinite(p).all(1).any():
            raise TrialError(f"{rec.path}: marker {lab.origin!r}", "never seen: cannot place the origin")
        return np.nanmedian(p, 0)
    return np.asarray(lab.origin, float)


def chair_markers(rec: LabRecording, lab, roles) -> Table:
    """markers.csv in memory: ``<role>_x, <role>_y`` in the chair frame of
    MODEL.md section 1 (origin B, +x from the footrest towards the seat back:
    the person faces -x, so chair x = -forward, y = up)."""
    o = origin_of(rec, lab)
    cols = {"time": rec.t_markers}
    for role in roles:
        xy = lab_to_plane(rec.marker(lab.markers[role]), lab, o)
        cols[f"{role}_x"], cols[f"{role}_y"] = -xy[:, 0], xy[:, 1]
    return Table(rec.path, cols)


def sts_markers(rec: LabRecording, lab, roles, origin) -> dict[str, np.ndarray]:
    """Marker positions (role -> (n, 2) m) in the sit-to-stand frame of MODEL.md
    section 2 (the person faces +x: x = forward, y = up, origin given)."""
    return {role: lab_to_plane(rec.marker(lab.markers[role]), lab, origin) for role in roles}


def _source(rec: LabRecording | None, storage: Signals | None, path_hint: str) -> Signals:
    if storage is not None:
        return storage
    if rec is None or rec.analog is None:
        raise TrialError(path_hint, "no analog channels to take the forces from")
    return rec.analog


def force_channel(sig: Signals, label: str) -> np.ndarray:
    v = sig.get(label)
    name = label.lstrip("-")
    unit = sig.units.get(name, "")
    if unit and unit not in FORCE_UNITS:
        raise TrialError(f"{sig.path}: channel {name!r}", f"unit {unit!r} is not a force (expected N)")
    return v * FORCE_UNITS.get(unit, 1.0)


def force_in_plane(sig: Signals, fmap, lab) -> np.ndarray:
    """The force on the body, (k, 2) (forward, up) components, N, from a
    ``force = [x, y, z]`` channel triple (lab axes)."""
    vec = np.stack([force_channel(sig, ch) for ch in fmap.force], 1)
    return lab_vector_to_plane(vec, lab)


def cop_in_plane(sig: Signals, fmap, lab, origin) -> np.ndarray:
    """Centre of pressure (k, 2), (forward, up) from the origin, m, from a
    ``cop = [x, y, z]`` channel triple (lab coordinates, metres)."""
    p = np.stack([sig.get(ch) for ch in fmap.cop], 1)
    return lab_to_plane(p, lab, origin)


def chair_forces(rec: LabRecording | None, storage: Signals | None, lab, footrest_deg: float) -> Table:
    """footrest.csv in memory, ``time,F_aN[,F_aT]`` (N), from the channels
    ``[lab] footrest`` names: F_aN (and F_aT) directly, or the force vector on
    the foot in lab axes, resolved along the footrest (MODEL.md: F_ax = F_aN
    sin th_f + F_aT cos th_f, F_ay = F_aN cos th_f - F_aT sin th_f)."""
    fmap = lab.forces["footrest"]
    sig = _source(rec, storage, lab.where)
    cols = {"time": sig.t}
    if fmap.force is not None:
        fu = force_in_plane(sig, fmap, lab)
        Fx, Fy = -fu[:, 0], fu[:, 1]           # chair x = -forward
        s, c = math.sin(footrest_deg), math.cos(footrest_deg)
        cols["F_aN"] = Fx * s + Fy * c
        cols["F_aT"] = Fx * c - Fy * s
    else:
        cols["F_aN"] = force_channel(sig, fmap.F_aN)
        if fmap.F_aT is not None:
            cols["F_aT"] = force_channel(sig, fmap.F_aT)
    return Table(sig.path, cols)
