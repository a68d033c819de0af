"""The default smoother as a tool on its own (``seatforce smooth``): any set of
independent numeric channels sampled at common times, each smoothed by the
Kalman smoother of :mod:`.kalman` (white-jerk motion model, per-channel noise
level, glitches rejected, gaps bridged), with values, first and second time
derivatives and their central 95 % bands."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kalman import gross_outliers, smooth_chain
from .measurement import DirectMeasurement

Z95 = 1.959963984540054


@dataclass(frozen=True)
class SmoothedChannels:
    """Smoothed channels at the input times.

    t : (n,) s.  names : (m,) channel names.  value, d1, d2 : (n, m) value and
    its first and second time derivatives (unit of the channel per s, s^2).
    sd, sd_d1, sd_d2 : (n, m) their posterior standard deviations.
    noise_sd : (m,) measurement noise of each channel; noise_source : (m,)
    where it came from.  missing, rejected : (m,) samples absent in the input
    and rejected as glitches (absurd ones, :func:`.kalman.gross_outliers`,
    included), per channel (both bridged by the smoother).
    q_c : (m,) process spectral densities.
    """

    t: np.ndarray
    names: tuple[str, ...]
    value: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    sd: np.ndarray
    sd_d1: np.ndarray
    sd_d2: np.ndarray
    noise_sd: np.ndarray
    noise_source: tuple[str, ...]
    missing: np.ndarray
    rejected: np.ndarray
    q_c: np.ndarray

    def columns(self) -> dict[str, np.ndarray]:
        """``seatforce smooth``'s OUT columns in FORMATS.md's order: time, and per
        channel c: c, c_d1, c_d2, then their 95 % bands c_lo, c_hi, c_d1_lo, ..."""
        cols = {"time": self.t}
        lo0, hi0 = self.band("value"); lo1, hi1 = self.band("d1"); lo2, hi2 = self.band("d2")
        for k, c in enumerate(self.names):
            cols[c] = self.value[:, k]
            cols[f"{c}_d1"] = self.d1[:, k]
            cols[f"{c}_d2"] = self.d2[:, k]
            cols[f"{c}_lo"], cols[f"{c}_hi"] = lo0[:, k], hi0[:, k]
            cols[f"{c}_d1_lo"], cols[f"{c}_d1_hi"] = lo1[:, k], hi1[:, k]
            cols[f"{c}_d2_lo"], cols[f"{c}_d2_hi"] = lo2[:, k], hi2[:, k]
        return cols

    def to_dataframe(self):
        """:meth:`columns` as a pandas DataFrame (the file ``seatforce smooth`` writes)."""
        import pandas as pd
        return pd.DataFrame(self.columns())

    def band(self, which: str = "value"):
        """Central 95 % band (lo, hi), each (n, m), of "value", "d1" or "d2"."""
        x = getattr(self, which)
        s = {"value": self.sd, "d1": self.sd_d1, "d2": self.sd_d2}[which]
        return x - Z95 * s, x + Z95 * s


def smooth_channels(t, y, names, *, noise_sd=None, fixed_label: str = "--sd") -> SmoothedChannels:
    """Smooth independent channels y (n, m) sampled at times t (n,).

    Parameters
    ----------
    t : (n,) strictly increasing times (s).
    y : (n, m) values, NaN = missing.
    names : (m,) channel names.
    noise_sd : None, one sd for all channels, or (m,) with NaN = estimate
        (units of each channel).
    fixed_label : how a given noise level is reported.
    """
    t = np.asarray(t, float)
    y = np.atleast_2d(np.asarray(y, float))
    names = tuple(names)
    if y.shape != (t.size, len(names)):
        raise ValueError(f"y must be ({t.size}, {len(names)}), got {y.shape}")
    absent = ~np.isfinite(y)
    absurd = gross_outliers(y)       # rejected before anything sees them (one 1e300 would swamp every sum)
    y = np.where(absurd, np.nan, y)
    for k, nm in enumerate(names):
        if np.isfinite(y[:, k]).sum() < 6:
            raise ValueError(f"channel {nm!r} has {int(np.isfinite(y[:, k]).sum())} usable samples, needs at least 6")
    est = smooth_chain(t, y, DirectMeasurement(names, angles=False), meas_sd=noise_sd, fixed_label=fixed_label)
    m = len(names)
    var = np.diagonal(est.cov, axis1=1, axis2=2)
    sd = np.sqrt(np.clip(var, 0.0, None))
    return SmoothedChannels(t, names, est.q, est.dq, est.ddq, sd[:, :m], sd[:, m:2 * m], sd[:, 2 * m:],
                            np.asarray(est.meas_sd, float), est.meas_sd_source,
                            absent.sum(0), est.rejected.sum(0) + absurd.sum(0), np.asarray(est.q_c, float))
