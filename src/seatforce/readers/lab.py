"""Lab recordings: C3D (any capture system), TRC and MOT / STO as OpenSim
writes them, read into one :class:`LabRecording` in the lab's own frame,
in SI units.

- Markers: C3D ``POINT`` (units from ``POINT:UNITS``; a sample whose
  residual word is negative, or that is not finite, is missing), TRC columns
  (units from the header's ``Units``).  A sample outside a marker's visible
  span is missing: nothing is filled in here, and :meth:`LabRecording.visibility`
  says where each marker is seen (first and last time, gaps).
- Model outputs that Nexus stores as points (``POINT:ANGLES``, ``FORCES``,
  ``MOMENTS``, ``POWERS``, ``SCALARS`` and the other ``POINT:TYPE_GROUPS``
  but ``MODELED_MARKERS``) are not markers: :attr:`LabRecording.outputs`.
- Labels: ``POINT:LABELS`` then ``LABELS2``, ``LABELS3``, ... (likewise
  ``ANALOG:LABELS``, ``UNITS``, ``SCALE``, ``OFFSET``); only the first
  ``POINT:USED`` label points; a label given twice is refused when mapped
  unless ``[lab] duplicates`` says which occurrence to take; a name without
  its subject prefix (``RANK`` for ``Derrick:RANK``) is matched when unique
  (and said).
- Force platforms: :mod:`seatforce.readers.platforms` (the force on the
  body, lab axes, CoP, free moment; empty while unloaded).
- Events: C3D ``EVENT`` group, as (context, label, time_s) on the
  recording's clock (0 at the first stored frame: the file's time minus
  (first frame - 1) / rate).

:func:`chair_markers`, :func:`chair_forces`, :func:`sts_markers` and
:func:`read_lab_trial` map a recording to the tables the rest of seatforce
uses with the trial's ``[lab]`` table (:class:`seatforce.readers.config.LabMap`).
Every malformed file, unknown label or implausible value gives one
:class:`TrialError` naming the file, the C3D parameter or line, and what was
expected; what a reader resolves on its own is said in ``warnings``.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import TrialError
from .csv import Table, check_newtons
from .files import input_kind
from .platforms import UNLOADED_N, PlatformReading
from .signals import Signals, nearest
from .trc import StorageFile, TrcFile, read_storage_file, read_trc_file
from .units import LENGTH_UNITS, force_factor, is_voltage, length_factor

__all__ = ["LENGTH_UNITS", "UNLOADED_N", "Event", "Visibility", "Signals", "LabRecording", "read_c3d",
           "read_trc", "read_storage", "read_lab_files", "read_lab_trial", "chair_markers", "chair_forces",
           "sts_markers", "map_markers"]

Storage = StorageFile
"""An OpenSim .mot/.sto file (``metadata``, ``labels``, ``data``, ``signals()``)."""

MAX_FORCE_N = 5e4
"""A force beyond this (N) on a person is a unit or data slip, not a measurement."""
MAX_LAB_M = 50.0
"""A marker farther than this (m) from the lab's origin is a unit slip (millimetres read as metres)."""
MAX_GAP_S = 0.5
"""A mapped marker missing for longer than this (s) inside the analysed span is refused, not bridged."""
MIN_SEGMENT_M = 0.02
"""Every mapped segment shorter than this (median, m) is a unit slip (metres read as millimetres)."""
OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")
"""POINT groups of model outputs when a file names no POINT:TYPE_GROUPS."""


class Event(NamedTuple):
    """A C3D event: ``context`` (EVENT:CONTEXTS, e.g. "Left"), ``label``
    (EVENT:LABELS, e.g. "Foot Strike"), ``time_s`` on the recording's clock."""

    context: str
    label: str
    time_s: float


@dataclass(frozen=True)
class Visibility:
    """Where a marker is seen: ``first_s`` / ``last_s`` the first and last
    sample with a position (s, recording clock; None if never seen);
    ``seen`` samples with a position; ``gaps`` runs of missing samples
    between first and last, ``missing`` samples in them, ``longest_gap_s``
    the longest run's duration (samples x frame interval)."""

    label: str
    first_s: float | None
    last_s: float | None
    seen: int
    gaps: int
    missing: int
    longest_gap_s: float


def visibility(label: str, t: np.ndarray, p: np.ndarray) -> Visibility:
    """The :class:`Visibility` of one marker's samples ``p`` (n, 3) at ``t`` (n,)."""
    seen = np.isfinite(p).all(1)
    idx = np.flatnonzero(seen)
    if not idx.size:
        return Visibility(label, None, None, 0, 0, 0, 0.0)
    inside = ~seen[idx[0]:idx[-1] + 1]
    edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    longest = int((stops - starts).max()) if starts.size else 0
    return Visibility(label, float(t[idx[0]]), float(t[idx[-1]]), int(idx.size), int(starts.size),
                      int(inside.sum()), longest * dt)


class Found(NamedTuple):
    """A marker found by name: its ``label`` in the file, ``points`` (n, 3)
    m, and a ``note`` saying how it was matched (None for an exact label)."""

    label: str
    points: np.ndarray
    note: str | None


@dataclass(frozen=True)
class LabRecording:
    """A lab recording in the lab frame, SI units.

    markers : label -> (n, 3) m at ``t_markers`` (s, 0 at the first stored
        frame), NaN = missing; duplicates : label -> every occurrence of a
        label given more than once; outputs : model-output label -> its
        POINT group (not markers); beyond_used : labels past POINT:USED.
    analog : the analog channels at their own clock, or None.
    platforms : C3D force platform number -> its reading;
        platform_problems : number -> (where, problem) of one that cannot be read.
    events : C3D events, by time.  first_frame : the file's number of its
        first frame (C3D header word 4, TRC Frame#); rate_hz : marker rate;
        unit / unit_where : the length unit and where the file says it;
        system : who wrote it (MANUFACTURER, or the format).
    warnings : what the reader resolved on its own (said by the commands).
    """

    path: str
    t_markers: np.ndarray
    markers: dict[str, np.ndarray]
    analog: Signals | None
    system: str = ""
    first_frame: int = 1
    rate_hz: float = math.nan
    unit: str = ""
    unit_where: str = ""
    events: tuple[Event, ...] = ()
    duplicates: dict[str, tuple[np.ndarray, ...]] = field(default_factory=dict)
    outputs: dict[str, str] = field(default_factory=dict)
    beyond_used: tuple[str, ...] = ()
    platforms: dict[int, PlatformReading] = field(default_factory=dict)
    platform_problems: dict[int, tuple[str, str]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def find(self, name: str, *, take: int | None = None) -> Found:
        """A marker by the name ``[lab]`` gives (module docstring: duplicates,
        subject prefixes); TrialError naming the nearest markers otherwise."""
        if name in self.markers:
            return Found(name, self.markers[name], None)
        if name in self.duplicates:
            return self._occurrence(name, take)
        if name in self.outputs:
            raise TrialError(f"{self.path}: {name!r}", f"is a model output (POINT:{self.outputs[name]}), not a marker")
        known = list(self.markers) + list(self.duplicates)
        cands = [k for k in known if ":" in k and k.rsplit(":", 1)[1] == name]
        if len(cands) == 1:
            f = self.find(cands[0], take=take)
            note = f"marker {name!r} taken as {cands[0]!r} (subject prefix)"
            return Found(f.label, f.points, note if f.note is None else f"{note}; {f.note}")
        if len(cands) > 1:
            raise TrialError(f"{self.path}: marker {name!r}", f"matches {', '.join(cands)}: name one in full")
        if name in self.beyond_used:
            raise TrialError(f"{self.path}: marker {name!r}",
                             "is labelled beyond POINT:USED: the file stores no samples for it")
        hint = nearest(name, known, what="marker")
        outs = difflib.get_close_matches(name, list(self.outputs), n=2, cutoff=0.8)
        if outs:
            hint += "; model outputs, not markers: " + ", ".join(f"{o} (POINT:{self.outputs[o]})" for o in outs)
        raise TrialError(f"{self.path}: marker {name!r}", f"not in the file ({hint})")

    def _occurrence(self, name: str, take: int | None) -> Found:
        occ = self.duplicates[name]
        if take is None:
            raise TrialError(f"{self.path}: marker {name!r}", f"labels {len(occ)} points: say which one to take in "
                             f"[lab], e.g. duplicates = {{ \"{name}\" = 2 }} (1 to {len(occ)}, in file order)")
        if not 1 <= take <= len(occ):
            raise TrialError(f"{self.path}: marker {name!r}", f"[lab] duplicates asks for occurrence {take}, "
                             f"the file has {len(occ)}")
        return Found(name, occ[take - 1], f"marker {name!r}: occurrence {take} of {len(occ)} taken ([lab] duplicates)")

    def marker(self, label: str) -> np.ndarray:
        """A marker's samples (n, 3) m by name (see :meth:`find`)."""
        return self.find(label).points

    def visibility(self, label: str) -> Visibility:
        """Where the marker ``label`` (a name :meth:`find` accepts) is seen."""
        return visibility(label, self.t_markers, self.find(label).points)

    def platform(self, n: int) -> PlatformReading:
        """Force platform ``n`` (1-based); TrialError if absent or unreadable."""
        if n in self.platforms:
            return self.platforms[n]
        if n in self.platform_problems:
            raise TrialError(*self.platform_problems[n])
        raise TrialError(f"{self.path}: force platform {n}", f"not in the file (it has {len(self.platforms)})")


# ---------------------------------------------------------------- C3D

def read_c3d(path, *, platforms=()) -> LabRecording:
    """Read a C3D file (module docstring); ``platforms`` (numbers, 1-based)
    must be readable force platforms of the file."""
    from .c3d import read_c3d_file
    from .platforms import platform_specs, read_platform

    d = read_c3d_file(path)
    warnings = list(d.warnings)
    unit, scale = _point_unit(d)
    labels, beyond = _point_labels(d, warnings)
    outputs = _point_kinds(d, labels)
    columns = [(lab, _point_samples(d, j, scale)) for j, lab in enumerate(labels) if lab and lab not in outputs]
    markers, dups = split_duplicates(columns)
    specs, problems = platform_specs(d, scale) if "FORCE_PLATFORM" in d.params else ({}, {})
    plates = {n: read_platform(sp, d.analogs, d.analog_rate) for n, sp in specs.items()}
    n_scaled = min(d.numbers("ANALOG", "SCALE").size, d.numbers("ANALOG", "OFFSET").size)
    warnings += [f"{d.path}: force platform {n}: channels beyond ANALOG:SCALE / OFFSET ({n_scaled} values) read "
                 "with scale 1, offset 0" for n, sp in specs.items() if max(sp.channels) >= n_scaled]
    rec = LabRecording(str(path), np.arange(d.points.shape[0]) / d.rate, markers, _analog_signals(d, warnings),
                       _system(d), d.header.first_frame, d.rate, unit, "parameter POINT:UNITS",
                       _events(d, warnings), dups, outputs, beyond, plates, problems, tuple(warnings))
    for n in sorted(set(platforms)):
        rec.platform(n)
    return rec


def _point_unit(d) -> tuple[str, float]:
    units = d.strings("POINT", "UNITS")
    unit = units[0] if units else ""
    f = length_factor(unit)
    needs = d.points.shape[1] > 0 or (d.number("FORCE_PLATFORM", "USED") or 0) > 0
    if f is None and needs:
        got = f"unknown length unit {unit!r}" if unit else "missing"
        raise TrialError(f"{d.path}: parameter POINT:UNITS", f"{got} (expected mm, cm or m)")
    return unit, f or 1.0


def _point_labels(d, warnings: list[str]) -> tuple[list[str], tuple[str, ...]]:
    """The labels of the stored points (POINT:LABELS, LABELS2, ...; the
    first P for P points) and those beyond them."""
    labels = list(d.strings("POINT", "LABELS"))
    n = d.points.shape[1]
    if len(labels) < n:
        warnings.append(f"{d.path}: POINT:LABELS names {len(labels)} of the {n} points: "
                        f"points {len(labels) + 1} to {n} have no label and are not read")
    return labels[:n], tuple(labels[n:])


def _point_kinds(d, labels) -> dict[str, str]:
    """Model outputs among the labels: label -> its POINT group (ANGLES, ...)."""
    tg = d.strings("POINT", "TYPE_GROUPS")
    groups = [g for g in tg[0::2] if g.upper() != "MODELED_MARKERS"] if tg else list(OUTPUT_GROUPS)
    kinds = {}
    for g in groups:
        for lab in d.strings("POINT", g.upper()):
            kinds.setdefault(lab, g.upper())
    return {lab: kinds[lab] for lab in labels if lab in kinds}


def _point_samples(d, j: int, scale: float) -> np.ndarray:
    p = d.points[:, j, :3] * scale
    bad = (d.points[:, j, 3] < 0) | ~np.isfinite(p).all(1)
    p[bad] = np.nan
    return p


def split_duplicates(columns) -> tuple[dict[str, np.ndarray], dict[str, tuple[np.ndarray, ...]]]:
    """(label -> samples for labels given once, label -> every occurrence for
    labels given more than once) from (label, samples) in file order."""
    occ: dict[str, list[np.ndarray]] = {}
    for lab, p in columns:
        occ.setdefault(lab, []).append(p)
    return ({k: v[0] for k, v in occ.items() if len(v) == 1},
            {k: tuple(v) for k, v in occ.items() if len(v) > 1})


def _analog_signals(d, warnings: list[str]) -> Signals | None:
    k = d.analogs.shape[1]
    if not k:
        return None
    labels = list(d.strings("ANALOG", "LABELS"))[:k]
    labels += [f"Channel_{j + 1}" for j in range(len(labels), k)]
    units = list(d.strings("ANALOG", "UNITS"))[:k]
    units += [""] * (k - len(units))
    n_scale = min(d.numbers("ANALOG", "SCALE").size, d.numbers("ANALOG", "OFFSET").size)
    counts: dict[str, int] = {}
    for lab in labels:
        counts[lab] = counts.get(lab, 0) + 1
    values = {lab: d.analogs[:, j] for j, lab in enumerate(labels) if counts[lab] == 1}
    return Signals(d.path, np.arange(d.analogs.shape[0]) / d.analog_rate, values,
                   {lab: u for lab, u in zip(labels, units)},
                   frozenset(labels[n_scale:]), frozenset(lab for lab, c in counts.items() if c > 1))


def _system(d) -> str:
    parts = [d.strings("MANUFACTURER", k) for k in ("COMPANY", "SOFTWARE", "VERSION_LABEL")]
    ver = d.get("MANUFACTURER", "VERSION")
    if not parts[2] and ver is not None:
        parts[2] = ver.values if ver.kind == -1 else (".".join(str(int(v)) for v in np.ravel(ver.values)),)
    words = [p[0] for p in parts if p and p[0]]
    if len(words) > 1 and words[1].startswith(words[0]):       # "Vicon" + "Vicon Nexus"
        words = words[1:]
    return " ".join(words) or f"C3D ({d.header.processor})"


def _events(d, warnings: list[str]) -> tuple[Event, ...]:
    """EVENT:CONTEXTS, LABELS and TIMES (minutes, seconds; the time since
    frame 1) on the recording's clock; EVENT:USED of them."""
    labels = d.strings("EVENT", "LABELS")
    if not labels:
        return ()
    times = d.numbers("EVENT", "TIMES")
    contexts = d.strings("EVENT", "CONTEXTS")
    used = d.number("EVENT", "USED")
    n = min(int(used) if used is not None else len(labels), len(labels), times.size // 2)
    if used is not None and n < int(used):
        warnings.append(f"{d.path}: EVENT:USED says {int(used)} events, LABELS and TIMES hold {n}: {n} read")
    t0 = (d.header.first_frame - 1) / d.rate
    pairs = times[:2 * n].reshape(n, 2)
    out = [Event(contexts[i] if i < len(contexts) else "", labels[i], float(60.0 * pairs[i, 0] + pairs[i, 1] - t0))
           for i in range(n)]
    return tuple(sorted(out, key=lambda e: e.time_s))


# ---------------------------------------------------------------- TRC and MOT

def read_trc(path) -> LabRecording:
    """Read a TRC marker file (:mod:`seatforce.readers.trc`) into a recording."""
    f: TrcFile = read_trc_file(path)
    s = LENGTH_UNITS[f.unit]
    markers, dups = split_duplicates([(nm, p * s) for nm, p in f.columns])
    rate = f.rate or (1.0 / float(np.median(np.diff(f.t))) if f.t.size > 1 else math.nan)
    first = int(f.frames[0]) if np.isfinite(f.frames[0]) else 1
    return LabRecording(f.path, f.t, markers, None, "TRC", first, rate, f.unit, "line 3, Units",
                        duplicates=dups, warnings=f.warnings)


def read_storage(path) -> StorageFile:
    """Read an OpenSim .mot or .sto file (:mod:`seatforce.readers.trc`)."""
    return read_storage_file(path)


def read_lab_files(d, where: str, files: dict, lab=None) -> tuple[LabRecording | None, Signals | None]:
    """The C3D (or TRC) and the MOT that ``[data]`` names, relative to the
    trial folder ``d``: (recording or None, MOT signals or None); the force
    platforms ``lab`` (a LabMap) names must be readable."""
    rec, storage, _ = _lab_files(d, where, files, lab)
    return rec, storage


def _lab_files(d, where: str, files: dict, lab):
    def named(key):
        if files.get(key) is None:
            return None
        p = Path(d) / files[key]
        why = input_kind(p)
        if why is not None:
            raise TrialError(f"{where}: [data] {key}", f"{why}: {p}")
        return p

    plates = [fm.plate for fm in (lab.forces.values() if lab is not None else ()) if fm.plate is not None]
    if plates and files.get("c3d") is None:
        raise TrialError(f"{where}: [lab] plate", "force platforms are read from a C3D file ([data] c3d)")
    rec = None
    if (p := named("c3d")) is not None:
        rec = read_c3d(p, platforms=plates)
    elif (p := named("trc")) is not None:
        rec = read_trc(p)
    mot = read_storage(p) if (p := named("mot")) is not None else None
    notes = (rec.warnings if rec is not None else ()) + (mot.warnings if mot is not None else ())
    return rec, (mot.signals() if mot is not None else None), notes


# ---------------------------------------------------------------- to the sagittal plane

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


@dataclass(frozen=True)
class MappedMarkers:
    """The markers ``[lab] markers`` maps, found in a recording.

    labels : role -> the label in the file; points : role -> (n, 3) m lab;
    visibility : role -> :class:`Visibility`; span : (first_s, last_s) where
    every mapped marker has been seen at both ends (the latest first sight
    to the earliest last sight), or None when they are never all seen;
    notes : how names were matched (subject prefix, duplicates).
    """

    labels: dict[str, str]
    points: dict[str, np.ndarray]
    visibility: dict[str, Visibility]
    span: tuple[float, float] | None
    notes: tuple[str, ...]

    def in_span(self, t: np.ndarray) -> np.ndarray:
        """(n,) bool: the times ``t`` inside :attr:`span`."""
        if self.span is None:
            return np.zeros(np.shape(t), bool)
        return (t >= self.span[0] - 1e-9) & (t <= self.span[1] + 1e-9)


def map_markers(rec: LabRecording, lab, roles) -> MappedMarkers:
    """Find the mapped markers (:meth:`LabRecording.find`, ``[lab]
    duplicates``), check their units are plausible and say where they are seen."""
    labels, points, vis, notes = {}, {}, {}, []
    for name in lab.duplicates:
        if name not in rec.duplicates and not any(d.rsplit(":", 1)[-1] == name for d in rec.duplicates):
            have = ", ".join(sorted(rec.duplicates)) or "none"
            raise TrialError(f"{rec.path}: [lab] duplicates.{name}",
                             f"no two points of the file are labelled {name!r} (labels given to several points: "
                             f"{have})")
    for role in roles:
        name = lab.markers[role]
        f = rec.find(name, take=lab.duplicates.get(name))
        labels[role], points[role] = f.label, f.points
        vis[role] = visibility(f.label, rec.t_markers, f.points)
        if f.note:
            notes.append(f"{rec.path}: {f.note}")
        if vis[role].seen == 0:
            raise TrialError(f"{rec.path}: marker {f.label!r}",
                             f"never seen (mapped as {role}): no sample has a position")
    _check_scale(rec, labels, points)
    firsts = [v.first_s for v in vis.values()]
    lasts = [v.last_s for v in vis.values()]
    span = (max(firsts), min(lasts)) if max(firsts) <= min(lasts) else None
    return MappedMarkers(labels, points, vis, span, tuple(notes))


def _check_scale(rec: LabRecording, labels: dict, points: dict) -> None:
    """Millimetres labelled metres (or the reverse) refused with what they look like."""
    for role, p in points.items():
        far = float(np.nanmax(np.abs(p)))
        if far > MAX_LAB_M:
            raise TrialError(f"{rec.path}: {rec.unit_where}", f"says {rec.unit!r}, but marker {labels[role]!r} lies "
                             f"{far:.4g} m from the lab's origin: are its coordinates millimetres?")
    roles = list(points)
    pairs = [(a, b) for a, b in zip(roles, roles[1:]) if labels[a] != labels[b]]    # one marker twice: the fit test's
    dist = [np.linalg.norm(points[a] - points[b], axis=1) for a, b in pairs]
    med = [float(np.median(d[np.isfinite(d)])) if np.isfinite(d).any() else np.inf for d in dist]
    if pairs and all(m < MIN_SEGMENT_M for m in med):      # a unit slip shrinks every segment alike
        (a, b), m = pairs[0], med[0]
        raise TrialError(f"{rec.path}: {rec.unit_where}",
                         f"says {rec.unit!r}, but markers {labels[a]!r} ({a}) and {labels[b]!r} ({b}) are "
                         f"{m:.3g} m apart, and every mapped segment as short: are the coordinates metres?")


def analysed_rows(rec: LabRecording, mapped: MappedMarkers) -> tuple[np.ndarray, str | None]:
    """(rows (n,) bool, note or None): the frames of the span where every
    mapped marker is seen (outside it nothing is computed, never
    extrapolated); refused when the markers are never all seen at once, or
    when one is missing for longer than :data:`MAX_GAP_S` inside the span
    (shorter gaps are the smoother's to bridge, inside its bands)."""
    if mapped.span is None:
        seen = ", ".join(f"{v.label} {v.first_s:.2f}-{v.last_s:.2f} s" for v in mapped.visibility.values())
        raise TrialError(rec.path, f"the mapped markers are never all seen at once ({seen})")
    rows = mapped.in_span(rec.t_markers)
    t0, t1 = mapped.span
    for role, v in mapped.visibility.items():
        gap = visibility(v.label, rec.t_markers[rows], mapped.points[role][rows])
        if gap.longest_gap_s > MAX_GAP_S:
            raise TrialError(f"{rec.path}: marker {v.label!r}", f"missing for {gap.longest_gap_s:.2f} s inside "
                             f"{t0:.2f}-{t1:.2f} s (the span where all mapped markers are seen): more than "
                             f"{MAX_GAP_S:g} s is not bridged")
    note = None
    if rows.sum() < rows.size:
        note = (f"{rec.path}: analysed {t0:.3f} to {t1:.3f} s, where every mapped marker is seen "
                f"({int(rows.sum())} of {rows.size} frames); outside it nothing is computed")
    return rows, note


def origin_of(rec: LabRecording, lab) -> np.ndarray:
    """The origin in lab coordinates, (3,) m: given, or a marker's median position."""
    if isinstance(lab.origin, str):
        p = rec.find(lab.origin, take=lab.duplicates.get(lab.origin)).points
        if not np.isfinite(p).all(1).any():
            raise TrialError(f"{rec.path}: marker {lab.origin!r}", "never seen: cannot place the origin")
        return np.nanmedian(p, 0)
    return np.asarray(lab.origin, float)


def chair_markers(rec: LabRecording, lab, roles, *, mapped: MappedMarkers | None = None) -> Table:
    """markers.csv in memory: ``<role>_x, <role>_y`` in the chair frame of
    MODEL.md section 1 (origin B, +x from the footrest towards the seat back:
    the person faces -x, so chair x = -forward, y = up); NaN where a marker is
    not seen (never filled in: :attr:`MappedMarkers.span` says where all are)."""
    mapped = mapped or map_markers(rec, lab, roles)
    o = origin_of(rec, lab)
    cols = {"time": rec.t_markers}
    for role in roles:
        xy = lab_to_plane(mapped.points[role], lab, o)
        cols[f"{role}_x"], cols[f"{role}_y"] = -xy[:, 0], xy[:, 1]
    return Table(rec.path, cols)


def sts_markers(rec: LabRecording, lab, roles, origin, *, mapped: MappedMarkers | None = None) -> dict:
    """Marker positions (role -> (n, 2) m) in the sit-to-stand frame of MODEL.md
    section 2 (the person faces +x: x = forward, y = up, origin given)."""
    mapped = mapped or map_markers(rec, lab, roles)
    return {role: lab_to_plane(mapped.points[role], lab, origin) for role in roles}


# ---------------------------------------------------------------- forces

def _source(rec: LabRecording | None, storage: Signals | None, path_hint: str) -> Signals:
    if storage is not None:
        return storage
    if rec is None or rec.analog is None:
        raise TrialError(path_hint, "no analog channels to take the forces from")
    return rec.analog


def force_channel(sig: Signals, label: str) -> np.ndarray:
    """A channel as a force in N (its unit N, kN or lbf; none: N)."""
    v = sig.get(label)
    name = label.lstrip("-")
    unit = sig.units.get(name, "")
    f = force_factor(unit) if unit.strip() else 1.0
    if f is None:
        why = " (volts: a raw signal, not converted to newtons)" if is_voltage(unit) else ""
        raise TrialError(f"{sig.path}: channel {name!r}", f"unit {unit!r}{why} is not a force (expected N or kN)")
    return v * f


def length_channel(sig: Signals, label: str, *, default: str = "m") -> np.ndarray:
    """A channel as a length in m (its unit mm, cm or m; none: ``default``)."""
    name = label.lstrip("-")
    unit = sig.units.get(name, "") or default
    f = length_factor(unit)
    if f is None:
        raise TrialError(f"{sig.path}: channel {name!r}", f"unit {unit!r} is not a length (expected m or mm)")
    return sig.get(label) * f


def check_force(t: np.ndarray, F: np.ndarray, where: str, *, peak: tuple[float, float] | None = None) -> None:
    """A force (k, d) N beyond :data:`MAX_FORCE_N` is refused (a unit or data
    slip); ``peak`` (N, s): a platform's largest sample, unloaded ones too."""
    if peak is None:
        with np.errstate(over="ignore", invalid="ignore"):
            mag = np.linalg.norm(np.nan_to_num(F, nan=0.0), axis=-1) if F.ndim > 1 else np.abs(np.nan_to_num(F))
        i = int(np.argmax(mag)) if mag.size else 0
        peak = (float(mag[i]), float(t[i])) if mag.size else (0.0, 0.0)
    if not peak[0] <= MAX_FORCE_N:
        raise TrialError(where, f"implausible force {peak[0]:.3g} N at {peak[1]:.3f} s: a person on a "
                         f"plate stays well below {MAX_FORCE_N:.0f} N (a unit slip, kN read as N?)")


@dataclass(frozen=True)
class LabForce:
    """A mapped force: ``t`` (k,) s; ``force`` (k, 3) N on the body, lab axes;
    ``cop`` (k, 3) m lab or None; ``unloaded`` (k,) bool (a plate below
    :data:`UNLOADED_N`) or None for channels; ``source`` for messages;
    ``notes``: what to say (channels read without their ANALOG:SCALE)."""

    t: np.ndarray
    force: np.ndarray
    cop: np.ndarray | None
    unloaded: np.ndarray | None
    source: str
    notes: tuple[str, ...] = ()


def unscaled_note(sig: Signals, labels) -> tuple[str, ...]:
    """The note for mapped C3D channels that ANALOG:SCALE / OFFSET do not
    cover (read with scale 1, offset 0), or ()."""
    hit = [ch.lstrip("-") for ch in labels if ch and ch.lstrip("-") in sig.unscaled]
    if not hit:
        return ()
    return (f"{sig.path}: channels {', '.join(hit)} lie beyond ANALOG:SCALE / OFFSET: read with scale 1, offset 0",)


def mapped_force(rec: LabRecording | None, storage: Signals | None, fmap, lab, name: str) -> LabForce:
    """The force ``[lab] <name>`` maps: a C3D platform (the force on the body,
    empty while unloaded) or three channels (lab axes; '-' negates)."""
    if fmap.plate is not None:
        pl = rec.platform(fmap.plate)
        src = f"{rec.path}: force platform {fmap.plate}"
        check_force(pl.t, pl.force, src, peak=pl.peak)
        return LabForce(pl.t, pl.force, pl.cop, pl.unloaded, src)
    sig = _source(rec, storage, f"{lab.where}: [lab] {name}")
    F = np.stack([force_channel(sig, ch) for ch in fmap.force], 1)
    src = f"{sig.path}: channels {', '.join(ch.lstrip('-') for ch in fmap.force)}"
    check_force(sig.t, F, src)
    cop = None
    notes = unscaled_note(sig, list(fmap.force) + list(fmap.cop or ()))
    if fmap.cop is not None:
        cop = np.stack([length_channel(sig, ch, default=fmap.cop_unit or "m") for ch in fmap.cop], 1)
        far = float(np.nanmax(np.abs(cop))) if np.isfinite(cop).any() else 0.0
        if far > MAX_LAB_M:
            raise TrialError(f"{sig.path}: channels {', '.join(fmap.cop)}", f"a centre of pressure {far:.4g} m from "
                             "the lab's origin: millimetres? (say cop_unit = \"mm\" in [lab])")
    return LabForce(sig.t, F, cop, None, src, notes)


def chair_forces(rec: LabRecording | None, storage: Signals | None, lab, footrest_deg: float) -> Table:
    """footrest.csv in memory, ``time,F_aN[,F_aT]`` (N), from what ``[lab]
    footrest`` names: F_aN (and F_aT) channels directly, or the force on the
    foot in lab axes (channels or a platform), resolved along the footrest
    (MODEL.md: F_ax = F_aN sin th_f + F_aT cos th_f, F_ay = F_aN cos th_f -
    F_aT sin th_f).  A platform's unloaded samples are empty."""
    fmap = lab.forces["footrest"]
    if fmap.force is not None or fmap.plate is not None:
        lf = mapped_force(rec, storage, fmap, lab, "footrest")
        fu = lab_vector_to_plane(lf.force, lab)
        Fx, Fy = -fu[:, 0], fu[:, 1]           # chair x = -forward
        s, c = math.sin(footrest_deg), math.cos(footrest_deg)
        cols = {"time": lf.t, "F_aN": Fx * s + Fy * c, "F_aT": Fx * c - Fy * s}
        path = lf.source.split(": ")[0]
    else:
        sig = _source(rec, storage, lab.where)
        cols = {"time": sig.t, "F_aN": force_channel(sig, fmap.F_aN)}
        if fmap.F_aT is not None:
            cols["F_aT"] = force_channel(sig, fmap.F_aT)
        path = sig.path
    tab = Table(path, cols)
    check_newtons(tab, ("F_aN", "F_aT"))
    return tab


# ---------------------------------------------------------------- a seated trial's lab files

@dataclass(frozen=True)
class LabTrial:
    """What a seated trial's lab files give: ``markers`` (markers.csv in
    memory, every frame: NaN where a marker is not seen) and ``footrest``
    (footrest.csv), each or None; ``span``: (first_s, last_s) of the analysed
    span (every mapped marker seen: :func:`analysed_rows`), or None; the
    ``recording``; the ``mapped`` markers (their visibility and common
    span); ``notes``: everything to say on stderr and in the report (the
    readers' warnings, how names were matched, unloaded plate samples)."""

    markers: Table | None
    footrest: Table | None
    recording: LabRecording | None
    mapped: MappedMarkers | None
    notes: tuple[str, ...]
    span: tuple[float, float] | None = None

    @property
    def events(self) -> tuple[Event, ...]:
        """The recording's C3D events ((context, label, time_s), recording clock)."""
        return self.recording.events if self.recording is not None else ()


def read_lab_trial(d, cfg, roles=("knee", "hip", "shoulder")) -> LabTrial:
    """The lab files of a seated trial (``cfg``: its TrialConfig with
    ``[lab]``), mapped to the chair frame; the analysed span is that of
    :func:`analysed_rows` (where all are seen: nothing is estimated outside it)."""
    lab, files = cfg.lab, cfg.files
    if lab is None:
        return LabTrial(None, None, None, None, ())
    rec, storage, notes = _lab_files(d, cfg.path, files, lab)
    notes = list(notes)
    mapped = markers = footrest = span = None
    if rec is not None:
        mapped = map_markers(rec, lab, roles)
        notes += mapped.notes
        rows, note = analysed_rows(rec, mapped)
        notes += [note] if note else []
        markers = chair_markers(rec, lab, roles, mapped=mapped)
        span = (float(rec.t_markers[rows][0]), float(rec.t_markers[rows][-1]))
    if "footrest" in lab.forces:
        footrest = chair_forces(rec, storage, lab, cfg.chair.footrest)
        fm = lab.forces["footrest"]
        if fm.plate is None:
            notes += unscaled_note(_source(rec, storage, lab.where), fm.force or (fm.F_aN, fm.F_aT))
        if fm.plate is not None and rec.platform(fm.plate).n_unloaded:
            pl = rec.platform(fm.plate)
            notes.append(f"{rec.path}: force platform {fm.plate} (footrest): {pl.n_unloaded} of {pl.t.size} samples "
                         f"unloaded (below {UNLOADED_N:g} N), left empty")
    return LabTrial(markers, footrest, rec, mapped, tuple(notes), span)
