"""OUT of ``seatforce smooth`` (FORMATS.md, "Added in the second round"):
``time`` and, per channel c, ``c, c_d1, c_d2`` and their 95 % bands, one row
per input row."""
from __future__ import annotations

import numpy as np

from ..errors import TrialError

from ..kinematics.channels import SmoothedChannels
from .csv import write_table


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
