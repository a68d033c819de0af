"""``seatforce sts ...``: sit-to-stand (seed 001)."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import Parser, ranged, say, say_session, session_folder, session_outputs, sts_inputs


def _sts(args) -> int:
    from .. import sts
    from ..writers.atomic import check_outputs

    trial = sts.load_trial(args.trial)
    outputs = {"-o": args.output}
    if args.sts_command == "torques":
        outputs["--report"] = args.report
    else:
        o = Path(args.output)
        outputs["trajectory"] = o.with_name(o.stem + "_trajectory.csv")
    check_outputs(outputs, sts_inputs(trial), make_dirs=True)
    if args.sts_command == "torques":
        _sts_torques(args, trial)
    else:
        _controller(args, trial)
    say(f"wrote {args.output}")
    return 0


def _controller(args, trial) -> None:
    """``sts learn`` and ``sts optimal``: result.json and its trajectory."""
    from tqdm import tqdm
    from .. import sts
    from ..control.qlearning import QLearningOptions
    from ..control.run import write_result
    tty = sys.stderr.isatty()
    if args.sts_command == "learn":
        total = args.episodes if args.episodes is not None else QLearningOptions().episodes
        with tqdm(total=total, desc="Q-learning", unit="episode", disable=not tty) as bar:
            res = sts.learn(trial, episodes=args.episodes, seed=args.seed, progress=bar.update)
        extra = {"method": res.method, "learning": res.details}
    else:
        with tqdm(desc="optimising", unit="iteration", disable=not tty) as bar:
            res = sts.optimal(trial, progress=lambda: bar.update(1))
        extra = {"method": res.method, "optimisation": res.details}
    for w in trial.warnings:
        say(f"warning: {w}")
    write_result(args.output, res.motion, res.measured, res.target, extra)
    word = "learned" if args.sts_command == "learn" else "optimal"
    say(f"{word}: J {res.motion.J:.4g} (measured {res.measured.J:.4g}), mean |T| {res.motion.mean_abs_T:.1f} N m "
        f"(measured {res.measured.mean_abs_T:.1f})")


def _sts_torques(args, trial) -> None:
    from .. import sts
    from ..writers.atomic import OutputSet
    from ..writers.csv import write_table
    res = sts.torques(trial, whole_trial=args.whole_trial)
    tq, an = res.torques, res.analysis
    for w in [*trial.warnings, *sts_guards(trial, tq, an, override=args.allow_implausible)]:
        say(f"warning: {w}")     # said once the run is sure to write (a refusal is one line)
    with OutputSet() as out:     # torques.csv and the report appear together
        write_table(out.path(args.output), res.columns())
        if args.report:
            from ..writers.forces import write_report
            write_report(out.path(args.report), res.report)
    if args.report:
        say(f"wrote {args.report}")
    rep = tq.report
    if an.seat_off is not None:
        how = {"seat plate": f": vertical load below 5 % of body weight, {an.report['weight_N']:.0f} N)",
               "C3D event": f" {trial.lab.seat_off_label!r})" if trial.lab is not None else ")"}
        say(f"seat-off at {an.seat_off:.3f} s (from the {an.seat_off_from}"
            + how.get(an.seat_off_from, ": the hip's rise)"))
    else:
        say("seat-off not found (" + ("the seat plate never unloads" if an.seat_off_from == "seat plate"
                                       else "the hip never rises 1 cm") + "): the whole trial is analysed")
    phase = "the whole trial" if args.whole_trial or an.seat_off is None else "the standing phase"
    say(f"{trial.name}: {tq.t.size} frames, {int(an.phase.sum())} in {phase}; noise sd {rep['meas_sd_deg']:.3g} deg "
         f"({rep['meas_sd_from']}); {rep['missing']} missing, {rep['rejected_glitches']} glitches rejected; "
         f"measured J {an.measured.J:.4g}, mean |T| {an.measured.mean_abs_T:.1f} N m over {phase}")
    for name in ("feet", "seat"):
        if f"{name}_samples" in an.report:
            say(f"{name} plate: {an.report[f'{name}_missing']} of {an.report[f'{name}_samples']} samples empty"
                 " (unloaded or missing: left out, not filled)")
    if an.residual is not None:
        r = an.residual
        if r.get("GRF_x") is None:
            say("feet plate: no sample inside the analysed phase to compare with")
        else:
            say(f"feet plate, implied - measured over {r['frames']} frames: RMS GRF_x {r['GRF_x']:.1f} N, "
                 f"GRF_y {r['GRF_y']:.1f} N" + (f", COP_x {1000 * r['COP_x']:.1f} mm" if r.get("COP_x") is not None
                                               else ""))


def sts_guards(trial, tq, an, *, override: bool) -> list[str]:
    """The physical sanity guards (seatforce.guards) on a measured
    sit-to-stand: torques within 15 N m/kg, mapped plates pushing the body
    up, and the plates carrying the body's weight from seat-off on.  Raises
    TrialError unless ``override``; returns the warnings to say."""
    from ..estimation.measurements import frame_means
    from ..guards import enforce, plate_carries, plate_direction, torque_limit, weight_agreement

    mass = float(trial.body.m.sum() + trial.feet_mass)
    problems = [torque_limit(trial.angles.time, tq.T, mass)]
    lab = trial.lab
    plates = [(name, getattr(lab, name)) for name in ("feet", "seat") if lab is not None and getattr(lab, name)]
    problems += [plate_direction(name, pl.force[:, 1]) for name, pl in plates]
    problems += [plate_carries(name, pl.vertical_or_zero(), mass) for name, pl in plates if name == "feet"]
    if lab is not None and lab.feet is not None and an.seat_off is not None:
        t0 = trial.angles.time[0]
        total = sum(frame_means(tq.t, pl.t - t0, pl.vertical_or_zero())[0] for _, pl in plates)
        standing = tq.t >= an.seat_off - 1e-9
        what = " and ".join(f"the {name} plate" for name, _ in plates)
        problems.append(weight_agreement(total[standing], mass, what=what))
    where = lab.path if lab is not None else trial.path
    return enforce(problems, where=where, override=override)


def _sts_export(args) -> int:
    from ..control.run import measured_motion
    from ..control.standing import standing_phase
    from ..writers.opensim import export_sts

    from ..readers.sts import load_sts_trial

    import numpy as np
    session_folder(args.output)
    trial = load_sts_trial(args.trial)
    session_outputs(args.output, trial.name, sts_inputs(trial))
    tq, _, _, _, _ = measured_motion(trial)
    an = standing_phase(trial, tq, whole_trial=args.whole_trial)
    for w in [*trial.warnings, *sts_guards(trial, tq, an, override=args.allow_implausible)]:
        say(f"warning: {w}")     # said once the run is sure to write (a refusal is one line)
    t = trial.angles.time
    rows = np.flatnonzero(an.phase)
    files = export_sts(args.output, trial.name, trial.body, t, tq.phi, support=trial.support, f=tq.f,
                       time_range=(float(t[rows[0]]), float(t[rows[-1]])))
    say(f"{trial.name}: {t.size} frames; inverse dynamics over {t[rows[0]]:.3f}..{t[rows[-1]]:.3f} s"
         + (f" (from seat-off, {an.seat_off_from})" if an.seat_off is not None and not args.whole_trial else ""))
    say_session(files, args.output, "ankle_angle = phi1, knee_angle = phi2 - phi1, hip_angle = phi3 - phi2; "
                "ankle/knee/hip_angle_moment = T1/T2/T3 (ground: x forward, y up, origin at the ankle)")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    st = sub.add_parser("sts", help="sit-to-stand (seed 001)")
    stsub = st.add_subparsers(dest="sts_command", required=True, parser_class=Parser)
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
            sp.add_argument("--allow-implausible", action="store_true",
                            help="write results the physical sanity guards refuse (said on stderr)")
            sp.add_argument("--report", metavar="FILE.json",
                            help="the run's facts as one JSON object (seat-off, noise levels, J, residual)")
        if name == "learn":
            sp.add_argument("--episodes", type=ranged(int, lo=1, hi=10_000_000), default=None,
                            help="training episodes, >= 1 (default: the controller's own)")
            sp.add_argument("--seed", type=ranged(int, lo=0, hi=2**63 - 1), default=0,
                            help="random seed, >= 0 (default 0)")
        sp.set_defaults(func=_sts)
    sx = stsub.add_parser("export-opensim", help="the trial as an OpenSim session: model, motion, ID setup")
    sx.add_argument("trial")
    sx.add_argument("-o", "--output", required=True, metavar="DIR")
    sx.add_argument("--whole-trial", action="store_true", help="inverse dynamics over the whole trial, "
                    "not only from seat-off")
    sx.add_argument("--allow-implausible", action="store_true",
                    help="write a session the physical sanity guards refuse (said on stderr)")
    sx.set_defaults(func=_sts_export)
