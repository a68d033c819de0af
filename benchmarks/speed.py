"""Speed and memory of ``seatforce identify`` on long trials (issue 16).

For each size (600, 6000, 60 000 frames: 6, 60, 600 s at 100 Hz) it measures

- ``seatforce identify`` with bands as a subprocess, process start to exit
  (wall time, peak memory: the largest single process and the peak summed
  over the process tree, Dask workers included, sampled with psutil every
  20 ms), its report's breakdown (read, kinematics, forces,
  windows) and the QP solver's own time;
- the paper's exact method (``--method exact --smoother poly4``) the same way;
- the largest size once more on a local Dask cluster (``--workers 2``);
- one bare Clarabel solve of the whole-trial QP of the same size: the QP of
  a whole-trial ``identify`` (captured at ``ForceQP.solve``), written
  plainly (P, q, A, b, no step form) and solved once by a fresh Clarabel
  solver with its default settings, constructor to solution.

    python benchmarks/run.py --only speed [--sizes 600,6000,60000]
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SIZES = (600, 6000, 60000)
FPS = 100.0


def make_trial(frames: int, root: Path) -> Path:
    from seatforce.sim import SimOptions, simulate, write_trial
    d = root / f"long_{frames}"
    if not (d / "trial.toml").is_file():
        write_trial(simulate(SimOptions(kind="long", fps=FPS, duration=frames / FPS, seed=16)), d)
    return d


def run_cli(args, *, env=None) -> dict:
    """Run ``python -m seatforce ARGS``: wall time start to exit; CPU time
    (user + system of the process and its reaped children, the Dask workers
    too: wait4); peak RSS of the largest process and of the whole process
    tree, sampled with psutil every 20 ms.  (wait4's ru_maxrss is no use for
    memory: Linux carries the parent's size at fork into it.)"""
    import psutil
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "seatforce", *args], stdout=subprocess.DEVNULL,
                                stderr=err, text=True, env=env)
        ps = psutil.Process(proc.pid)
        peak_tree, peak_proc = 0, {}
        while True:
            pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            try:
                tree = [ps] + ps.children(recursive=True)
            except psutil.Error:
                tree = []
            total = 0
            for p in tree:
                try:
                    rss = p.memory_info().rss
                except psutil.Error:
                    continue
                total += rss
                peak_proc[p.pid] = max(peak_proc.get(p.pid, 0), rss)
            peak_tree = max(peak_tree, total)
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read()
    if proc.returncode != 0:
        raise RuntimeError(f"seatforce {' '.join(args)} failed ({proc.returncode}): {text.strip().splitlines()[-1:]}")
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime, "max_proc_MB": max(peak_proc.values(), default=0) / 2**20,
            "peak_tree_MB": peak_tree / 2**20, "stderr": text}


def capture_qp(trial_dir: Path):
    """The whole-trial QP's numbers (D, B, g and the bounds) of ``identify``
    without bands, caught where ForceQP.solve receives them."""
    from seatforce.estimation import qp as qpmod
    from seatforce import load_trial

    from seatforce import identify
    from seatforce import Windows
    caught = {}
    original = qpmod.ForceQP.solve

    def spy(self, D, B, g, **kw):
        caught.update(qp=self, D=D, B=B, g=g, mu=(kw["mu_B_max"], kw["mu_C_max"]))
        return original(self, D, B, g, **kw)

    qpmod.ForceQP.solve = spy
    try:
        identify(load_trial(trial_dir), bands=False, window=Windows(frames=0))
    finally:
        qpmod.ForceQP.solve = original
    return caught


def bare_solve(c) -> dict:
    """One fresh Clarabel solve of the plain QP with default settings."""
    import clarabel
    P, q, A, b, m_eq = c["qp"].matrices(c["D"], c["B"], c["g"], mu_B_max=c["mu"][0], mu_C_max=c["mu"][1])
    cones = ([clarabel.ZeroConeT(m_eq)] if m_eq else []) + [clarabel.NonnegativeConeT(A.shape[0] - m_eq)]
    s = clarabel.DefaultSettings()
    s.verbose = False
    t0, c0 = time.perf_counter(), time.process_time()
    sol = clarabel.DefaultSolver(P, q, A, b, cones, s).solve()
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "status": str(sol.status),
            "iterations": int(sol.iterations)}


def bench_speed(sizes=SIZES, *, root=None, bare_max_frames=60000, repeats=3, dask_workers=2):
    root = Path(root or tempfile.mkdtemp(prefix="seatforce-speed-"))
    env = dict(os.environ)
    print("\n== speed: seatforce identify with bands, subprocess start to exit, against one bare Clarabel solve "
          "of the whole-trial QP (the machine may be loaded by other work: see the load average) ==")
    print(f"load average at start: {', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    head = (f"{'frames':>7s} {'identify s':>10s} {'bare QP s':>9s} {'ratio':>6s} {'us/frame':>8s} {'cpu us/fr':>9s} "
            f"{'max proc MB':>11s} {'tree MB':>8s} | {'exact+poly4 s':>13s} {'us/frame':>8s} {'tree MB':>8s} | breakdown")
    print(head)
    rows = []
    for n in sizes:
        d = make_trial(n, root)
        # under load, repeat (interleaved) and keep each one's fastest run
        reps = repeats if n <= 10000 else 1
        qp = capture_qp(d) if n <= bare_max_frames else None
        runs = {"ident": [], "exact": [], "bare": []}
        for _ in range(reps):
            runs["ident"].append(run_cli(["identify", str(d), "-o", str(root / f"f{n}.csv"),
                                          "--report", str(root / f"r{n}.json")], env=env))
            runs["ident"][-1]["report"] = json.loads((root / f"r{n}.json").read_text())
            if qp is not None:
                runs["bare"].append(bare_solve(qp))
            runs["exact"].append(run_cli(["identify", str(d), "-o", str(root / f"e{n}.csv"), "--method", "exact",
                                          "--smoother", "poly4"], env=env))
        del qp
        ident, exact = (min(runs[k], key=lambda r: r["wall_s"]) for k in ("ident", "exact"))
        bare = min(runs["bare"], key=lambda r: r["wall_s"]) if runs["bare"] else None
        rep = ident["report"]                 # the fastest run's own report
        walls = {k: ", ".join(f"{r['wall_s']:.2f}" for r in v) for k, v in runs.items()}
        spread = f"identify runs {walls['ident']} s" + (f"; bare {walls['bare']} s" if runs["bare"] else "")
        tm = rep["timings_s"]
        parts = ", ".join(f"{k} {v:.2f}" for k, v in tm.items())
        solver = rep["solver"]
        parts += f"; QP solver {solver['solve_time_s']:.2f} s, {solver['iterations']} it" if solver else ""
        parts += f"; process start+write {ident['wall_s'] - tm['total']:.2f}"
        if rep.get("windows"):
            w = rep["windows"]
            parts += f"; {w['count']} windows of {w['frames']} ({w['executor']})"
        ratio = ident["wall_s"] / bare["wall_s"] if bare else float("nan")
        bare_s = f"{bare['wall_s']:9.2f}" if bare else f"{'n/a':>9s}"
        maxproc = f"{ident['max_proc_MB']:11.0f}"
        print(f"{n:7d} {ident['wall_s']:10.2f} {bare_s} {ratio:6.2f} {1e6 * ident['wall_s'] / n:8.0f} "
              f"{1e6 * ident['cpu_s'] / n:9.0f} {maxproc} "
              f"{ident['peak_tree_MB']:8.0f} | {exact['wall_s']:13.2f} {1e6 * exact['wall_s'] / n:8.0f} "
              f"{exact['peak_tree_MB']:8.0f} | {parts}", flush=True)
        print(f"{'':7s} " + (f"bare solve: {bare['status']}, {bare['iterations']} iterations, CPU {bare['cpu_s']:.2f} s "
                             f"(identify CPU {ident['cpu_s']:.2f} s, ratio {ident['cpu_s'] / bare['cpu_s']:.2f}); "
                             if bare else
                             "bare solve not run (whole-trial QP above --bare-max-frames); ") + spread, flush=True)
        rows.append({"frames": n, "identify": ident, "bare": bare, "exact": exact, "report": rep})
    if dask_workers and sizes:
        n = max(sizes)
        d = make_trial(n, root)
        r = run_cli(["identify", str(d), "-o", str(root / f"f{n}d.csv"), "--workers", str(dask_workers),
                     "--window-frames", "5000", "--report", str(root / f"r{n}d.json")], env=env)
        rep = json.loads((root / f"r{n}d.json").read_text())
        print(f"{n:7d} on a local Dask cluster of {dask_workers} workers: {r['wall_s']:.2f} s, "
              f"{1e6 * r['wall_s'] / n:.0f} us/frame (CPU {1e6 * r['cpu_s'] / n:.0f}), largest process {r['max_proc_MB']:.0f} MB, tree "
              f"{r['peak_tree_MB']:.0f} MB; QP solver {rep['solver']['solve_time_s']:.2f} s "
              f"({rep['solver']['iterations']} it) summed over the workers", flush=True)
    print(f"load average at end: {', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    return rows


def main(argv=None):
    import argparse
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default=",".join(map(str, SIZES)))
    p.add_argument("--bare-max-frames", type=int, default=60000)
    p.add_argument("--repeats", type=int, default=3, help="runs of each size up to 10 000 frames (fastest kept)")
    p.add_argument("--root", help="where to keep the simulated trials (reused)")
    p.add_argument("--dask-workers", type=int, default=2, help="also the largest size on a local Dask cluster (0: not)")
    a = p.parse_args(argv)
    bench_speed(tuple(int(v) for v in a.sizes.split(",")), root=a.root, bare_max_frames=a.bare_max_frames,
                repeats=a.repeats, dask_workers=a.dask_workers)


if __name__ == "__main__":
    main()
