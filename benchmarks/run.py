"""seatforce benchmarks: accuracy and speed of every method side by side, on
simulated trials with known truth.

    python benchmarks/run.py [--only identify]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SUITE, coverage, materialise, negative_normals, nrmse  # noqa: E402
from seatforce.pipeline import identify  # noqa: E402
from seatforce.io.errors import TrialError  # noqa: E402

METHODS = [("exact", "poly4", "paper: exact+poly4"), ("exact", "kalman", "exact+kalman"),
           ("qp", "kalman", "qp+kalman (default)")]


def bench_identify(trials):
    print("\n== identify: nRMSE (RMSE / range of the truth, mean over the quantities), negative normal "
          "forces (samples), band coverage and width (x range), us per frame ==")
    head = f"{'trial':28s}" + "".join(f"{label:>40s}" for _, _, label in METHODS)
    print(head)
    pooled = []
    worst = 1.0
    ratios = []
    for name, (sim, trial) in trials.items():
        row = f"{name:28s}"
        errs = {}
        for method, smoother, label in METHODS:
            t0 = time.perf_counter()
            try:
                ident = identify(trial, method=method, smoother=smoother)
            except TrialError as exc:
                row += f"{'refused: ' + exc.problem[:28]:>40s}"
                continue
            dt = time.perf_counter() - t0
            e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
            errs[label] = e
            us = 1e6 * dt / ident.time.size
            cell = f"{e:.3f} neg {negative_normals(ident.x)}"
            if ident.lo is not None:
                c, w = coverage(ident.lo, ident.hi, sim.truth, sim.truth["time"], ident.time)
                pooled.append((c, ident.time.size))
                worst = min(worst, c)
                cell += f" cov {c:.2f} w {w:.2f}"
            cell += f" {us:.0f}us"
            row += f"{cell:>40s}"
        if "paper: exact+poly4" in errs and "qp+kalman (default)" in errs:
            ratios.append(errs["paper: exact+poly4"] / errs["qp+kalman (default)"])
            row += f"  paper/qp {ratios[-1]:.1f}x"
        print(row)
    if pooled:
        c = sum(a * n for a, n in pooled) / sum(n for _, n in pooled)
        print(f"qp band coverage pooled over frames {c:.3f}, lowest trial {worst:.3f}")


CUTOFFS = (2.0, 3.0, 4.0, 6.0, 8.0, 12.0)


def _kin_errors(ident, sim):
    idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
    st = ident.state
    out = []
    for arr, pre in ((st.theta, "theta"), (st.dtheta, "dtheta"), (st.ddtheta, "ddtheta")):
        tr = np.stack([sim.truth[f"{pre}{k}"][idx] for k in (1, 2, 3)], 1)
        e = arr - tr
        e = e[np.isfinite(e)]
        out.append(float(np.sqrt(np.mean(e**2))))
    return out


def bench_smoother(trials):
    print("\n== smoother: RMSE of angles (deg), rates (deg/s), accelerations (rad/s^2), "
          "identify --method exact ==")
    names = ["kalman", "poly4", "spline"] + [f"butter:{c:g}" for c in CUTOFFS]
    print(f"{'trial':28s}{'kalman':>22s}{'poly4':>22s}{'spline':>22s}{'butter best (hindsight)':>30s}"
          f"{'ratio':>7s}{'kalman s':>9s}")
    ratios = []
    for name, (sim, trial) in trials.items():
        res = {}
        secs = 0.0
        for sm in names:
            t0 = time.perf_counter()
            try:
                ident = identify(trial, method="exact", smoother=sm)
            except TrialError:
                res[sm] = (np.nan, np.nan, np.nan)
                continue
            if sm == "kalman":
                secs = time.perf_counter() - t0
            res[sm] = _kin_errors(ident, sim)
        fmt = lambda e: f"{np.degrees(e[0]):6.2f} {np.degrees(e[1]):6.1f} {e[2]:7.3f}"  # noqa: E731
        butter = min((res[f"butter:{c:g}"][2], c) for c in CUTOFFS)
        bk = res[f"butter:{butter[1]:g}"]
        ref = min(butter[0], res["poly4"][2])
        ratio = res["kalman"][2] / ref
        ratios.append(ratio)
        print(f"{name:28s}{fmt(res['kalman']):>22s}{fmt(res['poly4']):>22s}{fmt(res['spline']):>22s}"
              f"{fmt(bk):>22s} @{butter[1]:4.0f} Hz{ratio:7.2f}{secs:9.2f}")
    print(f"acceleration RMSE ratio kalman / best of (poly4, hindsight Butterworth): "
          f"median {np.median(ratios):.2f}, worst {np.max(ratios):.2f}")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--only", choices=["identify", "smoother"], default=None)
    args = p.parse_args(argv)
    print("simulated trials:", ", ".join(SUITE))
    trials = materialise()
    if args.only in (None, "smoother"):
        bench_smoother(trials)
    if args.only in (None, "identify"):
        bench_identify(trials)


if __name__ == "__main__":
    main()
