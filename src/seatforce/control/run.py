"""The sit-to-stand commands' work, between the trial files and the results."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..writers.csv import write_table

from .optimal import Motion, optimal_motion, score
from .qlearning import QLearningOptions, learn
from .torques import StsTorques, torques_with_bands


def measured_motion(trial) -> tuple[StsTorques, Motion, np.ndarray, np.ndarray, float]:
    """Smoothed measured motion with its torques (and bands), and its boundary conditions."""
    tab = trial.angles
    t = tab.time - tab.time[0]
    y = np.stack([tab.columns[f"phi{k}"] for k in (1, 2, 3)], 1)
    tq = torques_with_bands(t, y, trial.body, angle_sd=trial.angle_sd, support=trial.support, r=trial.r)
    phi0, target = tq.phi[0], tq.phi[-1]
    meas = score(t, tq.phi, tq.dphi, tq.ddphi, trial.body, target, trial.r, trial.support)
    return tq, meas, phi0, target, float(t[-1])


def trajectory_columns(motion: Motion) -> dict[str, np.ndarray]:
    """result_trajectory.csv's columns: time, phi1..3, T1..3 (and support_N)."""
    cols = {"time": motion.t}
    for k in range(3):
        cols[f"phi{k + 1}"] = motion.phi[:, k]
    for k in range(3):
        cols[f"T{k + 1}"] = motion.T[:, k]
    if motion.f is not None:
        cols["support_N"] = motion.f
    return cols


def write_result(path, motion: Motion, meas: Motion, target, extra: dict) -> None:
    """result.json and its trajectory CSV (FORMATS.md), staged and named together."""
    from ..writers.atomic import OutputSet

    path = Path(path)
    traj = path.with_name(path.stem + "_trajectory.csv")
    out = {"trajectory": traj.name, "cost_J": motion.J, "mean_abs_torque_Nm": motion.mean_abs_T,
           "final_angles_rad": [float(v) for v in motion.final], "target_angles_rad": [float(v) for v in target],
           "final_error_deg": [float(v) for v in np.degrees(motion.final - np.asarray(target))],
           "measured": {"cost_J": meas.J, "mean_abs_torque_Nm": meas.mean_abs_T},
           "cost_model": "J = 1/2 sum (phi_i(t_f) - phi_i^des)^2 + 1/2 int sum r_i T_i^2 dt, corrected a4", **extra}
    text = json.dumps(out, indent=2) + "\n"
    with OutputSet() as staged:
        write_table(staged.path(traj), trajectory_columns(motion))
        with open(staged.path(path), "w") as fh:
            fh.write(text)


def learned(trial, *, episodes: int | None = None, seed: int = 0,
            progress=None) -> tuple[Motion, Motion, np.ndarray, dict]:
    """The Q-learning controller's motion: (motion, measured, target, report)."""
    _, meas, phi0, target, t_f = measured_motion(trial)
    opts = QLearningOptions(seed=seed, **({"episodes": episodes} if episodes else {}))
    motion, rep, _ = learn(phi0, target, t_f, trial.body, trial.r, support=trial.support, opts=opts, progress=progress)
    return motion, meas, target, rep


def optimised(trial, *, progress=None) -> tuple[Motion, Motion, np.ndarray, dict]:
    """The minimum-J motion: (motion, measured, target, report)."""
    tq, meas, phi0, target, t_f = measured_motion(trial)
    motion, rep = optimal_motion(phi0, target, t_f, trial.body, trial.r, support=trial.support,
                                 measured=(tq.t, tq.phi), progress=progress)
    return motion, meas, target, rep


def run_learn(trial, out, *, episodes=None, seed=0, progress=None):
    motion, meas, target, rep = learned(trial, episodes=episodes, seed=seed, progress=progress)
    write_result(out, motion, meas, target, {"method": "tabular Q-learning (Watkins), seed 001", "learning": rep})
    return motion, meas


def run_optimal(trial, out, *, progress=None):
    motion, meas, target, rep = optimised(trial, progress=progress)
    write_result(out, motion, meas, target, {"method": "direct collocation (inverse-dynamics form)",
                                             "optimisation": rep})
    return motion, meas
