"""Sit-to-stand (seed 001) as a library: the measured motion's joint torques
with bands, the paper's Q-learning controller and the minimum-cost motion.

>>> import seatforce
>>> trial = seatforce.sts.load_trial("examples/lab_sts")        # doctest: +SKIP
>>> tq = seatforce.sts.torques(trial)                           # doctest: +SKIP
>>> tq.to_dataframe()[["time", "T1", "T1_lo", "T1_hi"]]          # doctest: +SKIP
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .control.optimal import Motion
from .control.standing import StandingAnalysis
from .control.torques import StsTorques
from .readers.sts import StsTrial
from .report import StsTorquesReport

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["load_trial", "simulate", "torques", "learn", "optimal", "StsTorquesResult", "ControlResult"]


def load_trial(path: str | Path) -> StsTrial:
    """Read and validate a sit-to-stand trial folder (format seatforce-sts/1:
    angles.csv, or a C3D with [lab]); raises :class:`seatforce.TrialError`."""
    from .readers.sts import load_sts_trial
    return load_sts_trial(path)


def simulate(*, seed: int = 0, fps: float = 30.0, angle_sd_deg: float = 0.5, mass_kg: float = 72.0,
             height_m: float = 1.76, sex: str = "male") -> StsTrial:
    """A simulated sit-to-stand in memory (a seated lean, seat-off, the rise
    and a short stand; de Leva segments of the subject; angles with
    ``angle_sd_deg`` noise), its truth (time, phi1..3, T1..3, ...) as
    ``trial.truth``."""
    from dataclasses import replace
    from .readers.csv import Table
    from .sim.lab import StsLabOptions, simulate_sts_lab
    from .sim.sts import sts_angles
    from .model.anthropometry import body_from_subject
    from .model.sts import StsBody
    opts = StsLabOptions(fps=fps, seed=seed, mass_kg=mass_kg, height_m=height_m, sex=sex)
    t, _, _, truth = simulate_sts_lab(replace(opts, marker_sd_m=0.0))
    b = body_from_subject(mass_kg, height_m, sex)
    cols = {"time": t, **sts_angles(truth, angle_sd_deg=angle_sd_deg, seed=seed)}
    return StsTrial("", "(simulated)", "sim_sts", StsBody(b.shank, b.thigh, b.torso), None, (1e-5, 1e-5, 1e-5),
                    float(np.radians(angle_sd_deg)), Table("(simulated) angles", cols), truth=truth)


@dataclass(frozen=True)
class StsTorquesResult:
    """Joint torques of a measured sit-to-stand.

    trial : the trial; torques : T1..T3 (ankle, knee, hip, N m) with 95 %
    bands on every angle row, and the smoothed angles; analysis : seat-off,
    the standing phase, the measured motion's cost and the implied ground
    reaction against the feet plate's; whole_trial : J over all rows.
    """

    trial: StsTrial
    torques: StsTorques
    analysis: StandingAnalysis
    whole_trial: bool = False

    def columns(self) -> dict[str, NDArray[np.float64]]:
        """torques.csv's columns (FORMATS.md, docs/sts.md)."""
        from .writers.sts import torques_columns
        return torques_columns(self.trial, self.torques, self.analysis)

    def to_dataframe(self) -> "pd.DataFrame":
        import pandas as pd
        return pd.DataFrame(self.columns())

    @property
    def report(self) -> StsTorquesReport:
        from .writers.sts import torques_report
        rep: StsTorquesReport = torques_report(self.trial, self.torques, self.analysis, whole_trial=self.whole_trial)
        return rep


def torques(trial: StsTrial, *, whole_trial: bool = False) -> StsTorquesResult:
    """T1..T3 of the measured motion with bands; J and mean |T| over the
    standing phase from seat-off (``whole_trial``: over every row)."""
    from .control.run import measured_motion
    from .control.standing import standing_phase
    tq, _, _, _, _ = measured_motion(trial)
    return StsTorquesResult(trial, tq, standing_phase(trial, tq, whole_trial=whole_trial), whole_trial)


@dataclass(frozen=True)
class ControlResult:
    """A controller's motion from the trial's first posture towards its last
    over its duration, scored with the corrected model, beside the measured
    motion: motion, measured (t, phi, T, J, mean |T|), target (rad), method
    and the controller's own report (learning curve, grid; or the optimiser's)."""

    motion: Motion
    measured: Motion
    target: NDArray[np.float64]
    method: str
    details: dict[str, Any]

    def trajectory(self) -> "pd.DataFrame":
        """result_trajectory.csv's columns: time, phi1..3, T1..3 (support_N with a support)."""
        import pandas as pd
        from .control.run import trajectory_columns
        return pd.DataFrame(trajectory_columns(self.motion))


def learn(trial: StsTrial, *, episodes: int | None = None, seed: int = 0,
          progress: Callable[[int], Any] | None = None) -> ControlResult:
    """The paper's tabular Q-learning controller (``episodes``: training
    episodes, default the controller's own; ``seed``: its random stream)."""
    from .control.run import learned
    motion, meas, target, rep = learned(trial, episodes=episodes, seed=seed, progress=progress)
    return ControlResult(motion, meas, np.asarray(target, float), "tabular Q-learning (Watkins), seed 001", rep)


def optimal(trial: StsTrial, *, progress: Callable[[], Any] | None = None) -> ControlResult:
    """The minimum of the paper's cost J by trajectory optimisation (the reference)."""
    from .control.run import optimised
    motion, meas, target, rep = optimised(trial, progress=progress)
    return ControlResult(motion, meas, np.asarray(target, float), "direct collocation (inverse-dynamics form)", rep)
