"""Segment angles from marker positions (FORMATS.md: theta from markers)."""
from __future__ import annotations

import numpy as np

from .body import Chair


def angles_from_markers(knee, hip, shoulder, chair: Chair) -> np.ndarray:
    """theta1 = ankle A -> knee, theta2 = knee -> hip, theta3 = hip -> shoulder.

    Parameters
    ----------
    knee, hip, shoulder : (n, 2) positions in the chair frame (m); NaN = not seen.

    Returns
    -------
    (n, 3) angles (rad), NaN where a marker is missing.
    """
    def ang(a, b):
        d = b - a
        return np.arctan2(d[:, 1], d[:, 0])
    A = np.broadcast_to(chair.A, knee.shape)
    return np.stack([ang(A, knee), ang(knee, hip), ang(hip, shoulder)], axis=1)
