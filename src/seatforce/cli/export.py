"""``seatforce export-opensim``: a trial as an OpenSim session."""
from __future__ import annotations


from .common import say_session, say, seated_guards, session_folder, session_outputs


def _paired_forces(path, trial):
    """--forces read and checked to belong to the trial (its rows, chain and
    equations of motion: :func:`seatforce.estimation.fit.check_forces_fit`)."""
    from ..estimation.fit import check_forces_fit
    from ..readers.results import read_forces

    cols = read_forces(path)
    meas = trial.measurements
    cfg = trial.config
    rows = meas.output_rows()
    check_forces_fit(cols, meas.t[rows], cfg.body, cfg.chair, measured=meas.angles[rows], where=f"--forces {path}")
    return cols


def _export_opensim(args) -> int:
    from ..readers.files import require_file
    from .. import api
    from ..readers.trial import read_folder
    from ..trial import Trial
    from ..writers.opensim import export_seated

    session_folder(args.output)
    if args.forces:
        require_file(args.forces)
    folder = read_folder(args.trial)
    session_outputs(args.output, folder.config.name, [*folder.inputs(), args.forces])
    trial = Trial.from_folder(folder)
    if args.forces:
        cols = _paired_forces(args.forces, trial)
        src = args.forces
    else:
        ident = api.identify(trial, bands=False)
        cols = ident.columns(bands=False)
        src = f"seatforce identify ({ident.report.solve})"
    guarded = seated_guards(trial, cols, override=args.allow_implausible)
    for w in [*trial.config.warnings, *guarded]:     # said once the run is sure to write (a refusal is one line)
        say(f"warning: {w}")
    files = export_seated(args.output, trial.config, cols)
    say(f"{trial.name}: {len(cols['time'])} frames, loads from {src}")
    say_session(files, args.output, "ankle_angle = theta1, knee_angle = theta2 - theta1, hip_angle = theta3 - "
                "theta2; knee_angle_moment = tau_k, hip_angle_moment = tau_h (ground = the chair frame)")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    eo = sub.add_parser("export-opensim", help="the trial as an OpenSim session: model, motion, loads, ID setup")
    eo.add_argument("trial", help="trial directory (holds trial.toml)")
    eo.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write the session into")
    eo.add_argument("--forces", metavar="forces.csv", help="loads from this forces.csv (default: identify the trial)")
    eo.add_argument("--allow-implausible", action="store_true",
                    help="write a session the physical sanity guards refuse (said on stderr)")
    eo.set_defaults(func=_export_opensim)
