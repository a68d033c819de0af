"""``seatforce identify`` and ``seatforce smooth``: offline estimation."""
from __future__ import annotations

from dataclasses import replace

import sys
from pathlib import Path

from ..errors import TrialError
from .common import integer, say, scheduler_address, seated_guards, window_option, workers_option


def _identify(args) -> int:
    from .. import api
    from ..readers.trial import read_folder
    from ..trial import Trial
    from ..writers.atomic import OutputSet, check_outputs
    from ..writers.forces import write_forces
    outputs = {"-o": args.output, "--diagnostics": args.diagnostics, "--plot": args.plot, "--report": args.report}
    check_outputs(outputs, make_dirs=True, plots=("--plot",))
    folder = read_folder(args.trial)
    check_outputs(outputs, folder.inputs(), make_dirs=True, plots=("--plot",))
    tty = sys.stderr.isatty()
    trial = Trial.from_folder(folder, progress=tty)
    window = window_option(args, progress=tty)
    ident = api.identify(trial, method=args.method, smoother=args.smoother, bands=not args.no_bands, window=window)
    guarded = seated_guards(trial, ident.columns(bands=False), override=args.allow_implausible)
    for w in folder.config.warnings:     # said once the run is sure to write (a refusal is one line)
        say(f"warning: {w}")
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

            write_report(out.path(args.report), replace(ident.report, events=ident.events()))
    for line in report_lines(ident.report):
        say(line)
    for w in ident.report.warnings:
        if w not in trial.config.warnings:
            say(f"warning: {w}")
    if (args.scheduler or args.workers) and ident.report.windows is None:
        say(f"note: {'--scheduler' if args.scheduler else '--workers'} not used: {ident.report.frames} frames are "
            "solved at once (windows above 20000 frames, or with --window-frames N)")
    if args.diagnostics and not diagnostics:
        say("warning: --diagnostics needs --method qp; none written")
    for w in guarded:
        say(f"warning: {w}")
    say("wrote " + ", ".join(str(p) for p in out.committed))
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
        say(f"{c}: noise sd {res.noise_sd[k]:.4g} ({res.noise_source[k]}); {int(res.missing[k])} missing and "
             f"{int(res.rejected[k])} rejected as glitches, {int(res.missing[k] + res.rejected[k])} samples bridged")
    say(f"wrote {args.output}: {t.size} rows, {len(names)} channels")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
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
    q.add_argument("--window-frames", type=integer, metavar="N",
                   help="identify in overlapping windows of N frames (bounded memory; docs/long-recordings.md); "
                        "default: windows of 5000 above 20000 frames; 0: always one solve")
    q.add_argument("--scheduler", type=scheduler_address,
                   help="tcp://host:port of a running Dask scheduler for the windows "
                        "(default: this process, one window after another)")
    q.add_argument("--workers", type=workers_option,
                   help="solve the windows on a local Dask cluster of N worker processes, 1 to 1024, at most "
                        "what the machine takes (default: this process, one window after another)")
    q.add_argument("--allow-implausible", action="store_true",
                   help="write results the physical sanity guards refuse (lab data; said on stderr)")
    q.set_defaults(func=_identify)
    sm = sub.add_parser("smooth", help="smooth the channels of a CSV (value, rates, accelerations, 95 %% bands)")
    sm.add_argument("input", help="CSV with a time column and numeric channels")
    sm.add_argument("-o", "--output", required=True, help="CSV to write")
    sm.add_argument("--sd", action="append", metavar="COLUMN=VALUE", default=[],
                    help="fix a channel's noise sd (its unit); others are estimated")
    sm.set_defaults(func=_smooth)
