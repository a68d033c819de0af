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

from ..writers.csv import write_table

from ..writers.lab import write_c3d, write_storage, write_trc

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


def write_lab_trial(sim: SimTrial, directory, *, fmt: str = "c3d", frame: LabFrame = LabFrame(),
                    truth_file=None) -> None:
    """Write the trial as a lab recording: trial.toml with [data] and [lab],
    ``trial.c3d`` (fmt "c3d"; use :func:`c3d_held` first) or ``markers.trc``
    and ``plate.mot`` (fmt "trc"); no CSV in the folder (the truth goes to
    ``truth_file`` when given)."""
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
    if truth_file is not None:
        write_table(truth_file, sim.truth)


def footrest_vector(F_aN, F_aT, footrest_rad: float, frame: LabFrame) -> np.ndarray:
    """The footrest force on the foot as a lab vector (n, 3) (N), from its
    normal and tangential parts (MODEL.md section 1)."""
    s, c = math.sin(footrest_rad), math.cos(footrest_rad)
    Fx = F_aN * s + F_aT * c
    Fy = F_aN * c - F_aT * s
    v = frame.to_lab(-Fx, Fy) - np.asarray(frame.origin_m)
    lat = frame.axes()[4]
    v[:, lat] = 0.0
    return v


# ---------------------------------------------------------------- sit-to-stand

STS_LABELS = {"ankle": "RANK", "knee": "RKNE", "hip": "RGTR", "shoulder": "RSHO"}
STS_FRAME = LabFrame(forward="+y", up="+z", origin_m=(0.30, 0.90, 0.08), lateral_m=0.30)
"""The ankle 8 cm above the floor (the lab's z = 0)."""


@dataclass(frozen=True)
class StsLabOptions:
    """A sit-to-stand recorded in a lab: a trunk lean while seated, seat-off
    at ``seat_off_s``, the rise to standing, a short stand.  The seat carries
    ``seat_share`` of the body's vertical load until it is unloaded over the
    last ``unload_s`` before seat-off."""

    mass_kg: float = 72.0
    height_m: float = 1.76
    sex: str = "male"
    fps: float = 100.0
    force_rate: float = 1000.0
    seat_off_s: float = 0.8
    rise_s: float = 1.6
    stand_s: float = 0.6
    seat_share: float = 0.6
    unload_s: float = 0.3
    marker_sd_m: float = 0.002
    force_sd_N: float = 5.0
    cop_sd_m: float = 0.002
    seed: int = 0
    frame: LabFrame = STS_FRAME


def simulate_sts_lab(opts: StsLabOptions = StsLabOptions()):
    """Markers, plates and truth of a lab sit-to-stand (dicts of arrays).

    Returns
    -------
    markers : label -> (n, 3) m lab; t : (n,); analog : label -> (k,) at
    force_rate (feet plate force Fx1..Fz1 N and COP Cx1..Cz1 m, seat plate
    Fx2..Fz2 N, all on the body, lab axes); truth : columns at the frames.
    """
    from ..model.anthropometry import body_from_subject, feet_mass
    from ..model.sts import StsBody, ground_reaction, inverse_dynamics, segment_points
    from .motion import Profile
    rng = np.random.default_rng(opts.seed)
    b = body_from_subject(opts.mass_kg, opts.height_m, opts.sex)
    body = StsBody(b.shank, b.thigh, b.torso)
    mf = feet_mass(opts.mass_kg, opts.sex)
    T_end = opts.seat_off_s + opts.rise_s + opts.stand_s
    so, ri = opts.seat_off_s, opts.rise_s
    lean = math.radians(35.0)
    profs = [Profile(math.radians(80.0)).step(so, so + ri, math.radians(10.0)),
             Profile(math.radians(175.0)).step(so, so + ri, -math.radians(85.0)),
             Profile(math.radians(90.0)).step(0.1, so, -lean).step(so + 0.2 * ri, so + ri, lean)]

    def motion(tt):
        q = [p(tt) for p in profs]
        return tuple(np.stack([q[k][j] for k in range(3)], 1) for j in range(3))
    n = int(round(T_end * opts.fps))
    t = np.arange(n) / opts.fps
    ratio = int(round(opts.force_rate / opts.fps))
    tf = np.arange(n * ratio) / opts.force_rate
    floor_y = -opts.frame.origin_m[2]
    out = {}
    for key, tt in (("frames", t), ("force", tf)):
        phi, dphi, ddphi = motion(tt)
        T = inverse_dynamics(phi, dphi, ddphi, body)
        grf, cop = ground_reaction(phi, dphi, ddphi, body, T[:, 0], feet_mass=mf, floor_y=floor_y)
        # while seated the seat carries a share of the vertical load, unloading towards seat-off
        w = opts.seat_share * (1.0 - _ramp(tt, so - opts.unload_s, so))
        seat = np.zeros_like(grf)
        seat[:, 1] = w * grf[:, 1]
        feet = grf - seat
        out[key] = (phi, dphi, ddphi, T, grf, cop, feet, seat)
    phi, dphi, ddphi, T, grf, cop, _, _ = out["frames"]
    joints, _, _ = segment_points(phi, dphi, ddphi, body)
    markers = {}
    for j, role in enumerate(("ankle", "knee", "hip", "shoulder")):
        p = joints[:, j] + rng.normal(0, opts.marker_sd_m, (n, 2))
        markers[STS_LABELS[role]] = opts.frame.to_lab(p[:, 0], p[:, 1])
    _, _, _, _, _, copf, feetf, seatf = out["force"]
    analog = _sts_analog(opts, rng, copf, feetf, seatf, floor_y)
    truth = {"time": t}
    for k in range(3):
        truth[f"phi{k + 1}"] = phi[:, k]
    for k in range(3):
        truth[f"T{k + 1}"] = T[:, k]
    truth["GRF_x"], truth["GRF_y"], truth["COP_x"] = grf[:, 0], grf[:, 1], cop
    truth["seat_off"] = np.full(n, so)
    return t, markers, analog, truth


def _sts_analog(opts: StsLabOptions, rng, copf, feetf, seatf, floor_y: float) -> dict:
    """The plates' channels at the force rate: feet force Fx1..Fz1 (N) and
    CoP Cx1..Cz1 (m, on the floor), seat force Fx2..Fz2 (N), all on the body
    in lab axes, with their noise."""
    fr = opts.frame
    _, _, u_ax, _, lat = fr.axes()

    def vec(F):
        v = fr.to_lab(F[:, 0], F[:, 1]) - np.asarray(fr.origin_m)
        v[:, lat] = 0.0
        return v + rng.normal(0, opts.force_sd_N, v.shape)
    fv, sv = vec(feetf), vec(seatf)
    cv = fr.to_lab(copf + rng.normal(0, opts.cop_sd_m, copf.shape), np.full(copf.size, floor_y))
    cv[:, u_ax] = 0.0                                # on the floor
    analog = {f"F{ax}1": fv[:, k] for k, ax in enumerate("xyz")}
    analog.update({f"C{ax}1": cv[:, k] for k, ax in enumerate("xyz")})
    analog.update({f"F{ax}2": sv[:, k] for k, ax in enumerate("xyz")})
    return analog


def _ramp(t, t0, t1):
    from .motion import smoothstep
    return smoothstep(t, t0, t1)[0]


PLATE_ORIGIN_MM = (0.0, 0.0, -40.0)
"""FORCE_PLATFORM:ORIGIN of the simulated plates: the transducer 40 mm below
the surface centre (C3D: the vector from it to the surface centre, plate
axes, whose z points down into the floor)."""


def plate_corners(centre_mm, x_axis, z_axis, half_mm=(250.0, 300.0)) -> np.ndarray:
    """FORCE_PLATFORM:CORNERS (4, 3) lab mm of a rectangular plate: surface
    centre ``centre_mm``, plate x and z axes as lab unit vectors (z pointing
    into the plate, away from the body), half sizes along x and y; corners
    in the C3D order (plate quadrants +x+y, -x+y, -x-y, +x-y)."""
    ex, ez = np.asarray(x_axis, float), np.asarray(z_axis, float)
    ey = np.cross(ez, ex)
    c, (hx, hy) = np.asarray(centre_mm, float), half_mm
    return np.stack([c + hx * ex + hy * ey, c - hx * ex + hy * ey, c - hx * ex - hy * ey, c + hx * ex - hy * ey])


def type2_channels(force_on_body, cop_mm, corners_mm, origin_mm=PLATE_ORIGIN_MM, *, n: int = 1) -> dict:
    """The six channels a type-2 plate stores, as real systems write them:
    the force on the body and its moment about the transducer, in the plate's
    axes (N, N mm).  ``force_on_body`` (k, 3) N lab axes, applied at ``cop_mm``
    (k, 3) lab mm; plate axes from the corners (x along corner 1 - corner 2,
    z = x cross (corner 1 - corner 4), down into the plate)."""
    c = np.asarray(corners_mm, float)
    ex = (c[0] - c[1]) / np.linalg.norm(c[0] - c[1])
    ez = np.cross(c[0] - c[1], c[0] - c[3])
    ez /= np.linalg.norm(ez)
    R = np.stack([ex, np.cross(ez, ex), ez], 1)            # plate axes in lab axes (columns)
    sensor = c.mean(0) - R @ np.asarray(origin_mm, float)  # ORIGIN: from the transducer to the surface centre
    F = np.asarray(force_on_body, float) @ R
    M = np.cross((np.asarray(cop_mm, float) - sensor) @ R, F)
    return {**{f"F{a}{n}": F[:, k] for k, a in enumerate("xyz")}, **{f"M{a}{n}": M[:, k] for k, a in enumerate("xyz")}}


def _plate_channels(analog: dict, fr: LabFrame, feet_plate: bool, seat_plate: bool, platforms: bool):
    """(channels, their units, FORCE_PLATFORM dicts) of the feet (1) and seat
    (2) plates: lab-axis channels of the force on the body, or type-2
    platforms (:func:`type2_channels`) lying flat, their x along the lab's
    lateral axis, z down."""
    keep, plates, units = {}, [], {}
    _, _, u_ax, _, lat = fr.axes()
    down, along = np.zeros(3), np.zeros(3)
    down[u_ax] = -1.0 if fr.up[0] != "-" else 1.0
    along[lat] = 1.0
    centres = {1: (300.0, 900.0, 0.0), 2: (300.0, 475.0, 450.0)}     # lab mm: the feet on the floor, the seat
    for use, n in ((feet_plate, 1), (seat_plate, 2)):
        if not use:
            continue
        if not platforms:
            keep.update({c: v for c, v in analog.items() if c.endswith(str(n))})
            units.update({c: "m" for c in keep if c.startswith("C")})
            continue
        corners = plate_corners(centres[n], along, down)
        F = np.stack([analog[f"F{a}{n}"] for a in "xyz"], 1)
        cop = (np.stack([analog[f"C{a}1"] for a in "xyz"], 1) * 1e3 if n == 1
               else np.tile(np.asarray(centres[n]) + 20.0 * along, (F.shape[0], 1)))
        ch = type2_channels(F, cop, corners, n=n)
        keep.update(ch)
        units.update({c: "Nmm" for c in ch if c.startswith("M")})
        plates.append({"channels": list(ch), "corners": corners, "origin": list(PLATE_ORIGIN_MM)})
    return keep, units, plates


def write_sts_lab_trial(directory, opts: StsLabOptions = StsLabOptions(), *, seat_plate: bool = True,
                        feet_plate: bool = True, truth_file=None, platforms: bool = False) -> None:
    """A sit-to-stand trial as a lab records it: trial.toml with [subject] only
    (no [segments]), [data] c3d and [lab]; trial.c3d (markers in mm at fps,
    plates at force_rate); the truth (time, phi, T, GRF, COP, seat-off) into
    ``truth_file`` when given, outside the trial.  ``platforms``: the plates
    as C3D force platforms, the way real systems store them (FORCE_PLATFORM
    type 2: the force on the body and its moment about the transducer, in
    the plate's axes with z down: :func:`type2_channels`) instead of
    channels of the force on the body and its CoP in lab axes."""
    t, markers, analog, truth = simulate_sts_lab(opts)
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    keep, units, plates = _plate_channels(analog, opts.frame, feet_plate, seat_plate, platforms)
    fr = opts.frame
    write_c3d(d / "trial.c3d", t, markers, analog_rate=opts.force_rate, analog=keep or None,
              analog_units=units, platforms=plates)
    q = lambda v: f'"{v}"'  # noqa: E731
    lines = ['format = "seatforce-sts/1"', 'name = "sim_sts_lab"', "", "[subject]",
             f"mass_kg = {opts.mass_kg!r}", f"height_m = {opts.height_m!r}", f'sex = "{opts.sex}"', "",
             "[sts]", "r = [1e-05, 1e-05, 1e-05]", "", "[data]", 'c3d = "trial.c3d"', "", "[lab]",
             f"forward = {q(fr.forward)}", f"up = {q(fr.up)}",
             "markers = { " + ", ".join(f"{k} = {q(v)}" for k, v in STS_LABELS.items()) + " }"]
    if feet_plate:
        lines.append("feet = { plate = 1 }" if platforms else
                     'feet = { force = ["Fx1", "Fy1", "Fz1"], cop = ["Cx1", "Cy1", "Cz1"] }')
    if seat_plate:
        lines.append(f"seat = {{ plate = {1 + feet_plate} }}" if platforms else
                     'seat = { force = ["Fx2", "Fy2", "Fz2"] }')
    (d / "trial.toml").write_text("\n".join(lines) + "\n")
    if truth_file is not None:
        write_table(truth_file, truth)
