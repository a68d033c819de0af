"""CSV files of FORMATS.md: comma-separated, a header row, '.' decimal point,
one row per sample, time strictly increasing; an empty field or ``nan`` is a
missing sample."""
from __future__ import annotations

import csv
import math
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from .errors import TrialError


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


def _number(text: str):
    s = text.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    v = float(s)   # ValueError for text
    if math.isinf(v):
        raise ValueError(s)
    return v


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


def read_table(path, *, allowed: Callable[[str], bool], required: Iterable[str] = (),
               what: str = "", timed: bool = True) -> Table:
    """Read and validate one CSV file.

    Parameters
    ----------
    allowed : predicate on a column name (besides ``time``).
    required : columns that must be present besides ``time``.
    what : a description of the allowed columns for the error message.
    timed : the file is a time series with a strictly increasing ``time`` column.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise TrialError(where, "no such file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise TrialError(where, "not a UTF-8 text file") from None
    fast = _fast_table(text)
    if fast is not None:
        rows, out = fast
    else:
        rows, out = list(csv.reader(text.splitlines())), None
    while rows and not any(f.strip() for f in rows[-1]):
        rows.pop()
    if not rows:
        raise TrialError(where, "empty file (expected a header row and data rows)")
    header = [h.strip() for h in rows[0]]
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
    data = rows[1:]
    if out is None and not data:
        raise TrialError(where, "no data rows after the header")
    if out is None:
        out = np.empty((len(data), len(header)))
        for r, row in enumerate(data):
            line = r + 2
            if len(row) != len(header):
                if not any(f.strip() for f in row):
                    raise TrialError(f"{where}: row {line}", "empty row")
                raise TrialError(f"{where}: row {line}", f"has {len(row)} fields, the header has {len(header)}")
            for c, field in enumerate(row):
                try:
                    out[r, c] = _number(field)
                except ValueError:
                    raise TrialError(f"{where}: row {line}, column {header[c]}",
                                     f"not a number: {field.strip()!r}") from None
    cols = {h: out[:, i].copy() for i, h in enumerate(header)}
    if not timed:
        return Table(where, cols)
    t = cols["time"]
    bad = np.flatnonzero(np.isnan(t))
    if bad.size:
        raise TrialError(f"{where}: row {bad[0] + 2}, column time", "missing time")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = bad[0] + 1
        raise TrialError(f"{where}: row {i + 2}, column time",
                         f"time not strictly increasing ({t[i]:g} after {t[i - 1]:g})")
    return Table(where, cols)


def format_rows(columns: dict[str, np.ndarray]) -> list[str]:
    """The data lines of a CSV of these columns (FORMATS.md numbers: ``%.10g``,
    NaN and inf as empty fields), each ending in a newline.  The one number
    format of every seatforce CSV, written whole or row by row."""
    text_cols = []
    for k in columns:
        a = np.asarray(columns[k], float)
        c = np.char.mod("%.10g", a).astype(object)
        c[~np.isfinite(a)] = ""
        text_cols.append(c)
    return [",".join(r) + "\n" for r in zip(*text_cols)] if text_cols else []


def write_table(path, columns: dict[str, np.ndarray]) -> None:
    """Write a CSV atomically (a temporary file renamed into place): a failure
    never leaves a partial output.  NaN becomes an empty field."""
    names = list(columns)
    write_atomic(path, [",".join(names) + "\n", *format_rows(columns)])


def write_atomic(path, chunks) -> None:
    """Write text (an iterable of strings) to ``path`` through a uniquely named
    temporary file beside it, renamed into place: a failure or an interrupt
    never leaves a partial output."""
    def write(tmp):
        with open(tmp, "w", newline="") as fh:
            fh.writelines(chunks)
    write_file_atomic(path, write)


def write_file_atomic(path, write) -> None:
    """Atomic output by any writer: ``write(tmp)`` fills a temporary file (a
    path) beside ``path``, which is then renamed into place; a failure or an
    interrupt never leaves a partial output.  (For writers that want a file
    name, such as ezc3d.)"""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes it private; an output is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
