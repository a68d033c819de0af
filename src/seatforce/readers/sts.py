"""Sit-to-stand trials (FORMATS.md, "Sit-to-stand trials")."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.anthropometry import body_from_subject, feet_mass
from ..model.sts import StsBody
from .config import PLAUSIBLE, STS_ROLES, LabMap, _Reader, lab_section, read_toml, segment_tables, subject_keys
from .csv import Table, check_radians, read_table

from ..errors import TrialError


FORMAT = "seatforce-sts/1"


@dataclass(frozen=True)
class Plate:
    """A force plate under the body, in the sit-to-stand frame (x forward, y
    up, origin at the ankle): samples at ``t`` (k,) s; ``force`` (k, 2) N on
    the body; ``cop`` (k, 2) m, or None where the plate gives no point."""

    path: str
    t: np.ndarray
    force: np.ndarray
    cop: np.ndarray | None


@dataclass(frozen=True)
class StsLab:
    """What a lab recording adds to a sit-to-stand trial: the plates and the
    floor's height below the ankle (``floor_y`` m, negative: the lab's
    up-coordinate 0 is the floor)."""

    path: str
    feet: Plate | None
    seat: Plate | None
    floor_y: float


@dataclass(frozen=True)
class StsTrial:
    directory: str
    path: str
    name: str
    body: StsBody
    support: tuple[float, float] | None
    r: tuple[float, float, float]
    angle_sd: float | None
    angles: Table
    warnings: tuple[str, ...] = ()
    lab: StsLab | None = None
    feet_mass: float = 0.0              # kg, both feet (from [subject]; 0 with [segments] only)
    body_from: str = "segments"         # "segments" | "subject" | "subject+segments"
    truth: dict | None = None           # known true values by column (simulated trials only)


def load_sts_trial(directory) -> StsTrial:
    d = Path(directory)
    if not d.is_dir():
        raise TrialError(d, "no such trial directory")
    path = d / "trial.toml"
    raw = read_toml(path)
    where = str(path)
    r = _Reader(where)
    known = {"format", "name", "segments", "support", "sts", "noise", "data", "subject", "lab"}
    for k in raw:
        if k not in known:
            r.warnings.append(f"{where}: unknown key or section {k!r} ignored")
    if raw.get("format") != FORMAT:
        if "format" not in raw:
            raise TrialError(where, f'missing key format (expected "{FORMAT}")')
        r.fail("format", f'expected "{FORMAT}", got {raw["format"]!r}')
    body, body_from, mf = _sts_body(r, raw)
    support = None
    sup = r.table(raw, "support", required=False)
    if sup is not None:
        support = (r.number(sup, "support", "x_m", plausible=(-5.0, 5.0, "m")),
                   r.number(sup, "support", "y_m", plausible=(-5.0, 5.0, "m")))
    sts = r.table(raw, "sts", required=True)
    rv = sts.get("r")
    if rv is None:
        raise TrialError(where, "missing key r in [sts]")
    if (not isinstance(rv, list) or len(rv) != 3
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not x >= 0 or not math.isfinite(x)
                   for x in rv)):
        r.fail("[sts] r", f"must be three numbers >= 0, got {rv!r}")
    noise = r.table(raw, "noise", required=False) or {}
    asd = r.number(noise, "noise", "angle_sd_deg", required=False, positive=True,
                   plausible=PLAUSIBLE["angle_sd_deg"])
    data = r.table(raw, "data", required=False) or {}
    files = {"angles": "angles.csv", "c3d": None, "trc": None, "mot": None}
    for k, v in data.items():
        if k not in files:
            r.warnings.append(f"{where}: [data] unknown key {k!r} ignored")
        elif not isinstance(v, str) or not v:
            r.fail(f"[data] {k}", "must be a file name")
        else:
            files[k] = v
    lab = lab_section(r, raw, files, roles=STS_ROLES, forces=("feet", "seat"))
    lab_data = None
    if lab is not None and (files["c3d"] or files["trc"]):
        angles, lab_data = _lab_recording(d, where, files, lab)
    else:
        aname = files["angles"]
        cols = ("phi1", "phi2", "phi3")
        angles = read_table(d / aname, allowed=lambda h: h in cols, required=cols, what="phi1, phi2, phi3")
        check_radians(angles, cols)
        if lab is not None and files["mot"]:
            lab_data = _lab_recording(d, where, files, lab)[1]
    if len(angles) < 8:
        raise TrialError(angles.path, f"only {len(angles)} rows; a sit-to-stand needs more")
    return StsTrial(str(d), where, str(raw.get("name", d.name)), body, support, tuple(float(x) for x in rv),
                    None if asd is None else math.radians(asd), angles, tuple(r.warnings), lab_data, mf, body_from)


def _sts_body(r: _Reader, raw) -> tuple[StsBody, str, float]:
    """Body parameters: [segments] shank, thigh, hat, or de Leva from
    [subject] (the seated model's torso is the HAT), a segment in [segments]
    overriding the regression; and the feet's mass (from [subject], else 0)."""
    where = r.where
    subject = r.table(raw, "subject", required=False)
    seg = r.table(raw, "segments", required=False)
    if subject is None and seg is None:
        raise TrialError(where, "missing section [segments] (or [subject] to derive it)")
    base, mf = None, 0.0
    if subject is not None:
        mass, height, sex = subject_keys(r, subject)
        b = body_from_subject(mass, height, sex)
        base = {"shank": b.shank, "thigh": b.thigh, "hat": b.torso}
        mf = feet_mass(mass, sex)
    segs = segment_tables(r, seg, ("shank", "thigh", "hat"), have_subject=base is not None)
    if base is None:
        return StsBody(segs["shank"], segs["thigh"], segs["hat"]), "segments", 0.0
    body = StsBody(*(segs.get(nm, base[nm]) for nm in ("shank", "thigh", "hat")))
    return body, "subject+segments" if segs else "subject", mf


def _lab_recording(d: Path, where: str, files: dict, lab: LabMap) -> tuple[Table | None, StsLab]:
    """phi1..3 from the ankle, knee, hip and shoulder markers (MODEL.md
    section 2: absolute, from +x = forward, counter-clockwise) and the plates."""
    from .lab import (LENGTH_UNITS, force_channel, lab_to_plane, lab_vector_to_plane, origin_of,
                      read_lab_files, sts_markers)

    rec, storage = read_lab_files(d, where, files, lab)
    angles = None
    if rec is not None:
        origin = origin_of(rec, lab) if lab.origin is not None else None
        if origin is None:
            a = rec.marker(lab.markers["ankle"])
            if not np.isfinite(a).all(1).any():
                raise TrialError(f"{rec.path}: marker {lab.markers['ankle']!r}", "never seen: cannot place the ankle")
            origin = np.nanmedian(a, 0)
        pts = sts_markers(rec, lab, STS_ROLES, origin)
        cols = {"time": rec.t_markers}
        for k, (lo, hi) in enumerate(zip(STS_ROLES[:3], STS_ROLES[1:])):
            v = pts[hi] - pts[lo]
            phi = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)
            ok = np.isfinite(phi)
            phi[ok] = np.unwrap(phi[ok])
            cols[f"phi{k + 1}"] = phi
        angles = Table(rec.path, cols)
        floor_y = float(-(lab.up_sign * origin[lab.up_axis]))
    else:
        floor_y = 0.0
    sig = storage if storage is not None else (rec.analog if rec is not None else None)

    def plate(name):
        fm = lab.forces.get(name)
        if fm is None:
            return None
        if sig is None:
            raise TrialError(f"{where}: [lab] {name}", "no analog channels or mot file to read the plate from")
        F = lab_vector_to_plane(np.stack([force_channel(sig, ch) for ch in fm.force], 1), lab)
        cop = None
        if fm.cop is not None:
            pc = []
            for ch in fm.cop:
                unit = sig.units.get(ch.lstrip("-"), "")
                if unit and unit not in LENGTH_UNITS:
                    raise TrialError(f"{sig.path}: channel {ch.lstrip('-')!r}",
                                     f"unit {unit!r} is not a length (expected m or mm)")
                pc.append(sig.get(ch) * LENGTH_UNITS.get(unit, 1.0))
            o = origin if rec is not None else np.zeros(3)
            cop = lab_to_plane(np.stack(pc, 1), lab, o)
        return Plate(sig.path, sig.t, F, cop)
    return angles, StsLab(rec.path if rec is not None else sig.path, plate("feet"), plate("seat"), floor_y)


