"""Synthetic lab recordings with known truth: a simulated seated trial
(:func:`seatforce.sim.simulate.simulate` with ``markers=True``) written as a
lab would record it, in the lab's frame and units: a C3D file (markers in mm,
the footrest plate as an analog channel at its own rate), or a TRC marker file
with a MOT of the plate, with the ``[lab]`` table that maps them back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..io.csvfiles import write_table
from ..io.lab import write_c3d, write_storage, write_trc
from .simulate import SimTrial, trial_toml

MARKER_LABELS = {"knee": "RKNE", "hip": "RGTR", "shoulder": "RSHO"}


@dataclass(frozen=True)
class LabFrame:
    """Where the chair stands in the lab.

    forward, up : lab axes ("+y", "+z", ...) along which the person faces and
    up; origin_m : lab coordinates of the chair's B (m); lateral_m : the
    markers' position along the remaining lab axis (m).
    """

    forward: str = "+y"
    up: str = "+z"
    origin_m: tuple[float, float, float] = (0.25, 1.10, 0.48)
    lateral_m: float = 0.18

    def axes(self):
        ax = {"x": 0, "y": 1, "z": 2}
        f, u = ax[self.forward[-1]], ax[self.up[-1]]
        return (f, -1.0 if self.forward[0] == "-" else 1.0, u, -1.0 if self.up[0] == "-" else 1.0,
                ({0, 1, 2} - {f, u}).pop())

    def to_lab(self, forward, up) -> np.ndarray:
        """(n,) forward and up coordinates from the origin -> (n, 3) lab points."""
        f, fs, u, us, lat = self.axes()
        p = np.empty((np.size(forward), 3))
        p[:, f] = fs * np.asarray(forward)
        p[:, u] = us * np.asarray(up)
        p[:, lat] = self.lateral_m
        return p + np.asarray(self.origin_m)


def c3d_held(sim: SimTrial, frame: LabFrame = LabFrame()) -> SimTrial:
    """The trial as a C3D file holds it: the force record cut to a whole number
    of analog samples per marker frame (samples past the record left missing),
    and markers (lab mm) and forces rounded to the file's 32-bit floats, so
    that the same trial written as CSV carries the same numbers."""
    ratio = sim.options.force_rate / sim.options.fps
    r = int(round(ratio))
    if abs(ratio - r) > 1e-9:
        raise ValueError(f"C3D needs the force rate to be a multiple of the frame rate ({ratio:g})")
    k = sim.t_frames.size * r
    t = np.arange(k) / sim.options.force_rate + sim.t_frames[0]
    f = np.full(k, np.nan)
    m = min(k, sim.force.size)
    f[:m] = sim.force[:m]
    f = f.astype(np.float32).astype(float)
    o = np.asarray(frame.origin_m)
    fi, fs, ui, us, _ = frame.axes()
    markers = {}
    for nm, v in sim.markers.items():
        lab = frame.to_lab(-v[:, 0], v[:, 1])
        held = (lab * 1e3).astype(np.float32).astype(float) * 1e-3 - o
        markers[nm] = np.stack([-fs * held[:, fi], us * held[:, ui]], 1)
    return replace(sim, t_force=t, force=f, markers=markers)


def lab_toml(sim: SimTrial, frame: LabFrame, data: dict, footrest: dict) -> str:
    """trial.toml of the simulated trial with [data] naming the lab files and [lab]."""
    q = lambda v: f'"{v}"'  # noqa: E731
    lines = ["", "[data]"] + [f"{k} = {q(v)}" for k, v in data.items()] + [
        "", "[lab]", f"forward = {q(frame.forward)}", f"up = {q(frame.up)}",
        "origin_m = [" + ", ".join(repr(float(v)) for v in frame.origin_m) + "]",
        "markers = { " + ", ".join(f"{k} = {q(v)}" for k, v in MARKER_LABELS.items()) + " }",
        "footrest = { " + ", ".join(f"{k} = {q(v)}" for k, v in footrest.items()) + " }", ""]
    return trial_toml(sim) + "\n".join(lines)


def lab_markers(sim: SimTrial, frame: LabFrame) -> dict[str, np.ndarray]:
    """The measured markers in lab coordinates (label -> (n, 3) m); the chair's
    +x is the person's backward direction (MODEL.md)."""
    return {MARKER_LABELS[nm]: frame.to_lab(-v[:, 0], v[:, 1]) for nm, v in sim.markers.items()}


def write_lab_trial(sim: SimTrial, directory, *, fmt: str = "c3d", frame: LabFrame = LabFrame()) -> None:
    """Write the trial as a lab recording: trial.toml with [data] and [lab],
    ``trial.c3d`` (fmt "c3d"; use :func:`c3d_held` first) or ``markers.trc``
    and ``plate.mot`` (fmt "trc"), and truth.csv.  No CSV input file."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    mk = lab_markers(sim, frame)
    if fmt == "c3d":
        r = int(round(sim.options.force_rate / sim.options.fps))
        if sim.force.size != sim.t_frames.size * r:
            raise ValueError("the force record does not fit the C3D layout: use c3d_held(sim)")
        write_c3d(d / "trial.c3d", sim.t_frames, mk, analog_rate=sim.options.force_rate,
                  analog={"Fz1": sim.force})
        toml = lab_toml(sim, frame, {"c3d": "trial.c3d"}, {"F_aN": "Fz1"})
    elif fmt == "trc":
        write_trc(d / "markers.trc", sim.t_frames, mk)
        write_storage(d / "plate.mot", {"time": sim.t_force, "footrest_FN": sim.force})
        toml = lab_toml(sim, frame, {"trc": "markers.trc", "mot": "plate.mot"}, {"F_aN": "footrest_FN"})
    else:
        raise ValueError(f"unknown format {fmt!r}")
    (d / "trial.toml").write_text(toml)
    write_table(d / "truth.csv", sim.truth)


def footrest_vector(F_aN, F_aT, footrest_rad: float, frame: LabFrame) -> np.ndarray:
    """The footrest force on the foot as a lab vector (n, 3) (N), from its
    normal and tangential parts (MODEL.md section 1)."""
    s, c = math.sin(footrest_rad), math.cos(footrest_rad)
    Fx = F_aN * s + F_aT * c
    Fy = F_aN * c - F_aT * s
    v = frame.to_lab(-Fx, Fy) - np.asarray(frame.origin_m)
    f, _, u, _, lat = frame.axes()
    v[:, lat] = 0.0
    return v
