"""Sit-to-stand trials with known truth as FORMATS.md's sit-to-stand folder
(trial.toml of format seatforce-sts/1 with [segments], angles.csv), from the
same motion as the lab sit-to-stand of :mod:`.lab`."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..writers.csv import write_table
from .lab import StsLabOptions, simulate_sts_lab


def sts_trial_toml(name: str, body, *, angle_sd_deg: float, r=(1e-5, 1e-5, 1e-5)) -> str:
    """trial.toml of a sit-to-stand folder with the body's segments (shank, thigh, hat)."""
    def seg(s):
        return (f"{{ mass_kg = {s.mass_kg!r}, length_m = {s.length_m!r}, com_m = {s.com_m!r}, "
                f"inertia_kgm2 = {s.inertia_kgm2!r} }}")
    return "\n".join(['format = "seatforce-sts/1"', f'name = "{name}"', "", "[segments]",
                      f"shank = {seg(body.shank)}", f"thigh = {seg(body.thigh)}", f"hat = {seg(body.torso)}", "",
                      "[noise]", f"angle_sd_deg = {angle_sd_deg!r}", "", "[sts]", f"r = {list(r)!r}", "",
                      "[data]", 'angles = "angles.csv"', ""])


def sts_angles(truth: dict, *, angle_sd_deg: float, seed: int) -> dict:
    """phi1..3 of a simulated sit-to-stand with measurement noise (rad)."""
    rng = np.random.default_rng([seed, 23])
    n = truth["time"].size
    return {f"phi{k}": truth[f"phi{k}"] + rng.normal(0.0, np.radians(angle_sd_deg), n) for k in range(1, 4)}


def write_sts_trial(directory, opts: StsLabOptions = StsLabOptions(fps=30.0), *, angle_sd_deg: float = 0.5,
                    name: str = "sim_sts") -> dict:
    """Write a sit-to-stand folder (trial.toml, angles.csv with noise, truth.csv); returns the truth."""
    from ..model.anthropometry import body_from_subject
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    t, _, _, truth = simulate_sts_lab(replace(opts, marker_sd_m=0.0))
    cols = {"time": t, **sts_angles(truth, angle_sd_deg=angle_sd_deg, seed=opts.seed)}
    body = body_from_subject(opts.mass_kg, opts.height_m, opts.sex)
    (d / "trial.toml").write_text(sts_trial_toml(name, body, angle_sd_deg=angle_sd_deg))
    write_table(d / "angles.csv", cols)
    write_table(d / "truth.csv", truth)
    return truth
