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


def interpolate_at(t_frames, t_force, force):
    """The force at each kinematic sample by linear interpolation between the
    two neighbouring force samples (the paper's method reads the plate at the
    frame's time).  NaN where either neighbour is missing or the frame lies
    outside the recording: a gap is never bridged."""
    t_frames = np.asarray(t_frames, float)
    i = np.searchsorted(t_force, t_frames, side="right") - 1
    inside = (i >= 0) & (i < t_force.size - 1)
    i = np.clip(i, 0, t_force.size - 2)
    t0, t1 = t_force[i], t_force[i + 1]
    f0, f1 = force[i], force[i + 1]
    w = np.where(t1 > t0, (t_frames - t0) / (t1 - t0), 0.0)
    out = f0 + w * (f1 - f0)
    exact = inside & (w == 0.0)
    out = np.where(exact, f0, out)
    ok = inside & np.isfinite(f0) & (np.isfinite(f1) | exact)
    last = t_frames == t_force[-1]
    out = np.where(last, force[-1], out)
    ok |= last & np.isfinite(force[-1])
    return np.where(ok, out, np.nan)
