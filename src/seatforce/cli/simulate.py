"""``seatforce simulate`` and ``seatforce simulate-lab``: synthetic trials with known truth."""
from __future__ import annotations

from pathlib import Path

from ..errors import TrialError
from .common import (fresh_folder, ranged, say)


SIMULATE_FILES = {"trial.toml", "angles.csv", "markers.csv", "footrest.csv", "seatback.csv", "seat.csv", "truth.csv"}
"""What ``seatforce simulate`` writes: a folder holding only these is an earlier output, replaced whole."""


LAB_FILES = {"trial.toml", "trial.c3d", "markers.trc", "plate.mot"}
"""What ``seatforce simulate-lab`` writes (likewise)."""


def _simulate(args) -> int:
    from ..writers.atomic import OutputSet

    from ..sim.simulate import SimOptions, simulate, write_trial
    from ..sim.simulate import MEASURABLE
    d = fresh_folder(args.output, SIMULATE_FILES, ("trial.toml", "truth.csv"))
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
        sim = _engine_trial(opts) if args.engine == "mujoco" else simulate(opts)
    except ValueError as exc:
        raise TrialError(f"simulate --engine {args.engine}", str(exc)) from None
    with OutputSet() as out:   # the whole folder appears at once, replacing an earlier one whole
        write_trial(sim, out.directory(d))
    say(f"wrote trial {args.output} ({args.kind}, {sim.truth['time'].size} frames"
         + (", MuJoCo" if args.engine == "mujoco" else "")
         + (f"; measured also {', '.join(opts.measure)}" if opts.measure else "")
         + (f"; true mu_B {sim.mu_true[0]:.3f}, mu_C {sim.mu_true[1]:.3f}" if opts.mu_from_prior is not None else "")
         + ")")
    return 0


def _engine_trial(opts):
    """The trial of ``opts`` simulated by MuJoCo (the [sim] extra; docs/physics.md)."""
    from ..sim.engine import EngineOptions, simulate_mujoco
    return simulate_mujoco(EngineOptions(sim=opts))


def _simulate_lab(args) -> int:
    from ..writers.atomic import OutputSet, check_outputs

    d = fresh_folder(args.output, LAB_FILES, ("trial.toml",))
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
        say(f"wrote sit-to-stand lab trial {args.output} (trial.toml with [subject] only, trial.c3d)")
        return 0
    from ..sim.lab import c3d_held, write_lab_trial
    from ..sim.simulate import SimOptions, simulate
    fps = args.fps or (100.0 if args.format == "c3d" else 60.0)
    sim = simulate(SimOptions(kind=args.kind, fps=fps, seed=args.seed, markers=True))
    if args.format == "c3d":
        sim = c3d_held(sim)
    with OutputSet() as out:
        write_lab_trial(sim, out.directory(d), fmt=args.format, truth_file=truth and out.path(truth))
    say(f"wrote seated lab trial {args.output} ({args.kind}, {args.format}, {sim.t_frames.size} frames)")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    s = sub.add_parser("simulate", help="write a synthetic trial with known truth")
    s.add_argument("output", help="trial directory to create")
    s.add_argument("--kind", default="thrust", choices=("push", "thrust", "rocking", "liftoff", "long"),
                   help="the motion (default thrust)")
    s.add_argument("--duration", type=ranged(float, lo=0, lo_open=True, hi=3600), default=None,
                   help="seconds, > 0 (default: the kind's own, 1.2 to 60 s)")
    s.add_argument("--fps", type=ranged(float, lo=1, hi=1000), default=60.0, help="frame rate, 1 to 1000 (default 60)")
    s.add_argument("--seed", type=ranged(int, lo=0, hi=2**63 - 1), default=0, help="random seed, >= 0 (default 0)")
    s.add_argument("--gaps", type=ranged(int, lo=0), default=0,
                   help="number of gaps of several frames, >= 0 (at most one per 16 frames)")
    s.add_argument("--outliers", type=ranged(int, lo=0), default=0,
                   help="number of tracking glitches, >= 0 (at most one per 4 frames)")
    s.add_argument("--one-angle", action="store_true", help="write only theta2")
    s.add_argument("--markers", action="store_true", help="write markers.csv instead of angles.csv")
    s.add_argument("--measure", metavar="Q[,Q]", help="extra sensors: F_aT (footrest.csv), F_CN (seatback.csv), "
                                                       "F_BN (seat.csv), e.g. F_aT,F_CN")
    s.add_argument("--mu-from-prior", type=ranged(int, lo=0, hi=2**63 - 1), metavar="SEED", default=None,
                   help="draw the true mu_B, mu_C from trial.toml's prior (0.3 +- 0.1) with this seed")
    s.add_argument("--engine", choices=("model", "mujoco"), default="model",
                   help="model: equation (1) under the estimator's own friction law (default); mujoco: an "
                        "independent physics engine with static friction (needs seatforce[sim])")
    s.set_defaults(func=_simulate)

    sl = sub.add_parser("simulate-lab", help="write a synthetic trial as a lab records it (C3D, or TRC + MOT)")
    sl.add_argument("output", help="trial directory to create")
    sl.add_argument("--sts", action="store_true", help="a sit-to-stand with feet and seat plates ([subject] only)")
    sl.add_argument("--format", choices=("c3d", "trc"), default="c3d", help="seated: C3D (default) or TRC + MOT")
    sl.add_argument("--kind", default="thrust", choices=("push", "thrust", "rocking", "liftoff", "long"))
    sl.add_argument("--fps", type=ranged(float, lo=1, hi=1000), default=None,
                    help="marker rate, 1 to 1000 (default 100 Hz; 60 Hz for TRC)")
    sl.add_argument("--seed", type=ranged(int, lo=0, hi=2**63 - 1), default=0, help="random seed, >= 0 (default 0)")
    sl.add_argument("--no-seat-plate", action="store_true", help="sit-to-stand without the seat plate")
    sl.add_argument("--platforms", action="store_true",
                    help="sit-to-stand: the plates as C3D force platforms (FORCE_PLATFORM) instead of channels")
    sl.add_argument("--truth", metavar="FILE.csv", help="also write the truth (outside the trial: no CSV in it)")
    sl.set_defaults(func=_simulate_lab)
