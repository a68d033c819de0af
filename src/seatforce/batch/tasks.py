"""What a Dask worker runs: plain functions of picklable arguments."""
from __future__ import annotations

import time
import traceback
from pathlib import Path

import numpy as np

from ..quantities import QUANTITIES


PEAKS = ("F_BN", "F_CN", "tau_k", "tau_h")
FRICTION_COLUMNS = ("friction_mu_B", "friction_mu_C", "friction_sd_B", "friction_sd_C", "friction_estimated")
"""sensitivity.csv's friction columns: the coefficients used (posterior or prior), their sd,
and 1 where at least one was estimated from the data (0: the prior)."""


def identify_task(trial_dir: str, out_dir: str, method: str, smoother: str, plot: bool = True) -> dict:
    """Identify one trial into out_dir/forces.csv (and forces.png); a summary row."""
    from ..errors import TrialError

    from ..writers.forces import write_forces

    from ..api import identify, load_trial
    from ..estimation.estimator import EstimationError
    t0 = time.perf_counter()
    row = {"trial": Path(trial_dir).name, "path": trial_dir, "status": "ok", "error": "", "frames": 0,
           "lost_samples": 0, "runtime_s": 0.0}
    for q in PEAKS:
        row[f"peak_{q}"] = np.nan
    try:
        trial = load_trial(trial_dir)
        ident = identify(trial, method=method, smoother=smoother)
        from ..writers.atomic import OutputSet

        out = Path(out_dir)
        with OutputSet() as staged:   # forces.csv, report.json and forces.png appear together
            write_forces(staged.path(out / "forces.csv"), ident)
            from ..writers.forces import write_report

            write_report(staged.path(out / "report.json"), ident.report)
            if plot:
                from ..plot import plot_forces
                plot_forces(ident, staged.path(out / "forces.png"))
        rep = ident.report
        row["frames"] = int(ident.time.size)
        row["lost_samples"] = rep.kinematics.missing + sum(f.missing for f in rep.forces)
        row["solver_status"] = rep.solver.status.value if rep.solver is not None else ""
        row["mu_B"], row["mu_C"], row["mu_source"] = rep.friction.mu_B, rep.friction.mu_C, rep.friction.source
        for q in PEAKS:
            row[f"peak_{q}"] = float(np.nanmax(np.abs(ident.x[:, QUANTITIES.index(q)])))
        row["thrusts"] = len(ident.events())
    except (TrialError, EstimationError) as exc:
        row["status"], row["error"] = "failed", str(exc)
    except Exception as exc:   # a bug must not stop the batch: reported with its type
        row["status"] = "failed"
        row["error"] = f"internal error {type(exc).__name__}: {exc} | " + traceback.format_exc(limit=2).replace("\n", " ")
    row["runtime_s"] = time.perf_counter() - t0
    return row


def sensitivity_task(trial_dir: str, raw_config: dict, label: dict, method: str, smoother: str) -> dict:
    """Identify a trial under a modified trial.toml; peak |value| of each
    quantity and the band's width there."""
    from ..readers.config import parse_config

    from ..errors import TrialError

    from ..api import identify, load_trial
    from ..estimation.estimator import EstimationError
    row = dict(label)
    try:
        trial = load_trial(trial_dir)
        cfg = parse_config(raw_config, str(Path(trial_dir) / "trial.toml"))
        ident = identify(trial.with_config(cfg), method=method, smoother=smoother)
        for k, q in enumerate(QUANTITIES):
            i = int(np.nanargmax(np.abs(ident.x[:, k])))
            row[f"peak_{q}"] = float(ident.x[i, k])
            row[f"band_{q}"] = float(ident.hi[i, k] - ident.lo[i, k]) if ident.lo is not None else np.nan
        fr = ident.report.friction
        row.update(zip(FRICTION_COLUMNS, (fr.mu_B, fr.mu_C, fr.sd_B, fr.sd_C, float(fr.source == "estimated"))))
        row["status"], row["error"] = "ok", ""
    except (TrialError, EstimationError) as exc:
        row["status"], row["error"] = "failed", str(exc)
    except Exception as exc:   # a bug must not stop the grid: reported with its type
        row["status"], row["error"] = "failed", f"internal error {type(exc).__name__}: {' '.join(str(exc).split())}"
    return row
