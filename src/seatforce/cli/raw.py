"""``track``, ``forceplate`` and ``calibrate-camera``: raw recordings to trial files."""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import TrialError
from .common import (led_roi, ranged, say)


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
    say(f"{args.log}: {s.frames} FootrestForce frames, {s.t.size} sample slots at {cfg.forceplate.rate_hz:g} Hz; "
         f"lost {s.lost}, invalid (Status != 0) {s.invalid}: left empty"
         + (f"; {s.duplicates} repeated counters dropped" if s.duplicates else "")
         + (f"; {s.ignored} other frames ignored" if s.ignored else ""))
    say(f"wrote {args.output}")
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
    say(f"{args.video}: {n} frames at {fps:g} fps, sync LED first lit in frame {res.k_led} "
         f"(time zero); markers found in frames: {found} of {n}")
    if res.frames_declared is not None and res.frames_declared > n:
        say(f"warning: {args.video}: the header declares {res.frames_declared} frames, only {n} could be read "
             f"({res.frames_declared - n} missing at the end: a truncated or corrupt file)")
    say("wrote " + ", ".join(str(p) for p in out.committed))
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
    say(f"{int(ok.sum())} points; reprojection error RMS {np.sqrt(np.mean(e_px**2)):.3f} px, "
         f"max {e_px.max():.3f} px ({1000 * np.sqrt(np.mean(e_m**2)):.2f} mm RMS in the chair frame)")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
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
    k.add_argument("--overlay-frame", type=ranged(int, lo=0), default=0, help="which frame to draw (default 0)")
    k.set_defaults(func=_track)

    c = sub.add_parser("calibrate-camera", help="homography from points with known chair and pixel positions")
    c.add_argument("points", help="CSV with columns x_m,y_m,u_px,v_px (and optionally name)")
    c.add_argument("--led-roi", type=led_roi, default="[8, 8, 24, 24]",
                   help="led_roi x, y, width, height (whole pixels) to write beside it (default 8,8,24,24)")
    c.set_defaults(func=_calibrate)
