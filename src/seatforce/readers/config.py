"""trial.toml: parsing and validation (FORMATS.md, "trial.toml").

Required: ``format = "seatforce-trial/1"``, ``[chair]`` (all keys but
``mu_sd``), ``[seat_contact]``, and body parameters from ``[subject]`` or
``[segments]`` (a segment in ``[segments]`` overrides the regression; without
``[subject]`` all three are needed).  Unknown keys are reported as warnings,
never silently used.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..model.anthropometry import body_from_subject
from ..model.body import Body, Chair, Segment
from ..errors import TrialError


FORMAT = "seatforce-trial/1"

_CHAIR_KEYS = ("D1_m", "D2_m", "L_alpha_m", "L_beta_m", "L_gamma_m", "seat_back_deg",
               "footrest_deg", "mu_B", "mu_C")
_SEGMENT_KEYS = ("mass_kg", "length_m", "com_m", "inertia_kgm2")
_QUANTITIES = ("F_aN", "F_aT", "F_kx", "F_ky", "F_hx", "F_hy", "F_BN", "F_BT", "F_CN", "F_CT", "tau_k", "tau_h")
QUANTITY_SD_KEYS = {q: f"{q}_sd_{'Nm' if q.startswith('tau') else 'N'}" for q in _QUANTITIES}
"""[noise] key of each measured quantity's own noise sd (e.g. F_aT_sd_N, tau_k_sd_Nm)."""
_SECTIONS = {
    "format": None, "name": None, "subject": ("mass_kg", "height_m", "sex"),
    "segments": ("shank", "thigh", "torso"), "chair": _CHAIR_KEYS + ("mu_sd",),
    "seat_contact": ("mode",),
    "noise": ("angle_sd_deg", "marker_sd_m", "force_sd_N", *QUANTITY_SD_KEYS.values()),
    "forceplate": ("rate_hz", "gain_N_per_count", "offset_counts", "dbc", "signals"),
    "camera": ("homography", "led_roi"),
    "data": ("angles", "markers", "footrest", "forceplate", "video", "seatback", "seat", "c3d", "trc", "mot"),
    "markers": None, "lab": None,
}


@dataclass(frozen=True)
class Noise:
    """Sensor noise figures (1 sigma), None where trial.toml does not fix them."""

    angle_sd: float | None = None      # rad
    marker_sd: float | None = None     # m
    force_sd: float | None = None      # N, the default of every measured force
    quantity_sd: tuple[tuple[str, float], ...] = ()   # (quantity, sd) where trial.toml names one

    def force_sd_of(self, name: str) -> float | None:
        """1-sigma noise of measured quantity ``name`` (N or N m): its own figure, else force_sd."""
        return dict(self.quantity_sd).get(name, self.force_sd)


@dataclass(frozen=True)
class SignalMap:
    """A further DBC signal of the force plate's message decoded into a
    measured quantity: quantity = gain_N_per_count * (signal - offset_counts)."""

    quantity: str
    signal: str
    gain_N_per_count: float
    offset_counts: float


@dataclass(frozen=True)
class ForcePlate:
    rate_hz: float
    gain_N_per_count: float
    offset_counts: float
    dbc: str | None = None
    signals: tuple[SignalMap, ...] = ()     # [forceplate] signals: further quantities on the bus


@dataclass(frozen=True)
class Camera:
    homography: tuple[tuple[float, float, float], ...]
    led_roi: tuple[int, int, int, int]


@dataclass(frozen=True)
class MarkerSpec:
    name: str
    hsv_lo: tuple[int, int, int]
    hsv_hi: tuple[int, int, int]


@dataclass(frozen=True)
class TrialConfig:
    """A validated trial.toml."""

    path: str
    name: str
    body: Body
    chair: Chair
    seat_contact: str                   # "on" | "off" | "auto"
    noise: Noise
    forceplate: ForcePlate | None
    camera: Camera | None
    files: dict[str, str]
    markers: tuple[MarkerSpec, ...]
    body_from: str                      # "segments" | "subject" | "subject+segments"
    warnings: tuple[str, ...] = field(default=())
    lab: "LabMap | None" = None         # [lab]: how to read a C3D or TRC+MOT recording


MAX_TOML_BYTES = 10_000_000
"""A trial.toml is a page of settings; anything far larger is not one."""


def read_toml(path) -> dict:
    """Parse a TOML file; TrialError (one line) for anything that is not one:
    missing, a directory or device, binary, not UTF-8, malformed, nested too deeply."""
    from .files import require_file

    path = Path(path)
    require_file(path)
    if path.stat().st_size > MAX_TOML_BYTES:
        raise TrialError(path, f"{path.stat().st_size} bytes: too large for a settings file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise TrialError(path, "not a UTF-8 text file") from None
    if "\0" in text:
        raise TrialError(path, "not a text file (it holds NUL bytes)")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TrialError(path, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise TrialError(path, "not valid TOML for a trial: arrays or tables nested too deeply") from None


def load_config(path) -> TrialConfig:
    """Read and validate a trial.toml; raises TrialError."""
    raw = read_toml(path)
    try:
        return parse_config(raw, str(path))
    except RecursionError:
        raise TrialError(path, "values nested too deeply") from None


PLAUSIBLE = {
    # (lowest, highest, unit) a real trial can hold; far outside is a typo or a unit slip
    "body_mass_kg": (1.0, 500.0, "kg"),
    "height_m": (0.3, 3.0, "m"),
    "segment_mass_kg": (0.01, 300.0, "kg"),
    "length_m": (0.0, 5.0, "m"),
    "inertia_kgm2": (0.0, 100.0, "kg m^2"),
    "mu": (0.0, 5.0, ""),
    "angle_sd_deg": (0.0, 45.0, "deg"),
    "marker_sd_m": (0.0, 0.5, "m"),
    "force_sd_N": (0.0, 5000.0, "N"),
    "rate_hz": (1.0, 1e6, "Hz"),
    "gain_N_per_count": (-1e4, 1e4, "N/count"),
    "offset_counts": (-1e12, 1e12, "counts"),
}


class _Reader:
    def __init__(self, where: str):
        self.where = where
        self.warnings: list[str] = []

    def fail(self, key: str, problem: str):
        raise TrialError(f"{self.where}: {key}", problem)

    def table(self, raw: dict, name: str, *, required: bool):
        if name not in raw:
            if required:
                raise TrialError(self.where, f"missing section [{name}]")
            return None
        t = raw[name]
        if not isinstance(t, dict):
            self.fail(name, "must be a table")
        return t

    def number(self, t: dict, section: str, key: str, *, required=True, positive=False,
               nonneg=False, lo=None, hi=None, default=None, plausible=None):
        """A finite number; ``plausible`` = (lo, hi, unit) bounds what a real trial can
        hold (inclusive): a value outside is refused with the range, not used."""
        label = f"[{section}] {key}"
        if key not in t:
            if required:
                raise TrialError(self.where, f"missing key {key} in [{section}]")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(label, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            self.fail(label, f"must be finite, got {v}")
        if positive and v <= 0:
            self.fail(label, f"must be > 0, got {v:g}")
        if nonneg and v < 0:
            self.fail(label, f"must be >= 0, got {v:g}")
        if lo is not None and v <= lo or hi is not None and v >= hi:
            self.fail(label, f"must be between {lo:g} and {hi:g} (exclusive), got {v:g}")
        if plausible is not None:
            plo, phi, unit = plausible
            if not plo <= v <= phi:
                self.fail(label, f"{v:g} {unit} is implausible: expected {plo:g} to {phi:g} {unit}")
        return v

    def unknown(self, t: dict, section: str, known):
        for k in t:
            if k not in known:
                self.warnings.append(f"{self.where}: [{section}] unknown key {k!r} ignored")


def _segment(r: _Reader, t, name: str) -> Segment:
    label = f"segments.{name}"
    if not isinstance(t, dict):
        r.fail(f"[segments] {name}", "must be a table {mass_kg, length_m, com_m, inertia_kgm2}")
    r.unknown(t, label, _SEGMENT_KEYS)
    m = r.number(t, label, "mass_kg", positive=True, plausible=PLAUSIBLE["segment_mass_kg"])
    L = r.number(t, label, "length_m", positive=True, plausible=PLAUSIBLE["length_m"])
    c = r.number(t, label, "com_m", positive=True, plausible=PLAUSIBLE["length_m"])
    inertia = r.number(t, label, "inertia_kgm2", positive=True, plausible=PLAUSIBLE["inertia_kgm2"])
    if c >= L:
        r.fail(f"[{label}] com_m", f"the centre of mass ({c:g} m) must lie within the segment (length {L:g} m)")
    return Segment(m, L, c, inertia)


def subject_keys(r: _Reader, subject: dict) -> tuple[float, float, str]:
    """[subject] mass_kg, height_m and sex, validated."""
    r.unknown(subject, "subject", _SECTIONS["subject"])
    mass = r.number(subject, "subject", "mass_kg", positive=True, plausible=PLAUSIBLE["body_mass_kg"])
    height = r.number(subject, "subject", "height_m", positive=True, plausible=PLAUSIBLE["height_m"])
    if "sex" not in subject:
        raise TrialError(r.where, "missing key sex in [subject]")
    sex = subject["sex"]
    if sex not in ("male", "female"):
        r.fail("[subject] sex", f'must be "male" or "female", got {sex!r}')
    return mass, height, sex


def segment_tables(r: _Reader, segments: dict | None, names, *, have_subject: bool) -> dict[str, Segment]:
    """The segments [segments] gives (all of ``names`` needed without [subject])."""
    segs = {}
    if segments is not None:
        r.unknown(segments, "segments", names)
        for nm in names:
            if nm in segments:
                segs[nm] = _segment(r, segments[nm], nm)
            elif not have_subject:
                raise TrialError(r.where, f"missing key {nm} in [segments]")
    return segs


def _int_triplet(r: _Reader, v, label: str, hi: int):
    if (not isinstance(v, list) or len(v) != 3
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v)):
        r.fail(label, f"must be three numbers, got {v!r}")
    if any(x < 0 or x > hi_ for x, hi_ in zip(v, (179, 255, 255))):
        r.fail(label, f"out of OpenCV's HSV range (H 0-179, S and V 0-255): {v!r}")
    return tuple(int(x) for x in v)


def _signal_maps(r: _Reader, t, fp: ForcePlate) -> tuple[SignalMap, ...]:
    """[forceplate] signals = { F_aT = "ShearStrain" } (the plate's gain and
    offset) or { F_aT = { signal = "ShearStrain", gain_N_per_count = ..., offset_counts = ... } }."""
    if not isinstance(t, dict):
        r.fail("[forceplate] signals", 'must be a table { QUANTITY = "DBC signal", ... }')
    out = []
    for q, spec in t.items():
        label = f"[forceplate] signals.{q}"
        if q not in _QUANTITIES:
            r.fail(label, f"unknown quantity (one of {', '.join(_QUANTITIES)})")
        if q == "F_aN":
            r.fail(label, "F_aN is the plate's RawStrain; map only further quantities")
        if isinstance(spec, str):
            spec = {"signal": spec}
        if not isinstance(spec, dict) or not isinstance(spec.get("signal"), str) or not spec["signal"]:
            r.fail(label, 'must be a DBC signal name or a table { signal = "...", gain_N_per_count, offset_counts }')
        r.unknown(spec, f"forceplate.signals.{q}", ("signal", "gain_N_per_count", "offset_counts"))
        sec = f"forceplate.signals.{q}"
        gain = r.number(spec, sec, "gain_N_per_count", required=False, default=fp.gain_N_per_count,
                         plausible=PLAUSIBLE["gain_N_per_count"])
        if gain == 0:
            r.fail(f"[{sec}] gain_N_per_count", "must not be zero")
        out.append(SignalMap(q, spec["signal"], gain,
                             r.number(spec, sec, "offset_counts", required=False, default=fp.offset_counts)))
    return tuple(out)


def parse_config(raw: dict[str, Any], where: str = "trial.toml") -> TrialConfig:
    """Validate a parsed trial.toml (a dict as tomllib returns it)."""
    r = _Reader(where)
    for k in raw:
        if k not in _SECTIONS:
            r.warnings.append(f"{where}: unknown key or section {k!r} ignored")
    if "format" not in raw:
        raise TrialError(where, f'missing key format (expected "{FORMAT}")')
    if raw["format"] != FORMAT:
        r.fail("format", f'expected "{FORMAT}", got {raw["format"]!r}')
    name = raw.get("name", Path(where).parent.name)
    if not isinstance(name, str):
        r.fail("name", "must be a string")
    body, body_from = _body(r, raw)
    chair = _chair(r, raw)
    mode = _seat_mode(r, raw)
    noise = _noise(r, raw)
    fp = _forceplate(r, raw)
    cam = _camera(r, raw)
    files = _files(r, raw)
    markers = _marker_specs(r, raw)
    lab = lab_section(r, raw, files, roles=SEATED_ROLES, forces=("footrest",))
    return TrialConfig(where, name, body, chair, mode, noise, fp, cam, files, markers,
                       body_from, tuple(r.warnings), lab)


def _body(r: _Reader, raw) -> tuple[Body, str]:
    """The body from [subject] (de Leva's regressions) and/or [segments], and which gave it."""
    subject = r.table(raw, "subject", required=False)
    segments = r.table(raw, "segments", required=False)
    if subject is None and segments is None:
        raise TrialError(r.where, "missing section [segments] (or [subject] to derive it)")
    base = None
    if subject is not None:
        mass, height, sex = subject_keys(r, subject)
        base = body_from_subject(mass, height, sex)
    segs = segment_tables(r, segments, _SECTIONS["segments"], have_subject=base is not None)
    if base is None:
        return Body(segs["shank"], segs["thigh"], segs["torso"]), "segments"
    body = Body(segs.get("shank", base.shank), segs.get("thigh", base.thigh), segs.get("torso", base.torso))
    return body, "subject+segments" if segs else "subject"


def _chair(r: _Reader, raw) -> Chair:
    ch = r.table(raw, "chair", required=True)
    r.unknown(ch, "chair", _SECTIONS["chair"])
    L5 = PLAUSIBLE["length_m"]
    D1 = r.number(ch, "chair", "D1_m", nonneg=True, plausible=L5)
    D2 = r.number(ch, "chair", "D2_m", nonneg=True, plausible=L5)
    La = r.number(ch, "chair", "L_alpha_m", positive=True, plausible=L5)
    Lb = r.number(ch, "chair", "L_beta_m", positive=True, plausible=L5)
    Lg = r.number(ch, "chair", "L_gamma_m", positive=True, plausible=L5)
    back = r.number(ch, "chair", "seat_back_deg", lo=0, hi=180)
    foot = r.number(ch, "chair", "footrest_deg", lo=-90, hi=90)
    mu_B = r.number(ch, "chair", "mu_B", nonneg=True, plausible=PLAUSIBLE["mu"])
    mu_C = r.number(ch, "chair", "mu_C", nonneg=True, plausible=PLAUSIBLE["mu"])
    mu_sd = r.number(ch, "chair", "mu_sd", required=False, nonneg=True, default=0.0, plausible=PLAUSIBLE["mu"])
    if D2 >= La:
        r.fail("[chair] D2_m", f"must be smaller than L_alpha_m ({La:g} m): the ankle would sit above the seat edge")
    return Chair(D1, D2, La, Lb, Lg, math.radians(back), math.radians(foot), mu_B, mu_C, mu_sd)


def _seat_mode(r: _Reader, raw) -> str:
    sc = r.table(raw, "seat_contact", required=True)
    r.unknown(sc, "seat_contact", ("mode",))
    if "mode" not in sc:
        raise TrialError(r.where, "missing key mode in [seat_contact]")
    mode = sc["mode"]
    if mode not in ("on", "off", "auto"):
        r.fail("[seat_contact] mode", f'must be "on", "off" or "auto", got {mode!r}')
    return mode


def _noise(r: _Reader, raw) -> Noise:
    t = r.table(raw, "noise", required=False) or {}
    r.unknown(t, "noise", _SECTIONS["noise"])
    asd = r.number(t, "noise", "angle_sd_deg", required=False, positive=True, plausible=PLAUSIBLE["angle_sd_deg"])
    quantity_sd = tuple((q, r.number(t, "noise", key, positive=True, plausible=PLAUSIBLE["force_sd_N"]))
                        for q, key in QUANTITY_SD_KEYS.items() if key in t)
    return Noise(None if asd is None else math.radians(asd),
                 r.number(t, "noise", "marker_sd_m", required=False, positive=True, plausible=PLAUSIBLE["marker_sd_m"]),
                 r.number(t, "noise", "force_sd_N", required=False, positive=True, plausible=PLAUSIBLE["force_sd_N"]),
                 quantity_sd)


def _forceplate(r: _Reader, raw) -> ForcePlate | None:
    t = r.table(raw, "forceplate", required=False)
    if t is None:
        return None
    r.unknown(t, "forceplate", _SECTIONS["forceplate"])
    dbc = t.get("dbc")
    if dbc is not None and not isinstance(dbc, str):
        r.fail("[forceplate] dbc", "must be a file name")
    fp = ForcePlate(r.number(t, "forceplate", "rate_hz", positive=True, plausible=PLAUSIBLE["rate_hz"]),
                    r.number(t, "forceplate", "gain_N_per_count", plausible=PLAUSIBLE["gain_N_per_count"]),
                    r.number(t, "forceplate", "offset_counts", plausible=PLAUSIBLE["offset_counts"]), dbc)
    if fp.gain_N_per_count == 0:
        r.fail("[forceplate] gain_N_per_count", "must not be zero")
    if "signals" in t:
        fp = ForcePlate(fp.rate_hz, fp.gain_N_per_count, fp.offset_counts, fp.dbc, _signal_maps(r, t["signals"], fp))
    return fp


def _camera(r: _Reader, raw) -> Camera | None:
    t = r.table(raw, "camera", required=False)
    if t is None:
        return None
    r.unknown(t, "camera", _SECTIONS["camera"])
    Hm = t.get("homography")
    if Hm is None:
        raise TrialError(r.where, "missing key homography in [camera]")
    if (not isinstance(Hm, list) or len(Hm) != 3
            or any(not isinstance(row, list) or len(row) != 3 for row in Hm)
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                   for row in Hm for x in row)):
        r.fail("[camera] homography", "must be a 3 x 3 array of numbers")
    import numpy as np
    sv = np.linalg.svd(np.array(Hm, float), compute_uv=False) if np.isfinite(np.array(Hm, float)).all() else None
    if sv is None or not np.isfinite(sv).all() or sv[-1] <= 1e-12 * sv[0]:
        r.fail("[camera] homography", "is singular (or overflows): it cannot map pixels to the chair")
    roi = t.get("led_roi")
    if roi is None:
        raise TrialError(r.where, "missing key led_roi in [camera]")
    if (not isinstance(roi, list) or len(roi) != 4
            or any(isinstance(x, bool) or not isinstance(x, int) for x in roi)
            or roi[0] < 0 or roi[1] < 0 or roi[2] <= 0 or roi[3] <= 0):
        r.fail("[camera] led_roi", f"must be [x, y, width, height] in whole pixels, got {roi!r}")
    return Camera(tuple(tuple(float(x) for x in row) for row in Hm), tuple(roi))


def _files(r: _Reader, raw) -> dict[str, str | None]:
    """[data]: the data files' names (the defaults of FORMATS.md where not given)."""
    t = r.table(raw, "data", required=False) or {}
    r.unknown(t, "data", _SECTIONS["data"])
    files = {"angles": "angles.csv", "markers": "markers.csv", "footrest": "footrest.csv",
             "forceplate": "forceplate.log", "video": None, "seatback": "seatback.csv", "seat": "seat.csv",
             "c3d": None, "trc": None, "mot": None}
    for k, v in t.items():
        if k in files:
            if not isinstance(v, str) or not v:
                r.fail(f"[data] {k}", "must be a file name")
            files[k] = v
    return files


def _marker_specs(r: _Reader, raw) -> tuple[MarkerSpec, ...]:
    """[markers]: each marker's HSV range (OpenCV's scale)."""
    markers = []
    for mname, spec in (r.table(raw, "markers", required=False) or {}).items():
        if not isinstance(spec, dict):
            r.fail(f"[markers] {mname}", "must be a table {hsv_lo, hsv_hi}")
        for key in ("hsv_lo", "hsv_hi"):
            if key not in spec:
                raise TrialError(r.where, f"missing key {key} in [markers.{mname}]")
        lo = _int_triplet(r, spec["hsv_lo"], f"[markers.{mname}] hsv_lo", 179)
        hi = _int_triplet(r, spec["hsv_hi"], f"[markers.{mname}] hsv_hi", 179)
        markers.append(MarkerSpec(mname, lo, hi))
    return tuple(markers)


# ---------------------------------------------------------------- [lab]

SEATED_ROLES = ("knee", "hip", "shoulder")
STS_ROLES = ("ankle", "knee", "hip", "shoulder")
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class ForceMap:
    """Which channels give one measured force (names of C3D analog channels or
    MOT columns; a leading '-' negates a channel).

    F_aN, F_aT : the footrest's normal and tangential force directly (N); or
    force : three channels, the force on the body along the lab's x, y, z (N);
    cop : three channels, its point of application in lab coordinates (m);
    plate : or a C3D FORCE_PLATFORM by number (1-based), read by ezc3d in the
    lab frame: the force on the body is minus the platform's (a plate measures
    what the subject exerts on it), the CoP the platform's.
    """

    F_aN: str | None = None
    F_aT: str | None = None
    force: tuple[str, str, str] | None = None
    cop: tuple[str, str, str] | None = None
    plate: int | None = None            # a C3D force platform (1-based): force and CoP from its channels


@dataclass(frozen=True)
class LabMap:
    """A validated ``[lab]`` table: the lab frame to the sagittal plane.

    forward : the lab axis (index 0-2) and sign along which the person faces
        (seated: the chair's -x; sit-to-stand: +x); up : the lab's vertical.
    origin : the chair's origin (seated: B; sit-to-stand: the ankle) as lab
        coordinates (m), or a marker label (its median position), or None
        (sit-to-stand: the ankle marker).
    markers : model role (knee, hip, ...) -> marker label in the file.
    forces : "footrest" | "feet" | "seat" -> ForceMap.
    """

    where: str
    forward_axis: int
    forward_sign: float
    up_axis: int
    up_sign: float
    origin: tuple[float, float, float] | str | None
    markers: dict[str, str]
    forces: dict[str, ForceMap]


def _axis(r: "_Reader", t: dict, key: str):
    v = t.get(key)
    if v is None:
        raise TrialError(r.where, f"missing key {key} in [lab] (a lab axis such as \"+x\" or \"-y\")")
    if not isinstance(v, str) or not (1 <= len(v) <= 2) or v[-1].lower() not in _AXES \
            or (len(v) == 2 and v[0] not in "+-"):
        r.fail(f"[lab] {key}", f'must be a lab axis "+x", "-x", "+y", "-y", "+z" or "-z", got {v!r}')
    return _AXES[v[-1].lower()], -1.0 if v[0] == "-" else 1.0


def _channel_triple(r: "_Reader", v, label: str):
    if not isinstance(v, list) or len(v) != 3 or not all(isinstance(x, str) and x.lstrip("-") for x in v):
        r.fail(label, f"must be three channel names [x, y, z] (a leading '-' negates), got {v!r}")
    return tuple(v)


def _force_map(r: "_Reader", name: str, v) -> ForceMap:
    label = f"[lab] {name}"
    if not isinstance(v, dict):
        r.fail(label, "must be a table, e.g. { force = [\"Fx1\", \"Fy1\", \"Fz1\"] }")
    known = (("F_aN", "F_aT", "force", "cop", "plate") if name == "footrest" else ("force", "cop", "plate"))
    for k in v:
        if k not in known:
            r.fail(f"{label} {k}", f"unknown key (expected {', '.join(known)})")
    if "plate" in v:
        n = v["plate"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            r.fail(f"{label} plate", f"must be a force platform number (1, 2, ...), got {n!r}")
        if len(v) > 1:
            r.fail(f"{label} plate", "a platform gives force and CoP itself: no other key beside it")
        return ForceMap(force=tuple(f"-FP{n}.F{a}" for a in "xyz"), cop=tuple(f"FP{n}.C{a}" for a in "xyz"),
                        plate=n)
    for k in ("F_aN", "F_aT"):
        if k in v and (not isinstance(v[k], str) or not v[k].lstrip("-")):
            r.fail(f"{label} {k}", f"must be a channel name, got {v[k]!r}")
    fm = ForceMap(v.get("F_aN"), v.get("F_aT"),
                  _channel_triple(r, v["force"], f"{label} force") if "force" in v else None,
                  _channel_triple(r, v["cop"], f"{label} cop") if "cop" in v else None)
    if (fm.force is None) == (fm.F_aN is None):
        r.fail(label, "needs either force = [x, y, z]" + (" or F_aN (and F_aT)" if name == "footrest" else "")
               + ", not both")
    if fm.F_aT is not None and fm.F_aN is None:
        r.fail(f"{label} F_aT", "needs F_aN beside it")
    return fm


def parse_lab(r: "_Reader", t, *, roles, forces, need_markers: bool = True) -> LabMap:
    """Validate a ``[lab]`` table (see :class:`LabMap`); ``roles``: the marker
    roles the model needs; ``forces``: the force tables it may name;
    ``need_markers``: whether the kinematics come from the lab file (else only
    the axes and the forces are needed)."""
    if not isinstance(t, dict):
        r.fail("[lab]", "must be a table")
    known = ("forward", "up", "origin", "origin_m", "markers") + tuple(forces)
    for k in t:
        if k not in known:
            r.fail(f"[lab] {k}", f"unknown key (expected {', '.join(known)})")
    fwd = _axis(r, t, "forward")
    up = _axis(r, t, "up")
    if fwd[0] == up[0]:
        r.fail("[lab] up", f"must be another lab axis than forward ({t['forward']!r})")
    if "origin" in t and "origin_m" in t:
        r.fail("[lab] origin", "give origin (a marker label) or origin_m (coordinates), not both")
    origin = None
    if "origin_m" in t:
        o = t["origin_m"]
        if (not isinstance(o, list) or len(o) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in o)):
            r.fail("[lab] origin_m", f"must be three numbers (lab coordinates in metres), got {o!r}")
        origin = tuple(float(x) for x in o)
    elif "origin" in t:
        if not isinstance(t["origin"], str) or not t["origin"]:
            r.fail("[lab] origin", f"must be a marker label, got {t['origin']!r}")
        origin = t["origin"]
    elif "ankle" not in roles and need_markers:
        raise TrialError(r.where, "missing key origin (a marker label) or origin_m (lab coordinates of B) in [lab]")
    mk = t.get("markers")
    if mk is None and not need_markers:
        mk = {}
    if mk is None:
        raise TrialError(r.where, f"missing key markers in [lab] ({', '.join(roles)} -> marker labels)")
    if not isinstance(mk, dict):
        r.fail("[lab] markers", "must be a table {role = \"label\"}")
    for k, v in mk.items():
        if k not in roles:
            r.fail(f"[lab] markers.{k}", f"unknown role (expected {', '.join(roles)})")
        if not isinstance(v, str) or not v:
            r.fail(f"[lab] markers.{k}", f"must be a marker label, got {v!r}")
    for role in roles:
        if role not in mk and need_markers:
            raise TrialError(r.where, f"missing key {role} in [lab] markers")
    fm = {name: _force_map(r, name, t[name]) for name in forces if name in t}
    return LabMap(r.where, fwd[0], fwd[1], up[0], up[1], origin, dict(mk), fm)


def lab_section(r: "_Reader", raw: dict, files: dict, *, roles, forces) -> LabMap | None:
    """``[lab]`` and the lab files of ``[data]`` (c3d, or trc with an optional
    mot): checked together."""
    has_c3d, has_trc, has_mot = (files.get(k) is not None for k in ("c3d", "trc", "mot"))
    if has_c3d and (has_trc or has_mot):
        r.fail("[data] c3d", "give a c3d file, or a trc with a mot, not both")
    t = raw.get("lab")
    if t is None:
        if has_c3d or has_trc or has_mot:
            raise TrialError(r.where, "missing section [lab] (needed to read the lab files named in [data])")
        return None
    if not (has_c3d or has_trc or has_mot):
        r.warnings.append(f"{r.where}: [lab] given but [data] names no c3d, trc or mot file; [lab] ignored")
    return parse_lab(r, t, roles=roles, forces=forces, need_markers=has_c3d or has_trc)
