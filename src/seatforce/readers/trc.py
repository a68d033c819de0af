"""OpenSim's text formats: TRC marker files and Storage files (.mot / .sto).

TRC (tab-separated): line 1 ``PathFileType``; line 2 the header keys
(DataRate, CameraRate, NumFrames, NumMarkers, Units, ...) and line 3 their
values; line 4 ``Frame#``, ``Time`` and the marker names; line 5 the
X1 Y1 Z1 ... column names; then one row per frame.  Marker names stand every
third column (OpenSim, Vicon, Motion Analysis) or every second (OpenSim's
older files): the names are read in order, and the coordinates are always
columns 3 + 3j, 4 + 3j, 5 + 3j.  An empty field or ``NaN`` (with or without
blanks around it) is a missing sample.

Storage (.mot / .sto): header lines up to ``endheader`` (``key=value`` as
OpenSim 4 writes, or ``key value`` as the older ``name / datacolumns /
datarows / range`` header), a line of column labels starting with ``time``,
then numbers; a trailing tab on each row (the older Storage writer's) is
allowed.

Both check the row count against their header (NumFrames, nRows /
datarows): a file with fewer rows is read as far as it goes and said; a
last row cut in the middle is dropped and said.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TrialError
from .signals import Signals
from .units import LENGTH_UNITS


@dataclass(frozen=True)
class TrcFile:
    """A TRC file's content: ``t`` (n,) s, ``frames`` (n,) the Frame# column,
    ``columns``: (name, (n, 3) in ``unit``, NaN = missing) in the file's
    order (a name may appear twice), the header's ``rate`` (Hz, or None) and
    the reader's ``warnings``."""

    path: str
    unit: str
    rate: float | None
    t: np.ndarray
    frames: np.ndarray
    columns: tuple[tuple[str, np.ndarray], ...]
    warnings: tuple[str, ...]


@dataclass(frozen=True)
class StorageFile:
    """An OpenSim .mot/.sto file: header ``metadata``, ``labels`` (first:
    time) and ``data`` (n, len(labels)); the reader's ``warnings``."""

    path: str
    metadata: dict[str, str]
    labels: tuple[str, ...]
    data: np.ndarray
    warnings: tuple[str, ...] = ()

    def signals(self) -> Signals:
        """The columns after ``time`` as channels (no units: OpenSim's are N, m and N m)."""
        return Signals(self.path, self.data[:, 0], {lab: self.data[:, j] for j, lab in enumerate(self.labels) if j},
                       {lab: "" for lab in self.labels[1:]})


def parse_float(field: str, where: str) -> float:
    """A number of a TRC/MOT field; '' or NaN (blanks allowed) is missing."""
    s = field.strip()
    if s == "" or s.lower() in ("nan", "-nan", "+nan"):
        return math.nan
    try:
        v = float(s)
    except ValueError:
        raise TrialError(where, f"not a number: {s!r}") from None
    if math.isinf(v) or "_" in s:
        raise TrialError(where, f"not a finite number: {s!r}")
    return v


def text_lines(path) -> list[str]:
    """The lines of a UTF-8 text file (a BOM and CRLF allowed)."""
    p = Path(path)
    if not p.is_file():
        raise TrialError(p, "no such file")
    try:
        return p.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError:
        raise TrialError(p, "not a UTF-8 text file") from None


def check_time(t: np.ndarray, where: str, lines: list[int]) -> None:
    """Time present and strictly increasing; ``lines``: the file line of each row."""
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise TrialError(f"{where}: line {lines[i]}", "missing time")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = bad[0] + 1
        raise TrialError(f"{where}: line {lines[i]}", f"time not strictly increasing ({t[i]:g} after {t[i - 1]:g})")


def _header_count(head: dict, key: str, where: str) -> int | None:
    v = head.get(key)
    if v is None or v == "":
        return None
    try:
        n = float(v)
    except ValueError:
        raise TrialError(f"{where}, {key}", f"not a number: {v!r}") from None
    if not (n >= 0 and n == int(n)):
        raise TrialError(f"{where}, {key}", f"must be a whole number >= 0, got {v!r}")
    return int(n)


def _rows(lines: list[str], first: int, width: int, where: str, warnings: list[str]) -> list[tuple[int, list[str]]]:
    """Data rows from line index ``first``: (line number, fields), at most
    ``width`` fields (one trailing empty field allowed); a last row cut short
    without a line end is dropped and said."""
    rows = []
    for i in range(first, len(lines)):
        ln = lines[i]
        if not ln.strip():
            continue
        f = ln.split("\t") if "\t" in ln else ln.split()
        while len(f) > width and f[-1].strip() == "":
            f = f[:-1]
        rows.append((i + 1, f))
    if rows and len(rows[-1][1]) < width and rows[-1][0] == len(lines):
        line, f = rows.pop()
        warnings.append(f"{where}: line {line} is cut short ({len(f)} of {width} fields): dropped, the file ends there")
    for line, f in rows:
        if len(f) != width:
            raise TrialError(f"{where}: line {line}", f"has {len(f)} fields, expected {width}")
    return rows


def _announced(n_rows: int, announced: int | None, what: str, where: str, warnings: list[str]) -> None:
    if announced is not None and n_rows != announced:
        how = "truncated" if n_rows < announced else "longer than announced"
        warnings.append(f"{where}: {how}: its header announces {announced} {what}, the file holds {n_rows}: "
                        f"the {n_rows} read")


def read_trc_file(path) -> TrcFile:
    """Read a TRC marker file (module docstring)."""
    where = str(path)
    lines = text_lines(path)
    if len(lines) < 6:
        raise TrialError(where, "too short for a TRC file (five header lines and data rows)")
    head = {k.strip(): v.strip() for k, v in zip(lines[1].split("\t"), lines[2].split("\t")) if k.strip()}
    unit = head.get("Units")
    if unit is None:
        raise TrialError(f"{where}: line 2", "no 'Units' in the TRC header")
    if unit not in LENGTH_UNITS:
        raise TrialError(f"{where}: line 3, Units", f"unknown length unit {unit!r} (expected mm, cm or m)")
    names = lines[3].split("\t")
    if len(names) < 3 or names[0].strip() != "Frame#" or names[1].strip() != "Time":
        raise TrialError(f"{where}: line 4", "expected 'Frame#<tab>Time<tab>marker names'")
    labels = [s.strip() for s in names[2:] if s.strip()]
    if not labels:
        raise TrialError(f"{where}: line 4", "no marker names")
    n_mk = _header_count(head, "NumMarkers", f"{where}: line 3")
    if n_mk is not None and n_mk != len(labels):
        raise TrialError(f"{where}: line 4", f"names {len(labels)} markers, the header's NumMarkers is {n_mk}")
    warnings: list[str] = []
    width = 2 + 3 * len(labels)
    rows = _rows(lines, 5, width, where, warnings)
    if not rows:
        raise TrialError(where, "no data rows")
    data = np.array([[parse_float(s, f"{where}: line {ln}, column {c + 1}") for c, s in enumerate(f)]
                     for ln, f in rows])
    t = data[:, 1]
    check_time(t, where, [ln for ln, _ in rows])
    _announced(len(rows), _header_count(head, "NumFrames", f"{where}: line 3"), "frames", where, warnings)
    rate = _rate(head.get("DataRate"))
    if rate is not None and t.size > 1:
        step = float(np.median(np.diff(t)))
        if abs(step * rate - 1.0) > 0.01:
            warnings.append(f"{where}: line 3, DataRate says {rate:g} Hz, the Time column steps {step:g} s "
                            f"({1 / step:.4g} Hz): the Time column used")
    columns = tuple((nm, data[:, 2 + 3 * j:5 + 3 * j]) for j, nm in enumerate(labels))
    return TrcFile(where, unit, rate, t, data[:, 0], columns, tuple(warnings))


def _rate(text: str | None) -> float | None:
    try:
        v = float(text) if text else None
    except ValueError:
        return None
    return v if v is not None and v > 0 and math.isfinite(v) else None


def read_storage_file(path) -> StorageFile:
    """Read an OpenSim .mot or .sto file (module docstring)."""
    where = str(path)
    lines = text_lines(path)
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader")
    except StopIteration:
        raise TrialError(where, "no 'endheader' line (not an OpenSim .mot/.sto file)") from None
    meta = {}
    for ln in lines[:end]:
        k, sep, v = ln.partition("=") if "=" in ln else ln.strip().partition(" ")
        if sep:
            meta[k.strip()] = v.strip()
    if end + 1 >= len(lines):
        raise TrialError(where, "no column labels after 'endheader'")
    head = lines[end + 1]
    labels = tuple(s.strip() for s in (head.split("\t") if "\t" in head else head.split()) if s.strip())
    if not labels or labels[0].lower() != "time":
        raise TrialError(f"{where}: line {end + 2}", f"the first column must be 'time', got {labels[:1]}")
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise TrialError(f"{where}: line {end + 2}", f"column {dup!r} appears twice")
    warnings: list[str] = []
    rows = _rows(lines, end + 2, len(labels), where, warnings)
    if not rows:
        raise TrialError(where, "no data rows")
    data = np.array([[parse_float(s, f"{where}: line {ln}, column {labels[c]}") for c, s in enumerate(f)]
                     for ln, f in rows])
    check_time(data[:, 0], where, [ln for ln, _ in rows])
    for key, what in (("nRows", "rows"), ("datarows", "rows")):
        if key in meta:
            _announced(len(rows), _header_count(meta, key, f"{where}: header"), what, where, warnings)
    for key in ("nColumns", "datacolumns"):
        n = _header_count(meta, key, f"{where}: header") if key in meta else None
        if n is not None and n != len(labels):
            raise TrialError(f"{where}: header, {key}", f"says {n} columns, line {end + 2} labels {len(labels)}")
    return StorageFile(where, meta, labels, data, tuple(warnings))
