"""Files of ``seatforce smooth`` (FORMATS.md, "Added in the second round"):
INPUT is any CSV with a ``time`` column and numeric channels (empty =
missing); OUT has ``time`` and, per channel c, ``c, c_d1, c_d2`` and their
95 % bands ``c_lo, c_hi, c_d1_lo, c_d1_hi, c_d2_lo, c_d2_hi``, one row per
input row."""
from __future__ import annotations

import math

import numpy as np

from ..kinematics.channels import SmoothedChannels
from .csvfiles import read_table, write_table
from .errors import TrialError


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
            v = float(val)
        except ValueError:
            raise TrialError(f"{where} {item}", f"not a number: {val.strip()!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise TrialError(f"{where} {item}", "the noise level must be a positive finite number")
        sd[names.index(col)] = v
    return sd


def smoothed_columns(res: SmoothedChannels) -> dict[str, np.ndarray]:
    """The output columns in FORMATS.md's order."""
    cols = {"time": res.t}
    lo0, hi0 = res.band("value"); lo1, hi1 = res.band("d1"); lo2, hi2 = res.band("d2")
    for k, c in enumerate(res.names):
        cols[c] = res.value[:, k]
        cols[f"{c}_d1"] = res.d1[:, k]
        cols[f"{c}_d2"] = res.d2[:, k]
        cols[f"{c}_lo"], cols[f"{c}_hi"] = lo0[:, k], hi0[:, k]
        cols[f"{c}_d1_lo"], cols[f"{c}_d1_hi"] = lo1[:, k], hi1[:, k]
        cols[f"{c}_d2_lo"], cols[f"{c}_d2_hi"] = lo2[:, k], hi2[:, k]
    return cols


def write_smoothed(path, res: SmoothedChannels) -> None:
    """Write OUT atomically; an unwritable path is the user's error."""
    try:
        write_table(path, smoothed_columns(res))
    except OSError as exc:
        raise TrialError(str(path), f"cannot write: {exc.strerror or exc}") from None
