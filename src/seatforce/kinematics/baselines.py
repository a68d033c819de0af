"""The usual alternatives to the Kalman smoother, for comparison: a zero-lag
Butterworth low-pass filter with finite differences, and a smoothing spline.

Each smooths one angle series (gaps bridged by linear interpolation first,
which the filters need) and returns value, rate and acceleration at the
sample times.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import make_smoothing_spline
from scipy.signal import butter, filtfilt


def _fill(t, y):
    ok = np.isfinite(y)
    if ok.sum() < 4:
        raise ValueError("too few samples")
    return np.interp(t, t[ok], y[ok])


def butterworth_derivatives(t, y, *, cutoff_hz: float, order: int = 4):
    """Zero-lag (forward-backward) Butterworth low-pass, then central differences.

    ``order`` is that of the filter run each way (the effective order doubles).
    """
    t = np.asarray(t, float)
    fs = 1.0 / np.median(np.diff(t))
    wn = min(cutoff_hz / (0.5 * fs), 0.99)
    b, a = butter(order, wn)
    ys = filtfilt(b, a, _fill(t, y), padtype="odd", padlen=min(3 * max(len(a), len(b)), t.size - 1))
    d1 = np.gradient(ys, t)
    d2 = np.gradient(d1, t)
    return ys, d1, d2


def spline_derivatives(t, y, *, lam: float | None = None):
    """Cubic smoothing spline (scipy's make_smoothing_spline; lam by GCV when None)."""
    t = np.asarray(t, float)
    ok = np.isfinite(y)
    spl = make_smoothing_spline(t[ok], np.asarray(y)[ok], lam=lam)
    return spl(t), spl.derivative(1)(t), spl.derivative(2)(t)
