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

from common import SUITE, materialise, negative_normals, nrmse  # noqa: E402
from seatforce.pipeline import identify  # noqa: E402
from seatforce.io.errors import TrialError  # noqa: E402

METHODS = [("exact", "poly4", "paper: exact G1/G2 + poly4")]


def bench_identify(trials):
    print("\n== identify: nRMSE (RMSE / range of the truth, mean over the quantities) ==")
    head = f"{'trial':28s}" + "".join(f"{label:>34s}" for _, _, label in METHODS)
    print(head)
    for name, (sim, trial) in trials.items():
        row = f"{name:28s}"
        for method, smoother, _ in METHODS:
            t0 = time.perf_counter()
            try:
                ident = identify(trial, method=method, smoother=smoother)
            except TrialError as exc:
                row += f"{'refused: ' + exc.problem[:22]:>34s}"
                continue
            dt = time.perf_counter() - t0
            e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
            us = 1e6 * dt / ident.time.size
            row += f"{e:>12.3f} neg={negative_normals(ident.x):<4d} {us:>8.0f} us/fr"
        print(row)


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--only", choices=["identify"], default=None)
    args = p.parse_args(argv)
    print("simulated trials:", ", ".join(SUITE))
    trials = materialise()
    if args.only in (None, "identify"):
        bench_identify(trials)


if __name__ == "__main__":
    main()
