"""CPU time of the force estimate with bands on live-sized windows (8 frames,
as live/core.py's blocks at 60 fps) and where it goes.

    python benchmarks/bands.py [--windows N] [--frames F] [--profile]

Reports CPU time (process_time, not wall time: the machine may be loaded)
per window with and without bands.
"""
from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import sys
import time

import numpy as np

from seatforce.estimation.constrained import EstimationOptions, estimate_forces
from seatforce.estimation.qp import ForceQP
from seatforce.kinematics.kalman import smooth_chain
from seatforce.kinematics.measurement import AngleMeasurement
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR, SimOptions, simulate


def windows(n_windows: int, frames: int):
    sim = simulate(SimOptions(kind="thrust", seed=0, duration=4.0, fps=60.0))
    m = AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2))
    est = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=math.radians(0.5))
    n = sim.t_frames.size
    starts = np.linspace(10, n - frames - 10, n_windows).astype(int)
    for s in starts:
        sl = slice(s, s + frames)
        yield (sim.t_frames[sl], est.q[sl], est.dq[sl], est.ddq[sl], est.cov[sl],
               sim.truth["F_aN"][sl] + 1.0, np.full(frames, 2.5))


def run(ws, *, bands: bool):
    qp = None
    for t, q, dq, ddq, P, y, yv in ws:
        if qp is None:
            qp = ForceQP(np.ones(t.size, bool))
        estimate_forces(t, q, dq, ddq, P, y, yv, BODY, CHAIR, np.ones(t.size, bool), closed=True,
                        opts=EstimationOptions(), bands=bands, qp=qp)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=200)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args(argv)
    ws = list(windows(a.windows, a.frames))
    run(ws[:5], bands=True)                      # warm up (imports, caches)
    for bands in (False, True):
        c0 = time.process_time()
        run(ws, bands=bands)
        cpu = (time.process_time() - c0) / len(ws)
        print(f"{a.frames}-frame window, bands {'on ' if bands else 'off'}: {1e3 * cpu:.2f} ms CPU per window "
              f"({len(ws)} windows)")
    if a.profile:
        pr = cProfile.Profile()
        pr.enable()
        run(ws, bands=True)
        pr.disable()
        pstats.Stats(pr, stream=sys.stdout).sort_stats("tottime").print_stats(30)


if __name__ == "__main__":
    main()
