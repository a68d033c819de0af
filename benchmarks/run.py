"""seatforce benchmarks: accuracy and speed of every method side by side, on
simulated trials with known truth.

    python benchmarks/run.py [--only identify|smoother|case2|raw|live|sts|friction|speed|physics]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import SUITE, coverage, materialise, negative_normals, nrmse  # noqa: E402
from friction import bench_friction  # noqa: E402
from seatforce.sim import SimOptions, simulate, write_trial  # noqa: E402
from seatforce import identify  # noqa: E402
from seatforce.errors import TrialError  # noqa: E402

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
    _bench_smoother_speed_and_case2()


def _bench_smoother_speed_and_case2():
    """Speed of the smoother (noise tuning included) and the paper's case 2 from one angle."""
    from dataclasses import replace
    from seatforce import load_trial

    from seatforce.kinematics.channels import smooth_channels
    from seatforce.sim import DEFAULT_BODY
    shared = Path(__file__).resolve().parents[1].parent / "shared"
    raw_path = shared / "data" / "leg2d-walking" / "rawdata.txt"
    if raw_path.is_file():
        with open(raw_path) as fh:
            names = fh.readline().lstrip("% ").split()
        raw = np.genfromtxt(raw_path, skip_header=1)
        t0, c0 = time.perf_counter(), time.process_time()
        res = smooth_channels(raw[:, 0], raw[:, 1:13], names[1:13])
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        mm = res.noise_sd * 1e3
        print(f"leg2d-walking: 12 marker coordinates x {raw.shape[0]} frames smoothed in {dt:.2f} s "
              f"(CPU {dc:.2f} s); "
              f"noise sd {mm.min():.2f} .. {mm.max():.2f} mm; {int(res.rejected.sum())} rejected")
    rng = np.random.default_rng(0)
    t = np.arange(6000) / 100.0
    Y = np.stack([np.sin((0.3 + 0.1 * k) * 2 * np.pi * t) for k in range(6)], 1) + rng.normal(0, 0.01, (6000, 6))
    t0, c0 = time.perf_counter(), time.process_time()
    smooth_channels(t, Y, tuple(f"c{k}" for k in range(6)))
    print(f"6000 frames x 6 channels smoothed (noise and process density tuned) in {time.perf_counter() - t0:.2f} s "
          f"(CPU {time.process_time() - c0:.2f} s)")
    body = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=0.42))
    import tempfile
    root = Path(tempfile.mkdtemp(prefix="seatforce-case2-"))
    print("case 2 (thigh 1.4 deg at rest, 0.42 m thigh, 0.5 deg noise): nRMSE / coverage, default and paper")
    for kind in ("thrust", "rocking"):
        for one in (True, "theta1"):
            for seed in (1, 2, 3):
                sim = simulate(SimOptions(kind=kind, seed=seed, one_angle=one, body=body))
                d = root / f"{kind}-{one}-{seed}"
                write_trial(sim, d)
                tr = load_trial(d)
                cells = []
                for method, sm in (("qp", "kalman"), ("exact", "poly4")):
                    try:
                        ident = identify(tr, method=method, smoother=sm)
                    except TrialError as exc:
                        cells.append(f"refused: {exc.problem[:40]}")
                        continue
                    e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
                    c = coverage(ident.lo, ident.hi, sim.truth, sim.truth["time"], ident.time)[0] \
                        if ident.lo is not None else float("nan")
                    beyond = sum("beyond every physical posture" in w for w in ident.report.warnings)
                    cells.append(f"{e:.3f} / {c:.2f}" + (" (reports angle beyond)" if beyond else ""))
                label = "theta2" if one is True else one
                print(f"  {kind:8s} {label:7s} seed {seed}: default {cells[0]:>14s}   poly4 {cells[1]}")


def bench_raw():
    """Tracking and decoding on synthetic raw recordings, and identify from them."""
    import tempfile
    from seatforce import load_trial

    from seatforce.readers.config import load_config

    from seatforce.readers.forceplate import decode_forceplate

    from seatforce.readers.video import markers_columns, track_video

    from seatforce.sim import SimOptions
    from seatforce.sim.raw import RawOptions, write_raw_trial
    print("\n== raw recordings: marker RMSE (mm), found where visible / found where hidden, LED, decoded force, "
          "identify nRMSE ==")
    cases = {
        "AVI, occlusion + stray blob": (SimOptions(kind="thrust", seed=201, duration=2.4),
                                        RawOptions(occlusions=(("hip", 30, 6),), stray=(("knee", 560, 420, 40, 12),))),
        "MP4, blur + noise": (SimOptions(kind="rocking", seed=202, duration=2.5),
                              RawOptions(codec="mp4v", blur_substeps=5, pixel_noise=5.0, seed=3, counter_start=65000)),
    }
    root = Path(tempfile.mkdtemp(prefix="seatforce-raw-"))
    for name, (so, ro) in cases.items():
        d = root / name.split(",")[0]
        write_raw_trial(so, ro, d)
        cfg = load_config(d / "trial.toml")
        t0 = time.perf_counter()
        res, fps, _ = track_video(next(p for p in d.iterdir() if p.stem == "video"), cfg)
        t_track = time.perf_counter() - t0
        cols = markers_columns(res, fps)
        tm = np.genfromtxt(d / "truth_markers.csv", delimiter=",", names=True)
        parts = []
        for m in ("knee", "hip", "shoulder"):
            vis = np.isfinite(tm[f"{m}_u"]); found = np.isfinite(cols[f"{m}_x"])
            e = np.hypot(cols[f"{m}_x"] - tm[f"{m}_x"], cols[f"{m}_y"] - tm[f"{m}_y"])[vis & found]
            parts.append(f"{m} {1000 * np.sqrt(np.mean(e**2)):.2f} {(found & vis).sum()}/{vis.sum()} {(found & ~vis).sum()}")
        led_ok = np.allclose(cols["time"], tm["time"], atol=1e-9)
        fp = decode_forceplate(d / "forceplate.log", cfg.forceplate)
        tfp = np.genfromtxt(d / "truth_forceplate.csv", delimiter=",", names=True)
        valid = tfp["valid"] > 0
        cnt = fp.F_aN[valid] / cfg.forceplate.gain_N_per_count + cfg.forceplate.offset_counts
        dec = np.abs(cnt - tfp["raw_counts"][valid]).max()
        ident = identify(load_trial(d))
        truth = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
        e, _ = nrmse(ident.x, {k: truth[k] for k in truth.dtype.names}, truth["time"], ident.time)
        print(f"{name:30s} {'; '.join(parts)}; LED exact {led_ok}; |count error| max {dec:.2f}, "
              f"lost {fp.lost} invalid {fp.invalid}; identify nRMSE {e:.3f}, neg {negative_normals(ident.x)}; "
              f"tracking {1000 * t_track / len(cols['time']):.1f} ms/frame")
    return root


def bench_live():
    """`seatforce live` in real time (benchmarks/live.py: camera-like recordings, the page in Chromium,
    the forces on a second bus, quiet and beside CPU-bound processes, lags 0-6)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_live import _netns  # noqa: E402
    from live import bench_live as run  # noqa: E402
    run(_netns)


def bench_sts():
    from seatforce.control.optimal import optimal_motion
    from seatforce.control.qlearning import QLearningOptions, learn
    from seatforce.control.run import measured_motion
    from seatforce.readers.sts import load_sts_trial

    shared = Path(__file__).resolve().parents[1].parent / "shared"
    d = shared / "samples" / "sample_sts"
    print("\n== sit-to-stand (sample_sts): torques, Q-learning and the optimum ==")
    if not d.is_dir():
        print("sample_sts not found")
        return
    tr = load_sts_trial(d)
    t0 = time.perf_counter()
    tq, meas, phi0, target, t_f = measured_motion(tr)
    t_tq = time.perf_counter() - t0
    truth = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
    T = np.stack([truth[f"T{k}"] for k in (1, 2, 3)], 1)
    e = np.sqrt(np.mean((tq.T - T) ** 2, 0)) / np.ptp(T, 0)
    cov = np.mean((T >= tq.lo) & (T <= tq.hi))
    print(f"torques: nRMSE T1 {e[0]:.3f} T2 {e[1]:.3f} T3 {e[2]:.3f} (mean {e.mean():.3f}); band coverage {cov:.3f}; "
          f"{t_tq:.2f} s")
    t0 = time.perf_counter()
    opt, _ = optimal_motion(phi0, target, t_f, tr.body, tr.r, measured=(tq.t, tq.phi))
    t_opt = time.perf_counter() - t0
    t0 = time.perf_counter()
    ql, rep, _ = learn(phi0, target, t_f, tr.body, tr.r, opts=QLearningOptions(seed=0))
    t_ql = time.perf_counter() - t0
    for name, m, secs in (("measured (smoothed)", meas, t_tq), ("optimal (collocation)", opt, t_opt),
                          ("Q-learning", ql, t_ql)):
        err = np.abs(np.degrees(m.final - target)).max()
        print(f"{name:24s} J {m.J:.4f}  mean|T| {m.mean_abs_T:5.1f} N m  final error max {err:.2f} deg  {secs:.1f} s")
    print(f"Q-learning J / optimum = {ql.J / opt.J:.2f}; paper: mean |T| 35.8 (Q-learning) vs 35.5 N m (measured)")
    # the planar core on the ISB running data
    from seatforce.readers.isb import COM_FROM_PROXIMAL, INERTIA, MASS, load_isb_running

    from seatforce.kinematics.kalman import smooth_chain
    from seatforce.kinematics.measurement import DirectMeasurement
    from seatforce.kinematics.baselines import butterworth_derivatives
    from seatforce.model.planar import leg_moments
    D = load_isb_running(shared / "data" / "isb-running")
    idx = np.arange(0, D.t.size, 50)
    t = D.t[idx]
    names = ("hip", "knee", "ankle", "toe")
    Y = np.concatenate([D.markers[m][idx] for m in names], 1) + np.random.default_rng(0).normal(0, 0.001, (idx.size, 8))
    sel = lambda a: {m: a[:, 2 * i:2 * i + 2] for i, m in enumerate(names)}  # noqa: E731
    cop = np.stack([D.cop_x[idx], 0 * t], 1)
    st = t >= 0.3
    tru = D.moments[idx][st]
    rng_ = np.ptp(tru, 0)
    est = smooth_chain(t, Y, DirectMeasurement(tuple(f"{m}_{a}" for m in names for a in "xy"), angles=False),
                       meas_sd=0.001)
    rows = {"kalman": (est.q, est.dq, est.ddq)}
    for fc in (10.0, 20.0):
        r = [butterworth_derivatives(t, Y[:, i], cutoff_hz=fc) for i in range(8)]
        rows[f"butterworth {fc:g} Hz"] = tuple(np.stack([a[j] for a in r], 1) for j in range(3))
    print("ISB running (200 Hz, 1 mm noise), stance moments RMSE (N m) hip / knee / ankle; ranges "
          f"{rng_[0]:.0f} / {rng_[1]:.0f} / {rng_[2]:.0f}:")
    for name, (p, v, a) in rows.items():
        M = leg_moments(sel(p), sel(v), sel(a), D.grf[idx], cop, masses=MASS, inertias=INERTIA,
                        com_fraction=COM_FROM_PROXIMAL)[st]
        e = np.sqrt(np.mean((M - tru) ** 2, 0))
        print(f"  {name:20s} {e[0]:6.1f} {e[1]:6.1f} {e[2]:6.1f}")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--only", choices=["identify", "smoother", "case2", "raw", "live", "sts", "friction", "speed",
                                      "physics"], default=None)
    args = p.parse_args(argv)
    if args.only in (None, "smoother", "identify"):
        print("simulated trials:", ", ".join(SUITE))
        trials = materialise()
    if args.only in (None, "smoother"):
        bench_smoother(trials)
    if args.only in (None, "identify"):
        bench_identify(trials)
    if args.only in (None, "case2"):
        import case2     # the paper's case 2 swept over held-out-like one-angle trials
        case2.main([])
    if args.only in (None, "raw"):
        bench_raw()
    if args.only in (None, "live"):
        bench_live()
    if args.only in (None, "sts"):
        bench_sts()
    if args.only in (None, "friction"):
        bench_friction()
    if args.only in (None, "speed"):
        from speed import bench_speed
        bench_speed()
    if args.only in (None, "physics"):
        try:
            import mujoco  # noqa: F401
        except ImportError:
            print("\n== physics: skipped (mujoco is not installed: the [sim] extra) ==")
        else:
            from physics import bench_physics   # the MuJoCo bench, beside the calibration family
            bench_physics()


if __name__ == "__main__":
    main()
