"""``seatforce events``: the extensor thrusts of a trial (docs/events.md)."""
from __future__ import annotations

import sys

from .common import say


def _events(args) -> int:
    from .. import api
    from ..readers.trial import read_folder
    from ..trial import Trial
    from ..writers.atomic import OutputSet, check_outputs
    from ..writers.events import write_events
    outputs = {"-o": args.output, "--plot": args.plot}
    check_outputs(outputs, make_dirs=True, plots=("--plot",))
    folder = read_folder(args.trial)
    check_outputs(outputs, folder.inputs(), make_dirs=True, plots=("--plot",))
    for w in folder.config.warnings:
        say(f"warning: {w}")
    ident = api.identify(Trial.from_folder(folder, progress=sys.stderr.isatty()))
    events = ident.events()
    with OutputSet() as out:     # events.csv and its figure appear together
        write_events(out.path(args.output), events)
        if args.plot:
            from ..events import plot_thrusts
            from ..plot import save_figure
            save_figure(plot_thrusts(ident.time, ident.x, ident.lo, ident.hi, events,
                                     title=f"{ident.report.trial}: extensor thrusts"), out.path(args.plot))
    for line in event_lines(events):
        say(line)
    say("wrote " + ", ".join(str(p) for p in out.committed))
    return 0


def event_lines(events) -> list[str]:
    """One line per thrust for stderr."""
    if not events:
        return ["no extensor thrust found"]
    out = [f"{len(events)} extensor thrust{'s' if len(events) > 1 else ''}:"]
    for k, e in enumerate(events, 1):
        out.append(f"  {k}: onset {e.onset_s:.3f} s, peak {e.peak_s:.3f} s, end {e.end_s:.3f} s"
                   f"{'' if e.complete else ' (the data end first)'}; peak F_CN {e.peak_F_CN:.0f} N "
                   f"[{e.peak_F_CN_lo:.0f}, {e.peak_F_CN_hi:.0f}], F_BN {e.peak_F_BN:.0f} N, "
                   f"tau_h {e.peak_tau_h:.1f} N m")
    return out


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    ev = sub.add_parser("events", help="the extensor thrusts of a trial: onset, peak, end and peak loads")
    ev.add_argument("trial", help="trial directory (holds trial.toml)")
    ev.add_argument("-o", "--output", required=True, help="events.csv to write (one row per thrust)")
    ev.add_argument("--plot", metavar="FILE.png", help="also draw the forces with the thrusts shaded")
    ev.set_defaults(func=_events)
