"""``seatforce live`` and ``seatforce replay``: the rig."""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import TrialError
from .common import (is_loopback, open_bus, ranged, say, say_plain, serve_address)


def _check(args, cfg) -> None:
    """Every input and output of a live session checked before anything opens."""
    from ..writers.atomic import check_outputs
    from ..readers.files import require_file
    from ..readers.forceplate import dbc_path
    camera_file = None if str(args.camera).isdigit() or "://" in str(args.camera) else args.camera
    if camera_file is not None:
        require_file(camera_file)
    # live writes each row as it is estimated (no staging): its directory must exist already
    dbc = dbc_path(cfg.forceplate, Path(args.config).parent) if cfg.forceplate is not None else None
    check_outputs({"-o": args.output, "--plot": args.plot, "--report": args.report}, [args.config, camera_file, dbc],
                  plots=("--plot",))
    if args.record:
        rec = Path(args.record)
        if rec.exists() and not rec.is_dir():
            raise TrialError(f"--record {args.record}", "exists and is not a directory")
        for p in (args.config, camera_file, args.output, args.plot, args.report, dbc):
            if p and rec.exists() and Path(p).resolve().parent == rec.resolve():
                raise TrialError(f"--record {args.record}", f"holds {p}, which the recording would overwrite")
        kept = [rec / n for n in ("trial.toml", "video.avi", "forceplate.log")]
        if cfg.forceplate is not None and cfg.forceplate.dbc and not Path(cfg.forceplate.dbc).is_absolute():
            kept.append(rec / cfg.forceplate.dbc)
        old = [p.name for p in kept if p.exists()]
        if old:
            raise TrialError(f"--record {args.record}", f"already holds {', '.join(old)} (an earlier recording?): "
                             "the session would overwrite it; name a new folder")
    if (args.publish_interface is None) != (args.publish_channel is None):
        raise TrialError("--publish-interface/--publish-channel", "give both (the seat bus's interface and channel)")


def _live(args) -> int:
    from ..readers.config import load_config

    from ..live.core import LiveOptions
    from ..live.session import LiveSession, live_report, summary_lines
    cfg = load_config(args.config)
    serve = serve_address(args.serve) if args.serve else None
    if serve is not None and not is_loopback(serve[0]):
        say(f"warning: --serve {args.serve}: the operator's page is open to every machine that can reach this one "
            "on that address (no password); 127.0.0.1 keeps it on this machine")
    _check(args, cfg)
    bus = open_bus(args.can_interface, args.can_channel)
    seat_bus = None
    monitor = None
    try:
        if args.publish_interface is not None:
            seat_bus = _open_seat_bus(args.publish_interface, args.publish_channel)
        sess = LiveSession(cfg, args.config, args.camera, bus, args.output, record_dir=args.record,
                           opts=LiveOptions(lag=args.lag, bands=not args.no_bands, priority=not args.no_priority),
                           say=say_plain, channel_name=str(args.can_channel)[:15], serve=serve, seat_bus=seat_bus)
        if args.plot:   # the operator's figure, drawn by a separate process
            import subprocess
            monitor = subprocess.Popen([sys.executable, "-m", "seatforce.live.monitor", str(args.output),
                                        str(args.plot)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sess.run()
    finally:
        bus.shutdown()
        if seat_bus is not None:
            seat_bus.shutdown()
        if monitor is not None:
            monitor.terminate()
            monitor.wait(timeout=10)
    if args.plot:
        from ..live.monitor import draw
        draw(args.output, args.plot, window_s=1e9)
    for line in summary_lines(sess):
        say(line)
    if args.record:
        say(f"recorded the session in {args.record} (trial.toml, video.avi, forceplate.log)")
    if args.report:
        from ..writers.forces import write_report

        write_report(args.report, live_report(sess, config=args.config, recording=args.record))
        say(f"wrote {args.report}")
    return 0


def _open_seat_bus(interface, channel):
    """The seat's bus, CAN FD enabled (SeatForces are 16-byte FD frames)."""
    from ..live.publish import open_bus as open_fd_bus
    try:
        return open_fd_bus(interface, channel)
    except Exception as exc:   # python-can raises many kinds on a bad interface or channel
        raise TrialError(f"--publish-interface {interface} --publish-channel {channel}",
                         f"cannot open the seat bus (CAN FD): {exc}") from None


def _replay(args) -> int:

    from ..readers.config import load_config

    from ..readers.forceplate import read_messages

    from ..live.replay import check_timing, replay_log
    d = Path(args.trial)
    if not d.is_dir():
        raise TrialError(d, "no such trial directory")
    log = d / load_config(d / "trial.toml").files["forceplate"]   # the log alone is enough: no kinematics needed
    if not log.exists():
        raise TrialError(args.trial, f"no {log.name} to replay")
    check_timing(read_messages(log), log)   # a garbage line, a binary file, a time jump: one line before the bus opens
    bus = open_bus(args.can_interface, args.can_channel)
    try:
        n = replay_log(log, bus, speed=args.speed, delay_s=args.delay)
    finally:
        bus.shutdown()
    say(f"replayed {n} frames of {log}")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    from ..live import DEFAULT_LAG
    lv = sub.add_parser("live", help="identify live from a camera and a CAN bus")
    lv.add_argument("--config", required=True, help="trial.toml of the session")
    lv.add_argument("--camera", required=True, help="device index, stream URL, or a video file (played at its rate)")
    lv.add_argument("--can-interface", required=True, help="python-can interface (socketcan, udp_multicast, ...)")
    lv.add_argument("--can-channel", required=True, help="channel (can0, a multicast group, ...)")
    lv.add_argument("-o", "--output", required=True, help="live.csv, one row per frame as estimated")
    lv.add_argument("--record", metavar="DIR", help="save the session as a trial directory as it goes")
    lv.add_argument("--lag", type=ranged(int, lo=0, hi=600), default=DEFAULT_LAG,
                    help=f"frames of fixed lag of the smoother, 0 to 600 (default {DEFAULT_LAG}: each row "
                    "waits that many frames for later evidence; fewer trade accuracy for delay)")
    lv.add_argument("--no-bands", action="store_true", help="leave out the _lo/_hi band columns")
    lv.add_argument("--plot", metavar="FILE.png", help="the operator's figure, redrawn every 2 s (scrolling)")
    lv.add_argument("--report", metavar="FILE.json",
                    help="the session's facts as one JSON object, written at its end (also after Ctrl-C)")
    lv.add_argument("--serve", metavar="HOST:PORT", help="serve the operator's page at http://HOST:PORT/ "
                    "(e.g. 127.0.0.1:8765; default off)")
    lv.add_argument("--publish-interface", metavar="IF", help="python-can interface of the seat's bus: each row's "
                    "forces as seatforces.dbc's frames (CAN FD; default none)")
    lv.add_argument("--publish-channel", metavar="CH", help="channel of the seat's bus (with --publish-interface)")
    lv.add_argument("--no-priority", action="store_true", help="leave the OS's scheduling alone (by default the "
                    "estimator and the camera ask for real-time priority and separate CPUs where permitted)")
    lv.set_defaults(func=_live)

    rp = sub.add_parser("replay", help="play a trial's forceplate.log onto a CAN bus at its own pace")
    rp.add_argument("trial", help="trial directory holding forceplate.log")
    rp.add_argument("--can-interface", required=True, help="python-can interface (socketcan, udp_multicast, ...)")
    rp.add_argument("--can-channel", required=True, help="channel (can0, a multicast group, ...)")
    rp.add_argument("--speed", type=ranged(float, lo=0, lo_open=True, hi=1000), default=1.0,
                    help="playback speed, > 0 (default 1: the log's own pace; 2: twice as fast)")
    rp.add_argument("--delay", type=ranged(float, lo=0, hi=3600), default=0.0,
                    help="seconds to wait before the first frame, >= 0 (default 0)")
    rp.set_defaults(func=_replay)
