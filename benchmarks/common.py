"""Shared pieces of the benchmarks: simulated trial suites and error metrics."""
from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from seatforce import QUANTITIES
from seatforce import load_trial

from seatforce.sim import SimOptions, simulate, write_trial

SUITE = {
    "push (paper's setting)": SimOptions(kind="push", seed=101),
    "thrust: hold and return": SimOptions(kind="thrust", seed=102),
    "rocking": SimOptions(kind="rocking", seed=103),
    "mu off by 0.1": SimOptions(kind="thrust", seed=104, mu_offset=(0.1, -0.1)),
    "gaps and glitches": SimOptions(kind="thrust", seed=105, gaps=3, outliers=3),
    "one measured angle": SimOptions(kind="thrust", seed=106, one_angle=True),
    "markers": SimOptions(kind="thrust", seed=107, markers=True),
    "seat contact off": SimOptions(kind="liftoff", seed=108),
    "60 s at 100 Hz": SimOptions(kind="long", seed=109, fps=100.0),
}


def materialise(suite=SUITE, *, root=None):
    """Write each simulated trial to disk; returns {name: (SimTrial, Trial)}."""
    root = Path(root or tempfile.mkdtemp(prefix="seatforce-bench-"))
    out = {}
    for i, (name, opts) in enumerate(suite.items()):
        sim = simulate(opts)
        d = root / f"trial{i:02d}"
        write_trial(sim, d)
        out[name] = (sim, load_trial(d))
    return out


def nrmse(x, truth, time_truth, time_est):
    """Mean over the quantities (range > 1 N or N m) of RMSE / range of the truth.

    Rows where the estimate is missing count as errors of the full range."""
    idx = np.searchsorted(time_truth, time_est - 1e-9)
    vals = {}
    for k, q in enumerate(QUANTITIES):
        tr = truth[q][idx]
        rng = np.ptp(truth[q])
        if rng < 1.0:
            continue
        e = x[:, k] - tr
        e = np.where(np.isfinite(e), e, rng)
        vals[q] = float(np.sqrt(np.mean(e**2)) / rng)
    return float(np.mean(list(vals.values()))), vals


def negative_normals(x):
    return int(np.sum(x[:, [0, 6, 8]] < -1e-6))


def coverage(lo, hi, truth, time_truth, time_est):
    """Pooled fraction of (frame, quantity) with the truth inside [lo, hi], and the
    mean band width over the truth's range; quantities with range < 1 left out."""
    idx = np.searchsorted(time_truth, time_est - 1e-9)
    inside, width = [], []
    for k, q in enumerate(QUANTITIES):
        rng = np.ptp(truth[q])
        if rng < 1.0:
            continue
        tr = truth[q][idx]
        ok = np.isfinite(lo[:, k]) & np.isfinite(hi[:, k])
        inside.append((tr >= lo[:, k] - 1e-9) & (tr <= hi[:, k] + 1e-9) & ok)
        width.append(np.where(ok, hi[:, k] - lo[:, k], np.nan) / rng)
    return float(np.mean(np.concatenate(inside))), float(np.nanmean(np.concatenate(width)))
