"""``seatforce batch`` and ``seatforce sensitivity``: many runs on Dask."""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import TrialError
from .common import (capped_workers, config_inputs, say, scheduler_address, workers_option)


def _batch_outputs(root: Path, out: Path):
    """(label, path) of every file batch may write, and every file its trials
    may read (from each trial.toml; a broken one fails alone later)."""
    from ..batch.run import OUTPUT_FILES, find_trials, trial_name
    from ..readers.config import load_config

    outputs, inputs = [("-o", out / "summary.csv")], []
    for t in find_trials(root):
        outputs += [("-o", out / trial_name(root, t) / f) for f in OUTPUT_FILES]
        try:
            inputs += config_inputs(t, load_config(t / "trial.toml"))
        except TrialError:
            inputs.append(t / "trial.toml")
    return outputs, inputs


def _batch(args) -> int:
    from ..batch.run import run_batch
    from ..writers.atomic import check_outputs

    root, out = Path(args.directory), Path(args.output)
    if out.exists() and not out.is_dir():
        raise TrialError(f"-o {args.output}", "exists and is not a directory")
    check_outputs(*_batch_outputs(root, out), make_dirs=True)
    rows, skipped = run_batch(args.directory, args.output, scheduler=args.scheduler, method=args.method,
                              smoother=args.smoother, redo=args.redo, progress=sys.stderr.isatty(),
                              workers=capped_workers(args.workers))
    failed = [r for r in rows if r.get("status") != "ok"]
    say(f"{len(rows)} trials: {len(rows) - len(failed)} ok, {len(failed)} failed"
         + (f", {skipped} already done (skipped; --redo to rerun)" if skipped else "")
         + f"; wrote {Path(args.output) / 'summary.csv'}")
    for r in failed:
        say(f"failed: {r['trial']}: {r.get('error', '')}")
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
                                 smoother=args.smoother, workers=capped_workers(args.workers),
                                 progress=sys.stderr.isatty())
    bad = [r for r in rows if r.get("status") != "ok"]
    if len(bad) == len(rows):
        reasons = sorted({str(r.get("error", "unknown")) for r in bad})
        raise TrialError(args.trial, f"every one of the {len(rows)} settings failed; nothing written: "
                         + "; ".join(reasons[:3]) + (f" (and {len(reasons) - 3} other reasons)" if len(reasons) > 3
                                                     else ""))
    with OutputSet() as out:
        write_sensitivity(out.path(csv_path), keys, rows)
        plot_sensitivity(keys, rows, out.path(png_path))
    say(f"{len(rows)} settings ({len(bad)} failed); wrote {csv_path} and sensitivity.png")
    for r in bad:
        say(f"failed: {', '.join(f'{k}={r[k]:g}' for k in keys)}: {r.get('error', '')}")
    return 0


def register(sub) -> None:
    """Add this group's commands to the ``seatforce`` parser."""
    b = sub.add_parser("batch", help="identify every trial under a folder on Dask")
    b.add_argument("directory", help="folder searched for trial directories (any depth)")
    b.add_argument("-o", "--output", required=True, help="OUT: OUT/<trial>/forces.csv and OUT/summary.csv")
    b.add_argument("--scheduler", type=scheduler_address,
                   help="tcp://host:port of a running Dask scheduler (default: a local cluster)")
    b.add_argument("--workers", type=workers_option,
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
    se.add_argument("--scheduler", type=scheduler_address, help="as for batch")
    se.add_argument("--workers", type=workers_option, help="as for batch")
    se.add_argument("--method", choices=("qp", "exact"), default="qp", help="as for identify")
    se.add_argument("--smoother", choices=("kalman", "poly4"), default="kalman", help="as for identify")
    se.set_defaults(func=_sensitivity)
