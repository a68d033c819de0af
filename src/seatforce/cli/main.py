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
        each = (f"mu_B {fr.source_B}, mu_C {fr.source_C}; " if fr.source_B != fr.source_C else "")
        corr = f", correlation {fr.corr_BC:+.2f}" if fr.corr_BC else ""
        out.append(f"friction: mu_B {fr.mu_B:.3g} +- {fr.sd_B:.2g}, mu_C {fr.mu_C:.3g} +- {fr.sd_C:.2g}{corr} "
                   f"({fr.source}: {each}{fr.note})")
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


def _serve_address(text: str):
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise TrialError("--serve", f"expected HOST:PORT (e.g. 127.0.0.1:8765), got {text!r}")
    return host, int(port)


def _live(args) -> int:
    from ..io.config import load_config
    from ..live.core import LiveOptions
    from ..live.session import LiveSession, summary_lines
    cfg = load_config(args.config)
    serve = _serve_address(args.serve) if args.serve else None
    bus = _open_bus(args.can_interface, args.can_channel)
    monitor = None
    try:
        sess = LiveSession(cfg, args.config, args.camera, bus, args.output, record_dir=args.record,
                           opts=LiveOptions(lag=args.lag, bands=not args.no_bands), say=_say_plain,
                           channel_name=str(args.can_channel)[:15], serve=serve)
        if args.plot:   # the operator's figure, drawn by a separate process
            import subprocess
            monitor = subprocess.Popen([sys.executable, "-m", "seatforce.live.monitor", str(args.output),
                                        str(args.plot)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sess.run()
    finally:
        bus.shutdown()
        if monitor is not None:
            monitor.terminate()
            monitor.wait(timeout=10)
    if args.plot:
        from ..live.monitor import draw
        draw(args.output, args.plot, window_s=1e9)
    for line in summary_lines(sess):
        _say(line)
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
        _sts_torques(args, trial)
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


def _export_opensim(args) -> int:
    from ..io.opensim import export_seated, read_forces
    from ..io.trial import load_trial
    trial = load_trial(args.trial)
    for w in trial.config.warnings:
        _say(f"warning: {w}")
    if args.forces:
        cols = read_forces(args.forces)
        src = args.forces
    else:
        from ..io.outputs import forces_columns
        from ..pipeline import identify
        ident = identify(trial, bands=False)
        cols = forces_columns(ident, bands=False)
        src = f"seatforce identify ({ident.report.solve})"
    files = export_seated(args.output, trial.config, cols)
    _say(f"{trial.name}: {len(cols['time'])} frames, loads from {src}")
    _say("OpenSim coordinates: ankle_angle = theta1, knee_angle = theta2 - theta1, hip_angle = theta3 - theta2; "
         "knee_angle_moment = tau_k, hip_angle_moment = tau_h (ground = the chair frame)")
    _say(f"wrote {', '.join(p.name for k, p in files.items() if k != 'output')} in {args.output}; "
         f"run {files['setup'].name} with OpenSim's InverseDynamicsTool to get {files['output'].name}")
    return 0


def _sts_torques(args, trial) -> None:
    from ..control.run import measured_motion
    from ..control.standing import standing_phase
    from ..io.csvfiles import write_table
    from ..io.sts import torques_columns
    tq, _, _, _, _ = measured_motion(trial)
    an = standing_phase(trial, tq, whole_trial=args.whole_trial)
    write_table(args.output, torques_columns(trial, tq, an))
    rep = tq.report
    if an.seat_off is not None:
        _say(f"seat-off at {an.seat_off:.3f} s (from the {an.seat_off_from}"
             + (f": vertical load below 5 % of body weight, {an.report['weight_N']:.0f} N)"
                if an.seat_off_from == "seat plate" else ": the hip's rise)"))
    else:
        _say("seat-off not found (" + ("the seat plate never unloads" if an.seat_off_from == "seat plate"
                                       else "the hip never rises 1 cm") + "): the whole trial is analysed")
    phase = "the whole trial" if args.whole_trial or an.seat_off is None else "the standing phase"
    _say(f"{trial.name}: {tq.t.size} frames, {int(an.phase.sum())} in {phase}; noise sd {rep['meas_sd_deg']:.3g} deg "
         f"({rep['meas_sd_from']}); {rep['missing']} missing, {rep['rejected_glitches']} glitches rejected; "
         f"measured J {an.measured.J:.4g}, mean |T| {an.measured.mean_abs_T:.1f} N m over {phase}")
    for name in ("feet", "seat"):
        if f"{name}_samples" in an.report:
            _say(f"{name} plate: {an.report[f'{name}_missing']} of {an.report[f'{name}_samples']} samples missing"
                 " (left out, not filled)")
    if an.residual is not None:
        r = an.residual
        if r.get("GRF_x") is None:
            _say("feet plate: no sample inside the analysed phase to compare with")
        else:
            _say(f"feet plate, implied - measured over {r['frames']} frames: RMS GRF_x {r['GRF_x']:.1f} N, "
                 f"GRF_y {r['GRF_y']:.1f} N" + (f", COP_x {1000 * r['COP_x']:.1f} mm" if r.get("COP_x") is not None
                                               else ""))


def _sts_export(args) -> int:
    from ..control.run import measured_motion
    from ..control.standing import standing_phase
    from ..io.opensim import export_sts
    from ..io.sts import load_sts_trial
    trial = load_sts_trial(args.trial)
    for w in trial.warnings:
        _say(f"warning: {w}")
    tq, _, _, _, _ = measured_motion(trial)
    an = standing_phase(trial, tq, whole_trial=args.whole_trial)
    t = trial.angles.time
    rows = np.flatnonzero(an.phase)
    files = export_sts(args.output, trial.name, trial.body, t, tq.phi, support=trial.support, f=tq.f,
                       time_range=(float(t[rows[0]]), float(t[rows[-1]])))
    _say(f"{trial.name}: {t.size} frames; inverse dynamics over {t[rows[0]]:.3f}..{t[rows[-1]]:.3f} s"
         + (f" (from seat-off, {an.seat_off_from})" if an.seat_off is not None and not args.whole_trial else ""))
    _say("OpenSim coordinates: ankle_angle = phi1, knee_angle = phi2 - phi1, hip_angle = phi3 - phi2; "
         "ankle/knee/hip_angle_moment = T1/T2/T3 (ground: x forward, y up, origin at the ankle)")
    _say(f"wrote {', '.join(p.name for k, p in files.items() if k != 'output')} in {args.output}; "
         f"run {files['setup'].name} with OpenSim's InverseDynamicsTool to get {files['output'].name}")
    return 0


def _simulate(args) -> int:
    from ..sim.simulate import SimOptions, simulate, write_trial
    from ..sim.simulate import MEASURABLE
    measure = tuple(q.strip() for q in (args.measure or "").split(",") if q.strip())
    bad = [q for q in measure if q not in MEASURABLE]
    if bad:
        raise TrialError(f"--measure {args.measure}", f"cannot measure {', '.join(bad)}: "
                         f"any of {', '.join(MEASURABLE)} (F_aN is always measured)")
    opts = SimOptions(kind=args.kind, duration=args.duration, fps=args.fps, seed=args.seed,
                      gaps=args.gaps, outliers=args.outliers, one_angle=args.one_angle,
                      markers=args.markers, measure=tuple(dict.fromkeys(measure)),
                      mu_from_prior=args.mu_from_prior)
    sim = simulate(opts)
    write_trial(sim, args.output)
    _say(f"wrote trial {args.output} ({args.kind}, {sim.truth['time'].size} frames"
         + (f"; measured also {', '.join(opts.measure)}" if opts.measure else "")
         + (f"; true mu_B {sim.mu_true[0]:.3f}, mu_C {sim.mu_true[1]:.3f}" if opts.mu_from_prior is not None else "")
         + ")")
    return 0


def _smooth(args) -> int:
    import os
    from ..io.smoothed import parse_sd, read_channels, write_smoothed
    from ..kinematics.channels import smooth_channels
    out = Path(args.output)
    if out.exists() and os.path.samefile(out, args.input) or out.resolve() == Path(args.input).resolve():
        raise TrialError(f"-o {args.output}", "is the input file: choose another output")
    if out.is_dir():
        raise TrialError(f"-o {args.output}", "is a directory")
    t, names, y = read_channels(args.input)
    sd = parse_sd(args.sd, names)
    try:
        res = smooth_channels(t, y, names, noise_sd=sd)
    except ValueError as exc:
        raise TrialError(args.input, f"cannot smooth: {exc}") from None
    write_smoothed(out, res)
    for k, c in enumerate(names):
        _say(f"{c}: noise sd {res.noise_sd[k]:.4g} ({res.noise_source[k]}); {int(res.missing[k])} missing and "
             f"{int(res.rejected[k])} rejected as glitches, {int(res.missing[k] + res.rejected[k])} samples bridged")
    _say(f"wrote {args.output}: {t.size} rows, {len(names)} channels")
    return 0


def _simulate_lab(args) -> int:
    from pathlib import Path as _P
    truth = _P(args.truth) if args.truth else None
    if args.sts:
        from ..sim.lab import StsLabOptions, write_sts_lab_trial
        write_sts_lab_trial(args.output, StsLabOptions(seed=args.seed, fps=args.fps or 100.0),
                            seat_plate=not args.no_seat_plate, truth_file=truth, platforms=args.platforms)
        _say(f"wrote sit-to-stand lab trial {args.output} (trial.toml with [subject] only, trial.c3d)")
        return 0
    from ..sim.lab import c3d_held, write_lab_trial
    from ..sim.simulate import SimOptions, simulate
    fps = args.fps or (100.0 if args.format == "c3d" else 60.0)
    sim = simulate(SimOptions(kind=args.kind, fps=fps, seed=args.seed, markers=True))
    if args.format == "c3d":
        sim = c3d_held(sim)
    write_lab_trial(sim, args.output, fmt=args.format, truth_file=truth)
    _say(f"wrote seated lab trial {args.output} ({args.kind}, {args.format}, {sim.t_frames.size} frames)")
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
    lv.add_argument("--serve", metavar="HOST:PORT", help="serve the operator's page at http://HOST:PORT/ "
                    "(e.g. 127.0.0.1:8765; default off)")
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
        if name == "torques":
            sp.add_argument("--whole-trial", action="store_true",
                            help="torques and J over the whole trial, not only from seat-off")
        if name == "learn":
            sp.add_argument("--episodes", type=int, default=None)
            sp.add_argument("--seed", type=int, default=0)
        sp.set_defaults(func=_sts)
    sx = stsub.add_parser("export-opensim", help="the trial as an OpenSim session: model, motion, ID setup")
    sx.add_argument("trial")
    sx.add_argument("-o", "--output", required=True, metavar="DIR")
    sx.add_argument("--whole-trial", action="store_true", help="inverse dynamics over the whole trial, "
                    "not only from seat-off")
    sx.set_defaults(func=_sts_export)

    eo = sub.add_parser("export-opensim", help="the trial as an OpenSim session: model, motion, loads, ID setup")
    eo.add_argument("trial", help="trial directory (holds trial.toml)")
    eo.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write the session into")
    eo.add_argument("--forces", metavar="forces.csv", help="loads from this forces.csv (default: identify the trial)")
    eo.set_defaults(func=_export_opensim)

    sm = sub.add_parser("smooth", help="smooth the channels of a CSV (value, rates, accelerations, 95 % bands)")
    sm.add_argument("input", help="CSV with a time column and numeric channels")
    sm.add_argument("-o", "--output", required=True, help="CSV to write")
    sm.add_argument("--sd", action="append", metavar="COLUMN=VALUE", default=[],
                    help="fix a channel's noise sd (its unit); others are estimated")
    sm.set_defaults(func=_smooth)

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
    s.add_argument("--measure", metavar="Q[,Q]", help="extra sensors: F_aT (footrest.csv), F_CN (seatback.csv), "
                                                       "F_BN (seat.csv), e.g. F_aT,F_CN")
    s.add_argument("--mu-from-prior", type=int, metavar="SEED", default=None,
                   help="draw the true mu_B, mu_C from trial.toml's prior (0.3 +- 0.1) with this seed")
    s.set_defaults(func=_simulate)

    sl = sub.add_parser("simulate-lab", help="write a synthetic trial as a lab records it (C3D, or TRC + MOT)")
    sl.add_argument("output", help="trial directory to create")
    sl.add_argument("--sts", action="store_true", help="a sit-to-stand with feet and seat plates ([subject] only)")
    sl.add_argument("--format", choices=("c3d", "trc"), default="c3d", help="seated: C3D (default) or TRC + MOT")
    sl.add_argument("--kind", default="thrust", choices=("push", "thrust", "rocking", "liftoff", "long"))
    sl.add_argument("--fps", type=float, default=None, help="marker rate (default 100 Hz; 60 Hz for TRC)")
    sl.add_argument("--seed", type=int, default=0)
    sl.add_argument("--no-seat-plate", action="store_true", help="sit-to-stand without the seat plate")
    sl.add_argument("--platforms", action="store_true",
                    help="sit-to-stand: the plates as C3D force platforms (FORCE_PLATFORM) instead of channels")
    sl.add_argument("--truth", metavar="FILE.csv", help="also write the truth (outside the trial: no CSV in it)")
    sl.set_defaults(func=_simulate_lab)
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
