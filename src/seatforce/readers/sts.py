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
from .lab import (MIN_SEGMENT_M, UNLOADED_N, _lab_files, analysed_rows, lab_to_plane, lab_vector_to_plane,
                  map_markers, mapped_force, origin_of)

from ..errors import TrialError


FORMAT = "seatforce-sts/1"


@dataclass(frozen=True)
class Plate:
    """A force plate under the body, in the sit-to-stand frame (x forward, y
    up, origin at the ankle): samples at ``t`` (k,) s; ``force`` (k, 2) N on
    the body; ``cop`` (k, 2) m, or None where the plate gives no point;
    ``unloaded`` (k,) bool where a C3D platform carried less than
    :data:`seatforce.readers.platforms.UNLOADED_N` (its samples are empty,
    and a seat is then off), or None for plain channels."""

    path: str
    t: np.ndarray
    force: np.ndarray
    cop: np.ndarray | None
    unloaded: np.ndarray | None = None

    def vertical_or_zero(self) -> np.ndarray:
        """The vertical force (k,) N, 0 where the plate is unloaded (NaN where missing)."""
        F = self.force[:, 1].copy()
        if self.unloaded is not None:
            F[self.unloaded] = 0.0
        return F


@dataclass(frozen=True)
class StsLab:
    """What a lab recording adds to a sit-to-stand trial: the plates, the
    floor's height below the ankle (``floor_y`` m, negative: the lab's
    up-coordinate 0 is the floor), the recording's C3D ``events`` ((context,
    label, time_s), recording clock), ``seat_off_event`` (s, from ``[lab]
    seat_off``, or None) and its ``seat_off_label``, and the ``span``
    (first_s, last_s) analysed: where every mapped marker is seen (rows
    outside it are not in the angles)."""

    path: str
    feet: Plate | None
    seat: Plate | None
    floor_y: float
    events: tuple = ()
    seat_off_event: float | None = None
    span: tuple[float, float] | None = None
    system: str = ""
    seat_off_label: str | None = None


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
    """Read and validate a sit-to-stand trial folder (FORMATS.md; a lab
    recording through ``[lab]``, docs/lab.md); raises TrialError."""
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
    lab = lab_section(r, raw, files, roles=STS_ROLES, forces=("feet", "seat"), events=("seat_off",))
    lab_data = None
    if lab is not None and (files["c3d"] or files["trc"]):
        angles, lab_data = _lab_recording(d, where, files, lab, r.warnings)
    else:
        aname = files["angles"]
        cols = ("phi1", "phi2", "phi3")
        angles = read_table(d / aname, allowed=lambda h: h in cols, required=cols, what="phi1, phi2, phi3")
        check_radians(angles, cols)
        if lab is not None and files["mot"]:
            lab_data = _lab_recording(d, where, files, lab, r.warnings)[1]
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


def _lab_recording(d: Path, where: str, files: dict, lab: LabMap, warnings: list) -> tuple[Table | None, StsLab]:
    """phi1..3 from the ankle, knee, hip and shoulder markers (MODEL.md
    section 2: absolute, from +x = forward, counter-clockwise) over the span
    where all four are seen, and the plates; what was resolved on the way
    goes to ``warnings``."""
    rec, storage, notes = _lab_files(d, where, files, lab)
    warnings += notes
    angles, span, floor_y, origin = None, None, 0.0, np.zeros(3)
    if rec is not None:
        mapped = map_markers(rec, lab, STS_ROLES)
        _segments_have_two_markers(rec, mapped)
        warnings += mapped.notes
        origin = origin_of(rec, lab) if lab.origin is not None else np.nanmedian(mapped.points["ankle"], 0)
        angles, span = _span_angles(rec, mapped, lab, origin, warnings)
        floor_y = float(-(lab.up_sign * origin[lab.up_axis]))
    feet, seat = (_plate(rec, storage, lab, name, origin if rec is not None else np.zeros(3), warnings)
                  for name in ("feet", "seat"))
    so = _seat_off_event(rec, lab) if rec is not None else None
    src = rec.path if rec is not None else (storage.path if storage is not None else where)
    em = lab.events.get("seat_off")
    return angles, StsLab(src, feet, seat, floor_y, rec.events if rec is not None else (), so, span,
                          rec.system if rec is not None else "", em.label if em is not None else None)


def _segments_have_two_markers(rec, mapped) -> None:
    """Refuse a segment whose two markers are one (the same label, or closer
    than MIN_SEGMENT_M: one marker mapped to two roles), which would give it
    a constant angle and torques no body makes."""
    for a, b in zip(STS_ROLES, STS_ROLES[1:]):
        d = np.linalg.norm(mapped.points[a] - mapped.points[b], axis=1)
        med = float(np.median(d[np.isfinite(d)])) if np.isfinite(d).any() else np.inf
        if med < MIN_SEGMENT_M:
            la, lb = mapped.labels[a], mapped.labels[b]
            what = f"are one marker {la!r}" if la == lb else f"({la!r}, {lb!r}) lie {med * 1000:.0f} mm apart (median)"
            raise TrialError(f"{rec.path}: [lab] markers", f"{a} and {b} {what}: a segment needs two markers at "
                             f"least {MIN_SEGMENT_M * 100:.0f} cm apart; is one marker mapped to two roles?")


def _span_angles(rec, mapped, lab, origin, warnings: list):
    """The angle table over the mapped markers' common span
    (:func:`seatforce.readers.lab.analysed_rows`: rows outside it are left
    out, never extrapolated)."""
    rows, note = analysed_rows(rec, mapped)
    warnings += [note] if note else []
    pts = {role: lab_to_plane(mapped.points[role][rows], lab, origin) for role in STS_ROLES}
    cols = {"time": rec.t_markers[rows]}
    for k, (lo, hi) in enumerate(zip(STS_ROLES[:3], STS_ROLES[1:])):
        v = pts[hi] - pts[lo]
        phi = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)
        ok = np.isfinite(phi)
        phi[ok] = np.unwrap(phi[ok])
        cols[f"phi{k + 1}"] = phi
    return Table(rec.path, cols), mapped.span


def _plate(rec, storage, lab: LabMap, name: str, origin, warnings: list) -> Plate | None:
    """The ``feet`` or ``seat`` plate in the sit-to-stand frame (force on the
    body; CoP from the origin), or None if [lab] names none."""
    fm = lab.forces.get(name)
    if fm is None:
        return None
    if rec is None and storage is None:
        raise TrialError(f"{lab.where}: [lab] {name}", "no analog channels or mot file to read the plate from")
    lf = mapped_force(rec, storage, fm, lab, name)
    warnings += lf.notes
    if lf.unloaded is not None and lf.unloaded.any():
        warnings.append(f"{lf.source} ({name}): {int(lf.unloaded.sum())} of {lf.t.size} samples unloaded "
                        f"(below {UNLOADED_N:g} N), left empty")
    cop = lab_to_plane(lf.cop, lab, origin) if lf.cop is not None else None
    return Plate(lf.source.split(": ")[0], lf.t, lab_vector_to_plane(lf.force, lab), cop, lf.unloaded)


def _seat_off_event(rec, lab: LabMap) -> float | None:
    """The time (s, recording clock) of the C3D event ``[lab] seat_off`` names."""
    em = lab.events.get("seat_off")
    if em is None:
        return None
    hits = [e for e in rec.events if e.label == em.label and (em.context is None or e.context == em.context)]
    if len(hits) < em.occurrence:
        have = ", ".join(sorted({f"{e.label!r} ({e.context})" for e in rec.events})) or "none"
        raise TrialError(f"{lab.where}: [lab] seat_off", f"{rec.path} has {len(hits)} event(s) {em.label!r}"
                         + (f" in context {em.context!r}" if em.context else "")
                         + f", occurrence {em.occurrence} asked (its events: {have})")
    return hits[em.occurrence - 1].time_s
