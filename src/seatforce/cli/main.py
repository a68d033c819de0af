"""``seatforce``: the command line (FORMATS.md, "Commands").

A user's mistake gets one line on stderr naming the file, row or key and the
problem, exit status 2, and no output file.  Every option is checked where it
enters (an argparse ``type``), every output path before anything runs
(:func:`~seatforce.writers.atomic.check_outputs`: not an input, a writable place, a
known figure format), and all the outputs of a run appear together at the end
or not at all (:class:`~seatforce.writers.atomic.OutputSet`), also on Ctrl-C and
SIGTERM.  Heavy imports happen inside the commands, so that Ctrl-C during
start-up is one line too.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import TrialError


EXTRAS = {"cv2": "camera", "can": "can", "cantools": "can", "msgpack": "can", "dask": "batch",
          "distributed": "batch", "cvxpy": "check", "filterpy": "check", "ezc3d": "lab", "opensim": "opensim"}
"""Optional imports -> the pyproject extra that installs them."""

SIMULATE_FILES = {"trial.toml", "angles.csv", "markers.csv", "footrest.csv", "seatback.csv", "seat.csv", "truth.csv"}
"""What ``seatforce simulate`` writes: a folder holding only these is an earlier output, replaced whole."""

LAB_FILES = {"trial.toml", "trial.c3d", "markers.trc", "plate.mot"}
"""What ``seatforce simulate-lab`` writes (likewise)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for a bad file
        self.exit(2, f"seatforce: error: {message}\n")


def _say(msg: str) -> None:
    print(f"seatforce: {msg}", file=sys.stderr)


def _number(text: str) -> float:
    """A float written plainly (no '1_3', no hex): argparse type helper."""
    from ..readers.csv import parse_number

    try:
        v = parse_number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def _ranged(kind, *, lo=None, hi=None, lo_open=False, what=""):
    """An argparse type: a number of ``kind`` (int or float) within [lo, hi]
    (``lo_open``: > lo)."""
    def parse(text: str):
        v = _number(text)
        if kind is int:
            if v != int(v) or any(c in text for c in ".eE"):
                raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}")
            v = int(v)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"must be {'>' if lo_open else '>='} {lo:g}{what}, got {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"must be at most {hi:g}{what}, got {text!r}")
        return v
    parse.__name__ = "integer" if kind is int else "number"
    return parse


def _led_roi(text: str) -> str:
    """--led-roi: four whole numbers x, y, width, height (brackets and commas optional)."""
    import re
    parts = [p for p in re.split(r"[\s,]+", text.strip().strip("[]").strip()) if p]
    if len(parts) != 4 or not all(re.fullmatch(r"\d+", p) for p in parts):
        raise argparse.ArgumentTypeError(f"expected four whole pixel numbers x, y, width, height, got {text!r}")
    x, y, w, h = (int(p) for p in parts)
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"width and height must be > 0, got {text!r}")
    return f"[{x}, {y}, {w}, {h}]"


def _scheduler(text: str) -> str:
    """--scheduler: a Dask address protocol://host:port."""
    import re
    if not re.fullmatch(r"(tcp|tls|ucx|inproc|ws|wss)://[A-Za-z0-9_.\-\[\]:]+(:\d+)?/?", text.strip()):
        raise argparse.ArgumentTypeError(f"expected a Dask scheduler address like tcp://host:8786, got {text!r}")
    return text.strip()


def _trial_inputs(trial) -> list[Path]:
    """Every file a seated trial run may read (an output must be none of them)."""
    from ..readers.trial import VIDEO_NAMES

    d = Path(trial.directory)
    files = [d / "trial.toml", *(d / v for v in trial.config.files.values() if isinstance(v, str) and v),
             *(d / nm for nm in VIDEO_NAMES)]
    for p in (trial.video, trial.forceplate_log):
        if p:
            files.append(Path(p))
    fp = trial.config.forceplate
    if fp is not None and fp.dbc:
        files.append(d / fp.dbc)
    return files


def _identify(args) -> int:
    from ..writers.atomic import OutputSet, check_outputs

    from ..writers.forces import write_forces

    from ..readers.trial import load_trial

    from ..pipeline import identify
    from ..windowed import WindowOptions
    if args.window_frames is not None and args.window_frames < 0:
        raise TrialError("--window-frames", f"must be 0 (one solve) or a number of frames, not {args.window_frames}")
    outputs = {"-o": args.output, "--diagnostics": args.diagnostics, "--plot": args.plot, "--report": args.report}
    check_outputs(outputs, make_dirs=True, plots=("--plot",))
    trial = load_trial(args.trial)
    check_outputs(outputs, _trial_inputs(trial), make_dirs=True, plots=("--plot",))
    for w in trial.config.warnings:
        _say(f"warning: {w}")
    tty = sys.stderr.isatty()
    win = WindowOptions(frames=args.window_frames, scheduler=args.scheduler, workers=args.workers, progress=tty)
    ident = identify(trial, method=args.method, smoother=args.smoother, bands=not args.no_bands, windows=win)
    with OutputSet() as out:   # forces.csv, diagnostics, the figure and the report appear together
        write_forces(out.path(args.output), ident, bands=not args.no_bands)
        diagnostics = args.diagnostics if args.diagnostics and ident.estimate.contacts is not None else None
        if diagnostics:
            from ..writers.forces import write_diagnostics

            write_diagnostics(out.path(diagnostics), ident)
        if args.plot:
            from ..plot import plot_forces
            plot_forces(ident, out.path(args.plot))
        if args.report:
            from ..writers.forces import write_report

            write_report(out.path(args.report), ident.report)
    for line in report_lines(ident.report):
        _say(line)
    for w in ident.report.warnings:
        if w not in trial.config.warnings:
            _say(f"warning: {w}")
    if args.diagnostics and not diagnostics:
        _say("warning: --diagnostics needs --method qp; none written")
    _say("wrote " + ", ".join(str(p) for p in out.committed))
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
    from ..readers.config import load_config

    from ..writers.csv import write_table

    from ..readers.forceplate import decode_forceplate

    from ..writers.atomic import check_outputs
    from ..readers.files import require_file

    from ..readers.forceplate import dbc_path

    cfg = load_config(args.config)
    if cfg.forceplate is None:
        raise TrialError(cfg.path, "missing section [forceplate] (rate_hz, gain_N_per_count, offset_counts)")
    require_file(args.log)
    check_outputs({"-o": args.output}, [args.log, args.config, dbc_path(cfg.forceplate, Path(args.config).parent)],
                  make_dirs=True)
    s = decode_forceplate(args.log, cfg.forceplate, trial_dir=Path(args.config).parent)
    write_table(args.output, {"time": s.t, "F_aN": s.F_aN})
    _say(f"{args.log}: {s.frames} FootrestForce frames, {s.t.size} sample slots at {cfg.forceplate.rate_hz:g} Hz; "
         f"lost {s.lost}, invalid (Status != 0) {s.invalid}: left empty"
         + (f"; {s.duplicates} repeated counters dropped" if s.duplicates else "")
         + (f"; {s.ignored} other frames ignored" if s.ignored else ""))
    _say(f"wrote {args.output}")
    return 0


def _track(args) -> int:
    from ..readers.config import load_config

    from ..writers.csv import write_table

    import numpy as np
    from ..writers.atomic import OutputSet, check_outputs
    from ..readers.files import require_file

    from ..readers.video import markers_columns, track_video

    cfg = load_config(args.config)
    require_file(args.video)
    check_outputs({"-o": args.output, "--overlay": args.overlay}, [args.video, args.config], make_dirs=True,
                  plots=("--overlay",))
    res, fps, frame = track_video(args.video, cfg, progress=sys.stderr.isatty(),
                                  overlay_frame=args.overlay_frame if args.overlay else None)
    n = res.led_brightness.size
    if args.overlay and frame is None:
        raise TrialError(f"--overlay-frame {args.overlay_frame}",
                         f"{args.video} has {n} frames (0 to {n - 1}); nothing written")
    cols = markers_columns(res, fps)
    with OutputSet() as out:
        write_table(out.path(args.output), cols)
        if args.overlay:
            from ..plot import plot_overlay
            k = args.overlay_frame
            plot_overlay(frame, {m: v[k] for m, v in res.uv.items()}, out.path(args.overlay), cfg.camera.led_roi,
                         title=f"frame {k} (t = {(k - res.k_led) / fps:.3f} s)")
    found = ", ".join(f"{m} {int(np.isfinite(v[:, 0]).sum())}" for m, v in res.uv.items())
    _say(f"{args.video}: {n} frames at {fps:g} fps, sync LED first lit in frame {res.k_led} "
         f"(time zero); markers found in frames: {found} of {n}")
    if res.frames_declared is not None and res.frames_declared > n:
        _say(f"warning: {args.video}: the header declares {res.frames_declared} frames, only {n} could be read "
             f"({res.frames_declared - n} missing at the end: a truncated or corrupt file)")
    _say("wrote " + ", ".join(str(p) for p in out.committed))
    return 0


def _calibrate(args) -> int:
    import numpy as np
    from ..camera.track import homography_from_points
    from ..readers.csv import read_table

    need = ("x_m", "y_m", "u_px", "v_px")
    tab = read_table(args.points, allowed=lambda h: h in need + ("name",), required=need,
                     what="x_m, y_m, u_px, v_px (and optionally name)", timed=False, text=("name",))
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
    from ..writers.atomic import check_outputs
    from ..readers.files import require_file

    from ..readers.config import load_config

    from ..live.core import LiveOptions
    from ..live.session import LiveSession, live_report, summary_lines
    cfg = load_config(args.config)
    serve = _serve_address(args.serve) if args.serve else None
    camera_file = None if str(args.camera).isdigit() or "://" in str(args.camera) else args.camera
    if camera_file is not None:
        require_file(camera_file)
    # live writes each row as it is estimated (no staging): its directory must exist already
    check_outputs({"-o": args.output, "--plot": args.plot, "--report": args.report}, [args.config, camera_file],
                  plots=("--plot",))
    if args.record:
        rec = Path(args.record)
        if rec.exists() and not rec.is_dir():
            raise TrialError(f"--record {args.record}", "exists and is not a directory")
        for p in (args.config, camera_file, args.output, args.plot):
            if p and rec.exists() and Path(p).resolve().parent == rec.resolve():
                raise TrialError(f"--record {args.record}", f"holds {p}, which the recording would overwrite")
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
    if args.report:
        from ..writers.forces import write_report

        write_report(args.report, live_report(sess, config=args.config, recording=args.record))
        _say(f"wrote {args.report}")
    return 0


def _say_plain(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _replay(args) -> int:

    from ..readers.config import load_config

    from ..readers.forceplate import read_messages

    from ..live.replay import replay_log
    d = Path(args.trial)
    if not d.is_dir():
        raise TrialError(d, "no such trial directory")
    log = d / load_config(d / "trial.toml").files["forceplate"]   # the log alone is enough: no kinematics needed
    if not log.exists():
        raise TrialError(args.trial, f"no {log.name} to replay")
    read_messages(log)   # a garbage line or a binary file: one line before the bus opens
    bus = _open_bus(args.can_interface, args.can_channel)
    try:
        n = replay_log(log, bus, speed=args.speed, delay_s=args.delay)
    finally:
        bus.shutdown()
    _say(f"replayed {n} frames of {log}")
    return 0


def _batch(args) -> int:
    from ..batch.run import find_trials, run_batch
    from ..writers.atomic import check_outputs

    root, out = Path(args.directory), Path(args.output)
    find_trials(root)
    if out.exists() and not out.is_dir():
        raise TrialError(f"-o {args.output}", "exists and is not a directory")
    check_outputs({"-o": out / "summary.csv"}, [p for p in (root / "trial.toml",)], make_dirs=True)
    rows, skipped = run_batch(args.directory, args.output, scheduler=args.scheduler, method=args.method,
                              smoother=args.smoother, redo=args.redo, progress=sys.stderr.isatty(),
                              workers=args.workers)
    failed = [r for r in rows if r.get("status") != "ok"]
    _say(f"{len(rows)} trials: {len(rows) - len(failed)} ok, {len(failed)} failed"
         + (f", {skipped} already done (skipped; --redo to rerun)" if skipped else "")
         + f"; wrote {Path(args.output) / 'summary.csv'}")
    for r in failed:
        _say(f"failed: {r['trial']}: {r.get('error', '')}")
    return 0


def _sensitivity(args) -> int:
    from ..batch.run import parse_vary, run_sensitivity, write_sensitivity
    from ..writers.atomic import OutputSet, check_outputs

    from ..readers.config import load_config

    from ..plot import plot_sensitivity
    varies = [parse_vary(v) for v in args.vary]
    d, out_dir = Path(args.trial), Path(args.output)
    load_config(d / "trial.toml")   # a malformed or binary trial.toml: one line before any work
    if out_dir.exists() and not out_dir.is_dir():
        raise TrialError(f"-o {args.output}", "exists and is not a directory")
    csv_path, png_path = out_dir / "sensitivity.csv", out_dir / "sensitivity.png"
    inputs = [p for p in d.iterdir() if p.is_file()] if d.is_dir() else []
    check_outputs({"-o": csv_path, "sensitivity.png": png_path}, inputs, make_dirs=True)
    keys, rows = run_sensitivity(args.trial, varies, args.output, scheduler=args.scheduler, method=args.method,
                                 smoother=args.smoother, workers=args.workers, progress=sys.stderr.isatty())
    bad = [r for r in rows if r.get("status") != "ok"]
    if len(bad) == len(rows):
        reasons = sorted({str(r.get("error", "unknown")) for r in bad})
        raise TrialError(args.trial, f"every one of the {len(rows)} settings failed; nothing written: "
                         + "; ".join(reasons[:3]) + (f" (and {len(reasons) - 3} other reasons)" if len(reasons) > 3
                                                     else ""))
    with OutputSet() as out:
        write_sensitivity(out.path(csv_path), keys, rows)
        plot_sensitivity(keys, rows, out.path(png_path))
    _say(f"{len(rows)} settings ({len(bad)} failed); wrote {csv_path} and sensitivity.png")
    for r in bad:
        _say(f"failed: {', '.join(f'{k}={r[k]:g}' for k in keys)}: {r.get('error', '')}")
    return 0


def _sts(args) -> int:
    from ..writers.atomic import check_outputs

    from ..readers.sts import load_sts_trial

    trial = load_sts_trial(args.trial)
    outputs = {"-o": args.output}
    if args.sts_command == "torques":
        outputs["--report"] = args.report
    else:
        o = Path(args.output)
        outputs["trajectory"] = o.with_name(o.stem + "_trajectory.csv")
    check_outputs(outputs, [trial.path, trial.angles.path], make_dirs=True)
    for w in trial.warnings:
        _say(f"warning: {w}")
    if args.sts_command == "torques":
        _sts_torques(args, trial)
    elif args.sts_command == "learn":
        from tqdm import tqdm
        from ..control.qlearning import QLearningOptions
        from ..control.run import run_learn
        total = args.episodes if args.episodes is not None else QLearningOptions().episodes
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


def _session_folder(name) -> None:
    """An export's output folder: a directory (new or existing) one can write in."""
    from ..writers.atomic import check_outputs

    d = Path(name)
    if str(name).strip() == "":
        raise TrialError("-o", "empty folder name")
    if d.exists() and not d.is_dir():
        raise TrialError(f"-o {name}", "exists and is not a directory")
    check_outputs({f"-o {name}": d / "session"}, make_dirs=True)


def _export_opensim(args) -> int:
    from ..readers.files import require_file

    from ..writers.opensim import export_seated
    from ..readers.results import read_forces

    from ..readers.trial import load_trial

    _session_folder(args.output)
    if args.forces:
        require_file(args.forces)
    trial = load_trial(args.trial)
    for w in trial.config.warnings:
        _say(f"warning: {w}")
    if args.forces:
        cols = read_forces(args.forces)
        src = args.forces
    else:
        from ..writers.forces import forces_columns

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
    from ..writers.csv import write_table

    from ..writers.sts import torques_columns

    from ..writers.atomic import OutputSet

    tq, _, _, _, _ = measured_motion(trial)
    an = standing_phase(trial, tq, whole_trial=args.whole_trial)
    with OutputSet() as out:     # torques.csv and the report appear together
        write_table(out.path(args.output), torques_columns(trial, tq, an))
        if args.report:
            from ..writers.forces import write_report

            from ..writers.sts import torques_report

            write_report(out.path(args.report), torques_report(trial, tq, an, whole_trial=args.whole_trial))
    if args.report:
        _say(f"wrote {args.report}")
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
    from ..writers.opensim import export_sts

    from ..readers.sts import load_sts_trial

    import numpy as np
    _session_folder(args.output)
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


def _fresh_folder(name, own_files, signature) -> Path:
    """A folder a simulation may write whole: new, empty, or an earlier output of
    the same command (only ``own_files``, including all of ``signature``), which
    is then replaced whole.  Checked before anything runs."""
    from ..writers.atomic import check_outputs

    if str(name).strip() == "":
        raise TrialError("output", "empty folder name")
    d = Path(name)
    if d.exists():
        if not d.is_dir():
            raise TrialError(d, "exists and is not a directory")
        names = {p.name for p in d.iterdir()}
        if names and not (set(signature) <= names <= set(own_files)):
            raise TrialError(d, "exists and is not empty (and not an earlier output of this command, which is "
                             "replaced whole): choose a new folder")
    check_outputs({"output": d / "trial.toml"}, make_dirs=True)
    return d


def _simulate(args) -> int:
    from ..writers.atomic import OutputSet

    from ..sim.simulate import SimOptions, simulate, write_trial
    from ..sim.simulate import MEASURABLE
    d = _fresh_folder(args.output, SIMULATE_FILES, ("trial.toml", "truth.csv"))
    measure = tuple(q.strip() for q in (args.measure or "").split(",") if q.strip())
    bad = [q for q in measure if q not in MEASURABLE]
    if bad:
        raise TrialError(f"--measure {args.measure}", f"cannot measure {', '.join(bad)}: "
                         f"any of {', '.join(MEASURABLE)} (F_aN is always measured)")
    opts = SimOptions(kind=args.kind, duration=args.duration, fps=args.fps, seed=args.seed,
                      gaps=args.gaps, outliers=args.outliers, one_angle=args.one_angle,
                      markers=args.markers, measure=tuple(dict.fromkeys(measure)),
                      mu_from_prior=args.mu_from_prior)
    try:
        sim = simulate(opts)
    except ValueError as exc:
        raise TrialError("simulate", str(exc)) from None
    with OutputSet() as out:   # the whole folder appears at once, replacing an earlier one whole
        write_trial(sim, out.directory(d))
    _say(f"wrote trial {args.output} ({args.kind}, {sim.truth['time'].size} frames"
         + (f"; measured also {', '.join(opts.measure)}" if opts.measure else "")
         + (f"; true mu_B {sim.mu_true[0]:.3f}, mu_C {sim.mu_true[1]:.3f}" if opts.mu_from_prior is not None else "")
         + ")")
    return 0


def _smooth(args) -> int:
    from ..writers.atomic import check_outputs
    from ..readers.files import require_file

    from ..readers.channels import parse_sd, read_channels
    from ..writers.smoothed import write_smoothed

    from ..kinematics.channels import smooth_channels
    out = Path(args.output)
    require_file(args.input)
    check_outputs({"-o": args.output}, [args.input], make_dirs=True)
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
    from ..writers.atomic import OutputSet, check_outputs

    d = _fresh_folder(args.output, LAB_FILES, ("trial.toml",))
    truth = Path(args.truth) if args.truth else None
    if truth is not None:
        check_outputs({"--truth": truth}, make_dirs=True)
        if truth.resolve().parent == d.resolve():
            raise TrialError(f"--truth {args.truth}", "must lie outside the trial folder (no CSV in a lab trial)")
    if args.sts:
        from ..sim.lab import StsLabOptions, write_sts_lab_trial
        with OutputSet() as out:   # the folder (and --truth) appear at once
            write_sts_lab_trial(out.directory(d), StsLabOptions(seed=args.seed, fps=args.fps or 100.0),
                                seat_plate=not args.no_seat_plate, truth_file=truth and out.path(truth),
                                platforms=args.platforms)
        _say(f"wrote sit-to-stand lab trial {args.output} (trial.toml with [subject] only, trial.c3d)")
        return 0
    from ..sim.lab import c3d_held, write_lab_trial
    from ..sim.simulate import SimOptions, simulate
    fps = args.fps or (100.0 if args.format == "c3d" else 60.0)
    sim = simulate(SimOptions(kind=args.kind, fps=fps, seed=args.seed, markers=True))
    if args.format == "c3d":
        sim = c3d_held(sim)
    with OutputSet() as out:
        write_lab_trial(sim, out.directory(d), fmt=args.format, truth_file=truth and out.path(truth))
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
    k.add_argument("--overlay-frame", type=_ranged(int, lo=0), default=0, help="which frame to draw (default 0)")
    k.set_defaults(func=_track)

    c = sub.add_parser("calibrate-camera", help="homography from points with known chair and pixel positions")
    c.add_argument("points", help="CSV with columns x_m,y_m,u_px,v_px (and optionally name)")
    c.add_argument("--led-roi", type=_led_roi, default="[8, 8, 24, 24]",
                   help="led_roi x, y, width, height (whole pixels) to write beside it (default 8,8,24,24)")
    c.set_defaults(func=_calibrate)

    lv = sub.add_parser("live", help="identify live from a camera and a CAN bus")
    lv.add_argument("--config", required=True, help="trial.toml of the session")
    lv.add_argument("--camera", required=True, help="device index, stream URL, or a video file (played at its rate)")
    lv.add_argument("--can-interface", required=True, help="python-can interface (socketcan, udp_multicast, ...)")
    lv.add_argument("--can-channel", required=True, help="channel (can0, a multicast group, ...)")
    lv.add_argument("-o", "--output", required=True, help="live.csv, one row per frame as estimated")
    lv.add_argument("--record", metavar="DIR", help="save the session as a trial directory as it goes")
    lv.add_argument("--lag", type=_ranged(int, lo=0, hi=600), default=6,
                    help="frames of fixed lag of the smoother, 0 to 600 (default 6)")
    lv.add_argument("--no-bands", action="store_true", help="leave out the _lo/_hi band columns")
    lv.add_argument("--plot", metavar="FILE.png", help="the operator's figure, redrawn every 2 s (scrolling)")
    lv.add_argument("--report", metavar="FILE.json",
                    help="the session's facts as one JSON object, written at its end (also after Ctrl-C)")
    lv.add_argument("--serve", metavar="HOST:PORT", help="serve the operator's page at http://HOST:PORT/ "
                    "(e.g. 127.0.0.1:8765; default off)")
    lv.set_defaults(func=_live)

    rp = sub.add_parser("replay", help="play a trial's forceplate.log onto a CAN bus at its own pace")
    rp.add_argument("trial", help="trial directory holding forceplate.log")
    rp.add_argument("--can-interface", required=True, help="python-can interface (socketcan, udp_multicast, ...)")
    rp.add_argument("--can-channel", required=True, help="channel (can0, a multicast group, ...)")
    rp.add_argument("--speed", type=_ranged(float, lo=0, lo_open=True, hi=1000), default=1.0,
                    help="playback speed, > 0 (default 1: the log's own pace; 2: twice as fast)")
    rp.add_argument("--delay", type=_ranged(float, lo=0, hi=3600), default=0.0,
                    help="seconds to wait before the first frame, >= 0 (default 0)")
    rp.set_defaults(func=_replay)

    b = sub.add_parser("batch", help="identify every trial under a folder on Dask")
    b.add_argument("directory", help="folder searched for trial directories (any depth)")
    b.add_argument("-o", "--output", required=True, help="OUT: OUT/<trial>/forces.csv and OUT/summary.csv")
    b.add_argument("--scheduler", type=_scheduler,
                   help="tcp://host:port of a running Dask scheduler (default: a local cluster)")
    b.add_argument("--workers", type=_ranged(int, lo=1, hi=1024),
                   help="local worker processes, >= 1 (default: one per core)")
    b.add_argument("--method", choices=("qp", "exact"), default="qp", help="as for identify")
    b.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman", help="as for identify")
    b.add_argument("--redo", action="store_true", help="rerun trials already done")
    b.set_defaults(func=_batch)

    se = sub.add_parser("sensitivity", help="identify a trial over a grid of trial.toml parameters on Dask")
    se.add_argument("trial", help="trial directory")
    se.add_argument("--vary", action="append", required=True, metavar="KEY=START:STOP:COUNT",
                    help="e.g. mu_C=0.2:0.4:5 or chair.footrest_deg=15:45:4 (repeatable: a grid)")
    se.add_argument("-o", "--output", required=True, help="OUT: OUT/sensitivity.csv and OUT/sensitivity.png")
    se.add_argument("--scheduler", type=_scheduler, help="as for batch")
    se.add_argument("--workers", type=_ranged(int, lo=1, hi=1024), help="as for batch")
    se.add_argument("--method", choices=("qp", "exact"), default="qp", help="as for identify")
    se.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman", help="as for identify")
    se.set_defaults(func=_sensitivity)

    st = sub.add_parser("sts", help="sit-to-stand (seed 001)")
    stsub = st.add_subparsers(dest="sts_command", required=True, parser_class=_Parser)
    for name, hlp in (("torques", "joint torques of the measured motion, with 95 %% bands"),
                      ("learn", "the paper's Q-learning controller"),
                      ("optimal", "minimum-cost motion by trajectory optimisation")):
        sp = stsub.add_parser(name, help=hlp)
        sp.add_argument("trial", help="sit-to-stand trial directory (format seatforce-sts/1)")
        sp.add_argument("-o", "--output", required=True,
                        help="torques.csv" if name == "torques" else "result.json (and result_trajectory.csv beside it)")
        if name == "torques":
            sp.add_argument("--whole-trial", action="store_true",
                            help="torques and J over the whole trial, not only from seat-off")
            sp.add_argument("--report", metavar="FILE.json",
                            help="the run's facts as one JSON object (seat-off, noise levels, J, residual)")
        if name == "learn":
            sp.add_argument("--episodes", type=_ranged(int, lo=1, hi=10_000_000), default=None,
                            help="training episodes, >= 1 (default: the controller's own)")
            sp.add_argument("--seed", type=_ranged(int, lo=0, hi=2**63 - 1), default=0,
                            help="random seed, >= 0 (default 0)")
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

    sm = sub.add_parser("smooth", help="smooth the channels of a CSV (value, rates, accelerations, 95 %% bands)")
    sm.add_argument("input", help="CSV with a time column and numeric channels")
    sm.add_argument("-o", "--output", required=True, help="CSV to write")
    sm.add_argument("--sd", action="append", metavar="COLUMN=VALUE", default=[],
                    help="fix a channel's noise sd (its unit); others are estimated")
    sm.set_defaults(func=_smooth)

    s = sub.add_parser("simulate", help="write a synthetic trial with known truth")
    s.add_argument("output", help="trial directory to create")
    s.add_argument("--kind", default="thrust", choices=("push", "thrust", "rocking", "liftoff", "long"),
                   help="the motion (default thrust)")
    s.add_argument("--duration", type=_ranged(float, lo=0, lo_open=True, hi=3600), default=None,
                   help="seconds, > 0 (default: the kind's own, 1.2 to 60 s)")
    s.add_argument("--fps", type=_ranged(float, lo=1, hi=1000), default=60.0, help="frame rate, 1 to 1000 (default 60)")
    s.add_argument("--seed", type=_ranged(int, lo=0, hi=2**63 - 1), default=0, help="random seed, >= 0 (default 0)")
    s.add_argument("--gaps", type=_ranged(int, lo=0), default=0,
                   help="number of gaps of several frames, >= 0 (at most one per 16 frames)")
    s.add_argument("--outliers", type=_ranged(int, lo=0), default=0,
                   help="number of tracking glitches, >= 0 (at most one per 4 frames)")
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
    sl.add_argument("--fps", type=_ranged(float, lo=1, hi=1000), default=None,
                    help="marker rate, 1 to 1000 (default 100 Hz; 60 Hz for TRC)")
    sl.add_argument("--seed", type=_ranged(int, lo=0, hi=2**63 - 1), default=0, help="random seed, >= 0 (default 0)")
    sl.add_argument("--no-seat-plate", action="store_true", help="sit-to-stand without the seat plate")
    sl.add_argument("--platforms", action="store_true",
                    help="sit-to-stand: the plates as C3D force platforms (FORCE_PLATFORM) instead of channels")
    sl.add_argument("--truth", metavar="FILE.csv", help="also write the truth (outside the trial: no CSV in it)")
    sl.set_defaults(func=_simulate_lab)
    return p


def _missing_extra(exc: ModuleNotFoundError) -> str:
    top = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra:
        return f'this needs the optional package {top!r}: pip install "seatforce[{extra}]"'
    return f"this needs the package {top!r}, which is not installed (pip install \"seatforce[all]\")"


def _os_error(exc: OSError) -> str:
    what = exc.strerror or " ".join(str(exc).split())
    name = exc.filename if exc.filename is not None else ""
    return f"{name}: {what}" if name != "" else what


def _failure(exc: Exception) -> tuple[int, str]:
    """The exit status and the one line for an exception that ended a command."""
    text = " ".join(str(exc).split())
    pipeline = sys.modules.get("seatforce.pipeline")
    if isinstance(exc, TrialError):
        return 2, f"error: {text}"
    if isinstance(exc, ModuleNotFoundError):
        return 2, f"error: {_missing_extra(exc)}"
    if isinstance(exc, OSError):
        return 2, f"error: {_os_error(exc)}"
    if isinstance(exc, RecursionError):
        return 2, "error: input nested too deeply"
    if isinstance(exc, MemoryError):
        return 2, "error: out of memory (an input far larger than a trial?)"
    if pipeline is not None and isinstance(exc, pipeline.EstimationError):
        return 1, f"error: {text}"
    return 1, f"internal error: {type(exc).__name__}: {text} (SEATFORCE_DEBUG=1 shows where)"


def main(argv=None) -> int:
    """Run one command; returns the exit status (0 ok, 2 a user's mistake, 1 an
    internal error, 130 Ctrl-C, 143 SIGTERM), always with at most one error line."""
    import os
    import signal
    from ..writers.atomic import Terminated, hook, terminate_as_interrupt

    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")        # OpenCV and ffmpeg do not talk beside our line
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import logging
    logging.getLogger("can").setLevel(logging.ERROR)
    previous = signal.getsignal(signal.SIGTERM)
    terminate_as_interrupt()
    try:
        hook("startup")
        parser = build_parser()
        args = parser.parse_args(argv)
        return args.func(args)
    except Exception as exc:      # noqa: BLE001  never a traceback: one line and a status
        status, line = _failure(exc)
        if status == 1 and os.environ.get("SEATFORCE_DEBUG"):
            raise
    except KeyboardInterrupt:
        status, line = 130, "interrupted"
    except Terminated:
        status, line = 143, "terminated"
    finally:
        try:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
        except ValueError:
            pass
    print(f"seatforce: {line}", file=sys.stderr)
    return status


def entry() -> None:  # pragma: no cover
    try:
        sys.exit(main())
    except KeyboardInterrupt:   # between the handlers (start-up, shutdown)
        print("seatforce: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    entry()
