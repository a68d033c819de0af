"""The footrest force at the kinematic samples."""
from __future__ import annotations

import numpy as np


def frame_means(t_frames, t_force, force):
    """Mean of the valid force samples within each kinematic frame's interval.

    The interval of frame k runs from half-way to the previous frame to
    half-way to the next one.  Missing force samples (NaN) are left out, never
    filled; a frame with no valid sample gets NaN.

    Returns
    -------
    mean : (n,) N; count : (n,) valid samples used; sd_of_mean_factor : (n,)
        1/sqrt(count) (inf where count is 0).
    """
    t_frames = np.asarray(t_frames, float)
    n = t_frames.size
    if n == 1:
        edges = np.array([-np.inf, np.inf])
    else:
        mid = 0.5 * (t_frames[1:] + t_frames[:-1])
        edges = np.concatenate([[t_frames[0] - (mid[0] - t_frames[0])], mid,
                                [t_frames[-1] + (t_frames[-1] - mid[-1])]])
    ok = np.isfinite(force)
    idx = np.searchsorted(edges, t_force, side="right") - 1
    inside = ok & (idx >= 0) & (idx < n)
    count = np.bincount(idx[inside], minlength=n).astype(float)
    total = np.bincount(idx[inside], weights=force[inside], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, np.nan)
        factor = np.where(count > 0, 1.0 / np.sqrt(count), np.inf)
    return mean, count, factor
