"""The events as events.csv's columns (one row per thrust)."""
from __future__ import annotations

import numpy as np

from .rule import ThrustEvent

COLUMNS = ("onset_s", "peak_s", "end_s", "duration_s",
           "peak_F_BN", "peak_F_BN_lo", "peak_F_BN_hi",
           "peak_F_CN", "peak_F_CN_lo", "peak_F_CN_hi",
           "peak_tau_h", "peak_tau_h_lo", "peak_tau_h_hi",
           "baseline_F_CN", "baseline_tau_h", "detected_s", "complete")
"""events.csv's columns: times in s (session time), forces in N, torques in
N m with forces.csv's signs; ``complete`` 1 or 0 (0: the data ended before
the thrust did)."""


def events_table(events: tuple[ThrustEvent, ...] | list[ThrustEvent]) -> dict[str, np.ndarray]:
    """The events as named columns (:data:`COLUMNS`), each a float array of
    one value per event (``complete`` 1.0 or 0.0); empty arrays for none.

    Examples
    --------
    >>> events_table(())["onset_s"].shape
    (0,)
    """
    out = {}
    for c in COLUMNS:
        out[c] = np.array([float(getattr(ev, c)) for ev in events], dtype=float)
    return out
