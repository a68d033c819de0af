"""OUT of ``seatforce smooth`` (FORMATS.md, "Added in the second round"):
``time`` and, per channel c, ``c, c_d1, c_d2`` and their 95 % bands, one row
per input row."""
from __future__ import annotations

from ..errors import TrialError

from ..kinematics.channels import SmoothedChannels
from .csv import write_table


def write_smoothed(path, res: SmoothedChannels) -> None:
    """Write OUT atomically; an unwritable path is the user's error."""
    try:
        write_table(path, res.columns())
    except OSError as exc:
        raise TrialError(str(path), f"cannot write: {exc.strerror or exc}") from None
