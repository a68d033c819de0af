"""Files of ``seatforce smooth`` (FORMATS.md, "Added in the second round"):
INPUT is any CSV with a ``time`` column and numeric channels (empty =
missing); OUT has ``time`` and, per channel c, ``c, c_d1, c_d2`` and their
95 % bands ``c_lo, c_hi, c_d1_lo, c_d1_hi, c_d2_lo, c_d2_hi``, one row per
input row."""
from __future__ import annotations

import math

import numpy as np

from .csv import parse_number, read_table

from ..errors import TrialError



def read_channels(path):
    """(t, names, y) of a CSV with a time column and numeric channels."""
    tab = read_table(path, allowed=lambda h: h != "", what="named numeric channels")
    names = tuple(h for h in tab.columns if h != "time")
    if not names:
        raise TrialError(f"{path}: row 1", "no channel besides 'time'")
    for nm in names:
        n_ok = int(np.isfinite(tab.columns[nm]).sum())
        if n_ok < 6:
            raise TrialError(f"{path}: column {nm}", f"{n_ok} numeric samples; the smoother needs at least 6")
    return tab.time, names, np.stack([tab.columns[nm] for nm in names], 1)


def parse_sd(items, names, *, where: str = "--sd") -> np.ndarray:
    """--sd COLUMN=VALUE items -> (m,) noise levels, NaN = estimate."""
    sd = np.full(len(names), np.nan)
    for item in items or ():
        col, sep, val = item.partition("=")
        col = col.strip()
        if not sep:
            raise TrialError(f"{where} {item}", "expected COLUMN=VALUE")
        if col not in names:
            raise TrialError(f"{where} {item}", f"no column {col!r} in the input (channels: {', '.join(names)})")
        try:
            v = parse_number(val)
        except ValueError:
            raise TrialError(f"{where} {item}", f"not a number: {val.strip()!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise TrialError(f"{where} {item}", "the noise level must be a positive finite number")
        sd[names.index(col)] = v
    return sd


