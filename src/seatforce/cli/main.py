"""``seatforce``: the command line (FORMATS.md, "Commands").

A user's mistake gets one line on stderr naming the file, row or key and the
problem, exit status 2, and no output file.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..io.errors import TrialError
from ..pipeline import EstimationError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for a bad file
        self.exit(2, f"seatforce: error: {message}\n")


def _say(msg: str) -> None:
    print(f"seatforce: {msg}", file=sys.stderr)


def _identify(args) -> int:
    from ..io.outputs import write_forces
    from ..io.trial import load_trial
    from ..pipeline import identify
    from ..windowed import WindowOptions
    if args.window_frames is not None and args.window_frames < 0:
        raise TrialError("--window-frames", f"must be 0 (one solve) or a number of frames, not {args.window_frames}")
    trial = load_trial(args.trial)
    for w in trial.config.warnings:
        _say(f"warning: {w}")
    tty = sys.stderr.isatty()
    win = WindowOptions(frames=args.window_frames, scheduler=args.scheduler, workers=args.workers, progress=tty)
    from tqdm import tqdm
    with tqdm(total=2, desc="identify", unit="step", disable=not tty, leave=False) as bar:
        ident = identify(trial, method=args.method, smoother=args.smoother, bands=not args.no_bands, windows=win)
        bar.update(1)
        write_forces(args.output, ident, bands=not args.no_bands)
        bar.update(1)
    for line in report_lines(ident.report):
        _say(line)
    for w in ident.report.warnings:
        if w not in trial.config.warnings:
            _say(f"warning: {w}")
    _say(f"wrote {args.output}")
    if args.diagnostics:
        from ..io.outputs import write_diagnostics
        if ident.estimate.contacts is None:
            _say("warning: --diagnostics needs --method qp; none written")
        else:
            write_diagnostics(args.diagnostics, ident)
            _say(f"wrote {args.diagnostics}")
    if args.plot:
        from ..plot import plot_forces
        plot_forces(ident, args.plot)
        _say(f"wrote {args.plot}")
    if args.report:
        from ..io.outputs import write_report
        write_report(args.report, ident.report)
        _say(f"wrote {args.report}")
    return 0


def report_lines(rep) -> list[str]:
    """What ``identify`` prints on stderr, from its IdentifyReport."""
    kin = rep.kinematics
    out = [f"{rep.trial}: {rep.frames} frames from {kin.source}, --method {rep.method} --smoother {rep.smoother} "
           f"({rep.solve}); {rep.seat}"]
    forces = "; ".join(f"{f.quantity}: {f.missing} of {f.samples} samples missing"
                       + (f", {f.frames_without} frames without a sample" if f.frames_without else "")
                       for f in rep.forces) or "no force recorded"
    out.append(f"missing samples: {kin.missing} kinematic"
               + (f" ({kin.video_frames_missing} video frames unreadable)" if kin.video_frames_missing else "")
               + f"; {forces}")
    if kin.smoother == "kalman":
        noise = ", ".join(f"{c.channel} {c.sd:.3g} {c.unit} ({c.source})" for c in kin.channels)
        out.append(f"kalman smoother: noise sd {noise}; process density "
                   + ", ".join(f"{v:.3g}" for v in kin.process_density)
                   + f"; {kin.bridged} missing samples bridged, {kin.rejected} rejected as tracking glitches")
    for f in rep.forces:
        if f.sd is not None:
            out.append(f"{f.quantity} noise sd {f.sd:.3g} N ({f.sd_source})")
    if rep.contacts:
        sB, sC = rep.contacts["B"], rep.contacts["C"]
        out.append(f"contacts: seat edge B slides {sB['slide+'] + sB['slide-']}, sticks {sB['stick']}, off {sB['off']} "
                   f"frames; seat back C slides {sC['slide+'] + sC['slide-']}, sticks {sC['stick']}")
        act = ", ".join(f"{k} {v}" for k, v in rep.contacts["active"].items() if v)
        out.append(f"active bounds (frames): {act or 'none'}")
    fr = rep.friction
    if rep.method == "qp":
        out.append(f"friction: mu_B {fr.mu_B:.3g} +- {fr.sd_B:.2g}, mu_C {fr.mu_C:.3g} +- {fr.sd_C:.2g} "
                   f"({fr.source}{': ' + fr.note if fr.note else ''})")
    if rep.band_share:
        share = ", ".join(f"{k} {100 * v:.0f}%" for k, v in sorted(rep.band_share.items(), key=lambda kv: -kv[1]))
        out.append(f"band variance from: {share}")
    if rep.unsolved_frames:
        out.append(f"warning: {rep.unsolved_frames} frames could not be solved (empty rows)")
    if rep.F_aN_rmse_vs_measured is not None:
        out.append(f"G1 validation: estimated F_aN vs measured, RMSE {rep.F_aN_rmse_vs_measured:.1f} N")
    return out


def _forceplate(args) -> int:
    from ..io.config import load_config
    from ..io.csvfiles import write_table
    from ..io.forceplate import decode_forceplate
    cfg = load_config(args.config)
    if cfg.forceplate is None:
        raise TrialError(cfg.path, "missing section [forceplate] (rate_hz, gain_N_per_count, offset_counts)")
    s = decode_forceplate(args.log, cfg.forceplate, trial_dir=Path(args.config).parent)
    write_table(args.output, {"time": s.t, "F_aN": s.F_aN})
    _say(f"{args.log}: {s.frames} FootrestForce frames, {s.t.size} sample slots at {cfg.forceplate.rate_hz:g} Hz; "
         f"lost {s.lost}, invalid (Status != 0) {s.invalid}: left empty"
         + (f"; {s.duplicates} repeated counters dropped" if s.duplicates else "")
         + (f"; {s.ignored} other frames ignored" if s.ignored else ""))
    _say(f"wrote {args.output}")
    return 0


def _track(args) -> int:
    from ..io.config import load_config
    from ..io.csvfiles import write_table
    from ..io.video import markers_columns, track_video
    cfg = load_config(args.config)
    res, fps, frame = track_video(args.video, cfg, progress=sys.stderr.isatty(),
                                  overlay_frame=args.overlay_frame if args.overlay else None)
    cols = markers_columns(res, fps)
    write_table(args.output, cols)
    n = res.led_brightness.size
    found = ", ".join(f"{m} {int(np.isfinite(v[:, 0]).sum())}" for m, v in res.uv.items())
    _say(f"{args.video}: {n} frames at {fps:g} fps, sync LED first lit in frame {res.k_led} "
         f"(time zero); markers found in frames: {found} of {n}")
    _say(f"wrote {args.output}")
    if args.overlay:
        from ..plot import plot_overlay
        if frame is None:
            raise TrialError(args.video, f"no frame {args.overlay_frame} to draw the overlay on")
        k = args.overlay_frame
        plot_overlay(frame, {m: v[k] for m, v in res.uv.items()}, args.overlay, cfg.camera.led_roi,
                     title=f"frame {k} (t = {(k - res.k_led) / fps:.3f} s)")
        _say(f"wrote {args.overlay}")
    return 0


def _calibrate(args) -> int:
    from ..camera.track import homography_from_points
    from ..io.csvfiles import read_table
    need = ("x_m", "y_m", "u_px", "v_px")
    tab = read_table(args.points, allowed=lambda h: h in need + ("name",), required=need,
                     what="x_m, y_m, u_px, v_px", timed=False)
    xy = np.stack([tab.columns["x_m"], tab.columns["y_m"]], 1)
    uv = np.stack([tab.columns["u_px"], tab.columns["v_px"]], 1)
    ok = np.isfinite(xy).all(1) & np.isfinite(uv).all(1)
    if ok.sum() < 4:
        raise TrialError(args.points, f"{int(ok.sum())} complete points; a homography needs four or more")
    try:
        H, e_px, e_m = homography_from_points(xy[ok], uv[ok])
    except ValueError as exc:
        raise TrialError(args.points, str(exc)) from None
    rows = ", ".join("[" + ", ".join(f"{v:.9g}" for v in r) + "]" for r in H)
    print("[camera]")
    print(f"homography = [{rows}]   # pixel (u, v, 1) -> chair (x, y, w), metres")
    print(f"led_roi = {args.led_roi}")
    _say(f"{int(ok.sum())} points; reprojection error RMS {np.sqrt(np.mean(e_px**2)):.3f} px, "
         f"max {e_px.max():.3f} px ({1000 * np.sqrt(np.mean(e_m**2)):.2f} mm RMS in the chair frame)")
    return 0


def _open_bus(interface, channel):
    import can
    try:
        return can.Bus(interface=interface, channel=channel)
    except Exception as exc:   # python-can raises many kinds on a bad interface or channel
        raise TrialError(f"--can-interface {interface} --can-channel {channel}", f"cannot open the bus: {exc}") from None


def _live(args) -> int:
    from ..io.config import load_config
    from ..live.session import LiveSession
    cfg = load_config(args.config)
    bus = _open_bus(args.can_interface, args.can_channel)
    monitor = None
    try:
        sess = LiveSession(cfg, args.config, args.camera, bus, args.output, record_dir=args.record, lag=args.lag,
                           bands=not args.no_bands, say=_say_plain, channel_name=str(args.can_channel)[:15])
        if args.plot:   # the operator's figure, drawn by a separate process
            import subprocess
            monitor = subprocess.Popen([sys.executable, "-m", "seatforce.live.monitor", str(args.output),
                                        str(args.plot)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        st = sess.run()
    finally:
        bus.shutdown()
        if monitor is not None:
            monitor.terminate()
            monitor.wait(timeout=10)
    if args.plot:
        from ..live.monitor import draw
        draw(args.output, args.plot, window_s=1e9)
    lat = np.asarray(st.latencies)
    f = sess.force
    _say(f"{st.frames} frames, {st.rows} rows written to {args.output}"
         + (f"; latency p50 {1000 * np.percentile(lat, 50):.1f} ms, p99 {1000 * np.percentile(lat, 99):.1f} ms"
            if lat.size else "")
         + (f"; estimation skipped for {st.skipped} frames" if st.skipped else ""))
    _say(f"force plate: {f.frames} frames, lost {f.lost}, invalid {f.invalid}"
         + (f", malformed {f.malformed}" if f.malformed else "")
         + (f"; {st.force_timeouts} rows estimated without waiting longer for the force" if st.force_timeouts else ""))
    if st.camera_error:
        _say(f"warning: the camera stopped: {st.camera_error}")
    if st.bus_error:
        _say(f"warning: the bus failed: {st.bus_error}")
    if args.record:
        _say(f"recorded the session in {args.record} (trial.toml, video.avi, forceplate.log)")
    return 0


def _say_plain(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _replay(args) -> int:
    from ..io.trial import load_trial
    from ..live.replay import replay_log
    trial = load_trial(args.trial)
    if trial.forceplate_log is None:
        raise TrialError(args.trial, "no forceplate.log to replay")
    bus = _open_bus(args.can_interface, args.can_channel)
    try:
        n = replay_log(trial.forceplate_log, bus, speed=args.speed, delay_s=args.delay)
    finally:
        bus.shutdown()
    _say(f"replayed {n} frames of {trial.forceplate_log}")
    return 0


def _batch(args) -> int:
    from ..batch.run import run_batch
    rows, skipped = run_batch(args.directory, args.output, scheduler=args.scheduler, method=args.method,
                              smoother=args.smoother, redo=args.redo, progress=True, workers=args.workers)
    failed = [r for r in rows if r.get("status") != "ok"]
    _say(f"{len(rows)} trials: {len(rows) - len(failed)} ok, {len(failed)} failed"
         + (f", {skipped} already done (skipped; --redo to rerun)" if skipped else "")
         + f"; wrote {Path(args.output) / 'summary.csv'}")
    for r in failed:
        _say(f"failed: {r['trial']}: {r.get('error', '')}")
    return 0


def _sensitivity(args) -> int:
    from ..batch.run import parse_vary, run_sensitivity, write_sensitivity
    from ..plot import plot_sensitivity
    varies = [parse_vary(v) for v in args.vary]
    keys, rows = run_sensitivity(args.trial, varies, args.output, scheduler=args.scheduler, method=args.method,
                                 smoother=args.smoother, workers=args.workers)
    write_sensitivity(args.output, keys, rows)
    plot_sensitivity(keys, rows, Path(args.output) / "sensitivity.png")
    bad = [r for r in rows if r.get("status") != "ok"]
    _say(f"{len(rows)} settings ({len(bad)} failed); wrote {Path(args.output) / 'sensitivity.csv'} and sensitivity.png")
    for r in bad:
        _say(f"failed: {', '.join(f'{k}={r[k]:g}' for k in keys)}: {r.get('error', '')}")
    return 0


def _sts(args) -> int:
    from ..io.sts import load_sts_trial
    trial = load_sts_trial(args.trial)
    for w in trial.warnings:
        _say(f"warning: {w}")
    if args.sts_command == "torques":
        from ..control.run import measured_motion
        from ..io.csvfiles import write_table
        tq, meas, _, _, _ = measured_motion(trial)
        cols = {"time": trial.angles.time}
        for k in range(3):
            cols[f"T{k + 1}"] = tq.T[:, k]
        for k in range(3):
            cols[f"T{k + 1}_lo"] = tq.lo[:, k]; cols[f"T{k + 1}_hi"] = tq.hi[:, k]
        if tq.f is not None:
            cols["support_N"] = tq.f
        write_table(args.output, cols)
        rep = tq.report
        _say(f"{trial.name}: {tq.t.size} frames; noise sd {rep['meas_sd_deg']:.3g} deg ({rep['meas_sd_from']}); "
             f"{rep['missing']} missing, {rep['rejected_glitches']} glitches rejected; measured J {meas.J:.4g}, "
             f"mean |T| {meas.mean_abs_T:.1f} N m")
    elif args.sts_command == "learn":
        from tqdm import tqdm
        from ..control.qlearning import QLearningOptions
        from ..control.run import run_learn
        total = args.episodes or QLearningOptions().episodes
        with tqdm(total=total, desc="Q-learning", unit="episode", disable=not sys.stderr.isatty()) as bar:
            motion, meas = run_learn(trial, args.output, episodes=args.episodes, seed=args.seed,
                                     progress=bar.update)
        _say(f"learned: J {motion.J:.4g} (measured {meas.J:.4g}), mean |T| {motion.mean_abs_T:.1f} N m "
             f"(measured {meas.mean_abs_T:.1f})")
    else:
        from tqdm import tqdm
        from ..control.run import run_optimal
        with tqdm(desc="optimising", unit="iteration", disable=not sys.stderr.isatty()) as bar:
            motion, meas = run_optimal(trial, args.output, progress=lambda: bar.update(1))
        _say(f"optimal: J {motion.J:.4g} (measured {meas.J:.4g}), mean |T| {motion.mean_abs_T:.1f} N m "
             f"(measured {meas.mean_abs_T:.1f})")
    _say(f"wrote {args.output}")
    return 0


def _simulate(args) -> int:
    from ..sim.simulate import SimOptions, simulate, write_trial
    opts = SimOptions(kind=args.kind, duration=args.duration, fps=args.fps, seed=args.seed,
                      gaps=args.gaps, outliers=args.outliers, one_angle=args.one_angle,
                      markers=args.markers)
    sim = simulate(opts)
    write_trial(sim, args.output)
    _say(f"wrote trial {args.output} ({args.kind}, {sim.truth['time'].size} frames)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="seatforce", description="Forces of a seated person's body on the chair.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    q = sub.add_parser("identify", help="identify forces and torques of a trial")
    q.add_argument("trial", help="trial directory (holds trial.toml)")
    q.add_argument("-o", "--output", required=True, help="forces.csv to write")
    q.add_argument("--method", choices=("qp", "exact"), default="qp",
                   help="qp (default): constrained estimate with bands; exact: the paper's G1/G2 solve")
    q.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman",
                   help="kalman (default): RTS smoother through the closed chain; "
                        "poly4: the paper's 4th-order polynomial fits")
    q.add_argument("--no-bands", action="store_true", help="leave out the _lo/_hi band columns")
    q.add_argument("--plot", metavar="FILE.png", help="also draw the forces with their bands")
    q.add_argument("--diagnostics", metavar="FILE.csv",
                   help="per frame: seat contact, whether each contact slides or sticks, which bounds are active")
    q.add_argument("--report", metavar="FILE.json",
                   help="the run's facts as one JSON object (solver status, friction used, noise levels, "
                        "missing samples, timings; docs/report.md)")
    q.add_argument("--window-frames", type=int, metavar="N",
                   help="identify in overlapping windows of N frames (bounded memory; docs/long-recordings.md); "
                        "default: windows of 5000 above 20000 frames; 0: always one solve")
    q.add_argument("--scheduler", help="tcp://host:port of a running Dask scheduler for the windows "
                                       "(default: this process, one window after another)")
    q.add_argument("--workers", type=int, help="solve the windows on a local Dask cluster of N worker processes "
                                               "(default: this process, one window after another)")
    q.set_defaults(func=_identify)

    f = sub.add_parser("forceplate", help="decode a force-plate CAN log into footrest.csv")
    f.add_argument("log", help="CAN log (candump -L .log, or any format python-can reads)")
    f.add_argument("--config", required=True, help="trial.toml with [forceplate]")
    f.add_argument("-o", "--output", required=True, help="footrest.csv to write")
    f.set_defaults(func=_forceplate)

    k = sub.add_parser("track", help="track the markers and the sync LED of a video into markers.csv")
    k.add_argument("video", help="video file (AVI/MJPG, MP4, anything OpenCV reads)")
    k.add_argument("--config", required=True, help="trial.toml with [camera] and [markers]")
    k.add_argument("-o", "--output", required=True, help="markers.csv to write")
    k.add_argument("--overlay", metavar="FILE.png", help="draw the tracked markers on a frame")
    k.add_argument("--overlay-frame", type=int, default=0, help="which frame to draw (default 0)")
    k.set_defaults(func=_track)

    c = sub.add_parser("calibrate-camera", help="homography from points with known chair and pixel positions")
    c.add_argument("points", help="CSV with columns x_m,y_m,u_px,v_px (and optionally name)")
    c.add_argument("--led-roi", default="[8, 8, 24, 24]", help="led_roi to write beside it")
    c.set_defaults(func=_calibrate)

    lv = sub.add_parser("live", help="identify live from a camera and a CAN bus")
    lv.add_argument("--config", required=True, help="trial.toml of the session")
    lv.add_argument("--camera", required=True, help="device index, stream URL, or a video file (played at its rate)")
    lv.add_argument("--can-interface", required=True, help="python-can interface (socketcan, udp_multicast, ...)")
    lv.add_argument("--can-channel", required=True, help="channel (can0, a multicast group, ...)")
    lv.add_argument("-o", "--output", required=True, help="live.csv, one row per frame as estimated")
    lv.add_argument("--record", metavar="DIR", help="save the session as a trial directory as it goes")
    lv.add_argument("--lag", type=int, default=6, help="frames of fixed lag of the smoother (default 6)")
    lv.add_argument("--no-bands", action="store_true")
    lv.add_argument("--plot", metavar="FILE.png", help="the operator's figure, redrawn every 2 s (scrolling)")
    lv.set_defaults(func=_live)

    rp = sub.add_parser("replay", help="play a trial's forceplate.log onto a CAN bus at its own pace")
    rp.add_argument("trial")
    rp.add_argument("--can-interface", required=True)
    rp.add_argument("--can-channel", required=True)
    rp.add_argument("--speed", type=float, default=1.0)
    rp.add_argument("--delay", type=float, default=0.0, help="seconds to wait before the first frame")
    rp.set_defaults(func=_replay)

    b = sub.add_parser("batch", help="identify every trial under a folder on Dask")
    b.add_argument("directory")
    b.add_argument("-o", "--output", required=True, help="OUT: OUT/<trial>/forces.csv and OUT/summary.csv")
    b.add_argument("--scheduler", help="tcp://host:port of a running Dask scheduler (default: a local cluster)")
    b.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    b.add_argument("--method", choices=("qp", "exact"), default="qp")
    b.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman")
    b.add_argument("--redo", action="store_true", help="rerun trials already done")
    b.set_defaults(func=_batch)

    se = sub.add_parser("sensitivity", help="identify a trial over a grid of trial.toml parameters on Dask")
    se.add_argument("trial")
    se.add_argument("--vary", action="append", required=True, metavar="KEY=START:STOP:COUNT",
                    help="e.g. mu_C=0.2:0.4:5 or chair.footrest_deg=15:45:4 (repeatable: a grid)")
    se.add_argument("-o", "--output", required=True)
    se.add_argument("--scheduler")
    se.add_argument("--workers", type=int)
    se.add_argument("--method", choices=("qp", "exact"), default="qp")
    se.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman")
    se.set_defaults(func=_sensitivity)

    st = sub.add_parser("sts", help="sit-to-stand (seed 001)")
    stsub = st.add_subparsers(dest="sts_command", required=True, parser_class=_Parser)
    for name, hlp in (("torques", "joint torques of the measured motion, with 95 % bands"),
                      ("learn", "the paper's Q-learning controller"),
                      ("optimal", "minimum-cost motion by trajectory optimisation")):
        sp = stsub.add_parser(name, help=hlp)
        sp.add_argument("trial")
        sp.add_argument("-o", "--output", required=True)
        if name == "learn":
            sp.add_argument("--episodes", type=int, default=None)
            sp.add_argument("--seed", type=int, default=0)
        sp.set_defaults(func=_sts)

    s = sub.add_parser("simulate", help="write a synthetic trial with known truth")
    s.add_argument("output", help="trial directory to create")
    s.add_argument("--kind", default="thrust", choices=("push", "thrust", "rocking", "liftoff", "long"))
    s.add_argument("--duration", type=float, default=None)
    s.add_argument("--fps", type=float, default=60.0)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--gaps", type=int, default=0, help="number of gaps of several frames")
    s.add_argument("--outliers", type=int, default=0, help="number of tracking glitches")
    s.add_argument("--one-angle", action="store_true", help="write only theta2")
    s.add_argument("--markers", action="store_true", help="write markers.csv instead of angles.csv")
    s.set_defaults(func=_simulate)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except TrialError as exc:
        print(f"seatforce: error: {exc}", file=sys.stderr)
        return 2
    except EstimationError as exc:
        print(f"seatforce: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("seatforce: interrupted", file=sys.stderr)
        return 130


def entry() -> None:  # pragma: no cover
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
