"""CSV files of FORMATS.md: comma-separated, a header row, '.' decimal point,
one row per sample, time strictly increasing; an empty field or ``nan`` is a
missing sample."""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ..errors import TrialError



@dataclass(frozen=True)
class Table:
    """A validated CSV file: ``columns[name]`` is a float array (NaN = missing)."""

    path: str
    columns: dict[str, np.ndarray]

    @property
    def time(self) -> np.ndarray:
        return self.columns["time"]

    def __len__(self) -> int:
        return len(self.columns["time"])

    def has(self, name: str) -> bool:
        return name in self.columns


_FLOAT = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_SPECIAL = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}


MAX_TIME_S = 1e7
"""Times beyond about four months from time zero are not a trial's (a unit slip, a corrupt field)."""


def parse_number(text: str) -> float:
    """A decimal number as FORMATS.md writes them ('.' point, optional exponent),
    also nan/inf; ValueError for anything else, including Python's extras
    ('1_3' is not 13, no hex, no '١٢')."""
    s = text.strip()
    if _FLOAT.fullmatch(s) or s.lower() in _SPECIAL:
        return float(s)
    raise ValueError(text)


def _number(text: str):
    s = text.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    v = parse_number(s)   # ValueError for text
    if math.isinf(v):
        raise ValueError(s)
    return v


_NOT_PLAIN = re.compile(r"[^0-9eE+\-.,nNaA \t\r\n]")


def _fast_table(text: str):
    """([header fields], (rows, columns) numbers) of a plain file: every data
    line a row of finite numbers or NaN of the header's width, nothing quoted,
    no blank line; else None, and the caller reads the file cell by cell
    (and names what is wrong).  numpy's C parser: a long recording's 10^6
    cells in a fraction of a second instead of seconds."""
    lines = text.splitlines()
    while lines and not lines[-1].replace(",", "").strip():
        lines.pop()
    if len(lines) < 2 or '"' in text:
        return None
    header = next(csv.reader(lines[:1]))
    body = lines[1:]
    if _NOT_PLAIN.search("\n".join(body)):
        return None       # anything but plain decimals and nan: read cell by cell (strict syntax, named errors)
    try:
        out = np.loadtxt(body, delimiter=",", dtype=float, ndmin=2, comments=None)
    except ValueError:
        try:    # empty fields (missing samples) as nan
            body = re.sub(r"(?m)(^|,)[ \t]*(?=,|$)", r"\1nan", "\n".join(body)).split("\n")
            out = np.loadtxt(body, delimiter=",", dtype=float, ndmin=2, comments=None)
        except ValueError:
            return None
    if out.shape != (len(lines) - 1, len(header)) or np.isinf(out).any():
        return None
    return [header], out


def check_time(t, where: str, *, first: int = 2, unit: str = "row") -> None:
    """A time column: present in every row, plausible, strictly increasing
    (FORMATS.md).  Rows are named as in a CSV file (``first`` = 2: row 2 is the
    first data row), or as array indices (``first=0, unit="sample"``)."""
    t = np.asarray(t, float)
    if t.ndim != 1:
        raise TrialError(f"{where}: column time", f"must be one time per row, got shape {t.shape}")
    bad = np.flatnonzero(np.isnan(t))
    if bad.size:
        raise TrialError(f"{where}: {unit} {bad[0] + first}, column time", "missing time")
    bad = np.flatnonzero(np.abs(t) > MAX_TIME_S)
    if bad.size:
        raise TrialError(f"{where}: {unit} {bad[0] + first}, column time",
                         f"implausible time {t[bad[0]]:g} s: a trial's clock stays within +-{MAX_TIME_S:g} s")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        raise TrialError(f"{where}: {unit} {i + first}, column time",
                         f"time not strictly increasing ({t[i]:g} after {t[i - 1]:g})")


def read_table(path, *, allowed: Callable[[str], bool], required: Iterable[str] = (),
               what: str = "", timed: bool = True, text: Iterable[str] = ()) -> Table:
    """Read and validate one CSV file.

    Parameters
    ----------
    allowed : predicate on a column name (besides ``time``).
    required : columns that must be present besides ``time``.
    what : a description of the allowed columns for the error message.
    timed : the file is a time series with a strictly increasing ``time`` column.
    text : columns of free text (labels), checked for presence only and left out of ``columns``.
    """
    where = str(path)
    content = _text_of(Path(path))
    text = set(text)
    fast = None if text else _fast_table(content)
    rows, out = fast if fast is not None else (_csv_rows(content, where), None)
    while rows and not any(f.strip() for f in rows[-1]):
        rows.pop()
    if not rows:
        raise TrialError(where, "empty file (expected a header row and data rows)")
    header = [h.strip() for h in rows[0]]
    _check_header(header, where, allowed=allowed, required=required, what=what, timed=timed)
    if out is None:
        out = _numbers(rows[1:], header, where, text)
    cols = {h: out[:, i].copy() for i, h in enumerate(header) if h not in text}
    if timed:
        check_time(cols["time"], where)
    return Table(where, cols)


def _text_of(path: Path) -> str:
    """A CSV file's text (a regular, UTF-8 text file)."""
    from .files import require_file
    require_file(path)
    try:
        content = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise TrialError(str(path), "not a UTF-8 text file") from None
    if "\0" in content:
        raise TrialError(str(path), "not a text file (it holds NUL bytes)")
    return content


def _csv_rows(content: str, where: str) -> list[list[str]]:
    rows = []
    reader = csv.reader(content.splitlines())
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return rows
        except csv.Error as exc:   # e.g. a field over csv.field_size_limit() characters
            raise TrialError(f"{where}: row {reader.line_num}", f"unreadable CSV: {exc}") from None
        rows.append(row)


def _check_header(header, where: str, *, allowed, required, what: str, timed: bool) -> None:
    if timed and "time" not in header:
        raise TrialError(f"{where}: row 1", f"header has no 'time' column: {','.join(header)}")
    seen = set()
    for h in header:
        if h in seen:
            raise TrialError(f"{where}: row 1", f"column {h!r} appears twice")
        seen.add(h)
        if h != "time" and not allowed(h):
            raise TrialError(f"{where}: row 1", f"unknown column {h!r}" + (f" (expected {what})" if what else ""))
    for need in required:
        if need not in header:
            raise TrialError(f"{where}: row 1", f"missing column {need!r}")


def _numbers(data, header, where: str, text) -> np.ndarray:
    """The data rows as numbers (text columns NaN), each row checked for its field count."""
    if not data:
        raise TrialError(where, "no data rows after the header")
    out = np.empty((len(data), len(header)))
    for r, row in enumerate(data):
        line = r + 2
        if len(row) != len(header):
            if not any(f.strip() for f in row):
                raise TrialError(f"{where}: row {line}", "empty row")
            raise TrialError(f"{where}: row {line}", f"has {len(row)} fields, the header has {len(header)}")
        for c, field in enumerate(row):
            if header[c] in text:
                out[r, c] = math.nan
                continue
            try:
                out[r, c] = _number(field)
            except ValueError:
                raise TrialError(f"{where}: row {line}, column {header[c]}", f"not a number: {field.strip()!r}") from None
    return out


def _first_beyond(table: Table, cols, limit: float):
    """(row number, column, value) of the first |value| > limit, or None."""
    best = None
    for c in cols:
        if not table.has(c):
            continue
        a = np.abs(table.columns[c])
        idx = np.flatnonzero(np.nan_to_num(a, nan=0.0) > limit)
        if idx.size and (best is None or idx[0] < best[0]):
            best = (int(idx[0]), c, float(table.columns[c][idx[0]]))
    if best is None:
        return None
    return best[0] + 2, best[1], best[2]


def _largest(table: Table, cols) -> float:
    vals = [np.nanmax(np.abs(table.columns[c])) for c in cols
            if table.has(c) and np.isfinite(table.columns[c]).any()]
    return max(vals) if vals else math.nan


def check_radians(table: Table, cols) -> None:
    """Angles must be radians (|value| <= 2 pi + a margin) and not all missing."""
    present = [c for c in cols if table.has(c)]
    if present and not any(np.isfinite(table.columns[c]).any() for c in present):
        raise TrialError(table.path, f"no angle values: every field of {', '.join(present)} is empty")
    hit = _first_beyond(table, present, 2 * math.pi + 0.5)
    if hit:
        row, c, v = hit
        big = _largest(table, present)
        what = (f"angles look like degrees (max |{c}| {big:.4g}), expected radians" if big <= 400
                else f"implausible angle {v:.4g}: expected radians, within +-2 pi")
        raise TrialError(f"{table.path}: row {row}, column {c}", what)


def check_metres(table: Table, cols, *, limit: float = 5.0) -> None:
    """Marker positions must be metres in the chair frame (|value| <= limit)."""
    present = [c for c in cols if table.has(c)]
    hit = _first_beyond(table, present, limit)
    if hit:
        row, c, v = hit
        big = _largest(table, present)
        what = (f"markers look like millimetres (max |{c}| {big:.4g}), expected metres" if big <= 1000 * limit
                else f"implausible position {v:.4g} m: expected metres within +-{limit:g} m of the chair origin")
        raise TrialError(f"{table.path}: row {row}, column {c}", what)


def check_newtons(table: Table, cols, *, limit: float = 20000.0) -> None:
    """Forces must be plausible for a person on a chair (|value| <= limit N)."""
    hit = _first_beyond(table, [c for c in cols if table.has(c)], limit)
    if hit:
        row, c, v = hit
        raise TrialError(f"{table.path}: row {row}, column {c}",
                         f"implausible force {v:.4g} N: a person on a chair gives |{c}| well below {limit:g} N")
