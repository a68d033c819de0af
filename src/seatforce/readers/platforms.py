"""C3D force platforms (FORCE_PLATFORM group, types 1 to 4) computed from the
raw analog channels, in one convention:

**the force the plate exerts on the body**, in lab axes (N), applied at the
centre of pressure (CoP, lab coordinates, m) on the plate's surface, with
the free moment about the plate's normal through the CoP (lab vector, N m).

This is how real systems store plates (Vicon Nexus, Qualisys, BTS, Cortex,
AMASS): the channels are the reaction on the subject in the plate's axes,
whose z points down into the floor, so a standing subject gives Fz < 0 in
plate axes and +z (up) in a z-up lab.  The algebra (c3d.org, "Force
platforms"; Kistler's formulae for type 3):

- plate axes from FORCE_PLATFORM:CORNERS (lab coordinates, quadrants +x+y,
  -x+y, -x-y, +x-y): x along corner1 - corner2, y along corner1 - corner4,
  z = x cross y, y = z cross x (orthonormal); the surface centre is the
  corners' mean.
- FORCE_PLATFORM:ORIGIN (plate axes): from the transducer origin to the
  surface centre, z <= 0.  A positive z (the older AMTI / Vicon habit) is
  read with all three components negated (type 3: its z only, since x and y
  are the sensors' offsets a, b).
- type 1: Fx Fy Fz, CoPx CoPy (plate axes, from the surface centre), Tz.
  type 2: Fx Fy Fz Mx My Mz about the transducer origin.  type 4: type 2
  after FORCE_PLATFORM:CAL_MATRIX (6 x 6; row i of the first two indices
  gives output i: w = CAL @ channels).  type 3: fx12 fx34 fy14 fy23 fz1 fz2
  fz3 fz4 with sensor offsets a = ORIGIN x, b = ORIGIN y:
  Mx = b (fz1 + fz2 - fz3 - fz4), My = a (fz2 + fz3 - fz1 - fz4),
  Mz = b (fx34 - fx12) + a (fy14 - fy23).
- moments moved to the surface centre: M_c = M_o + F x ORIGIN; then
  CoP = (-M_y / F_z, M_x / F_z, 0) and Tz = M_z - (x F_y - y F_x).

The plate is **unloaded** while the force's component along the surface's
outward normal is below :data:`UNLOADED_N`: force, CoP and free moment are
then NaN (counted in :attr:`PlatformReading.unloaded`), never a CoP divided
by noise.  FORCE_PLATFORM:ZERO is not applied (Nexus writes [1, 0], "none";
the channels are taken as the system zeroed them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TrialError
from .units import force_factor, is_voltage, length_factor, moment_factor

UNLOADED_N = 20.0
"""A plate carrying less than this along its normal (N) is unloaded: its samples are empty."""

CHANNELS = {1: 6, 2: 6, 3: 8, 4: 6}
"""Analog channels per platform type."""


@dataclass(frozen=True)
class PlatformSpec:
    """One platform's FORCE_PLATFORM parameters, in SI.

    number : 1-based; kind : TYPE 1-4; channels : 0-based analog columns;
    factors : SI factor of each channel's unit (for type 4, of the
    calibrated outputs); corners : (4, 3) m lab; origin : (3,) m plate
    axes; cal : (6, 6) for type 4, else None.
    """

    number: int
    kind: int
    channels: tuple[int, ...]
    factors: tuple[float, ...]
    corners: np.ndarray
    origin: np.ndarray
    cal: np.ndarray | None


@dataclass(frozen=True)
class PlatformReading:
    """A platform's samples at ``t`` (k,) s (the analog clock, 0 at the first frame).

    force : (k, 3) N on the body, lab axes; cop : (k, 3) m, lab
    coordinates; free_moment : (k, 3) N m, lab axes (along the normal);
    NaN where unloaded or where a channel is missing.  unloaded : (k,)
    bool.  normal : (3,) the surface's outward unit normal (towards the
    body) in lab axes; corners : (4, 3) m.  peak : (largest |force| over every
    finite sample, loaded or not, N; its time s), for the plausibility check.
    """

    number: int
    kind: int
    t: np.ndarray
    force: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    unloaded: np.ndarray
    normal: np.ndarray
    corners: np.ndarray
    peak: tuple[float, float] = (0.0, 0.0)

    @property
    def n_unloaded(self) -> int:
        """Samples left empty because the plate carried less than UNLOADED_N."""
        return int(self.unloaded.sum())


def plate_axes(corners) -> tuple[np.ndarray, np.ndarray]:
    """(R, centre): R (3, 3) has the plate's x, y, z axes as columns in lab
    axes, from the CORNERS (4, 3); centre (3,) their mean."""
    c = np.asarray(corners, float)
    x = c[0] - c[1]
    y = c[0] - c[3]
    z = np.cross(x, y)
    y = np.cross(z, x)
    R = np.stack([v / np.linalg.norm(v) for v in (x, y, z)], 1)
    return R, c.mean(0)


def plate_wrench(spec: PlatformSpec, ch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, M): (k, 3) N and N m in plate axes, the moment about the surface
    centre, from the channels ``ch`` (k, n) in the file's units (scaled)."""
    ch = ch * np.asarray(spec.factors) if spec.kind != 4 else ch
    if spec.kind == 4:
        w = ch @ spec.cal.T
        F, M = w[:, :3] * np.asarray(spec.factors[:3]), w[:, 3:] * np.asarray(spec.factors[3:])
    elif spec.kind == 3:
        a, b = spec.origin[0], spec.origin[1]
        fz = ch[:, 4:8]
        F = np.stack([ch[:, 0] + ch[:, 1], ch[:, 2] + ch[:, 3], fz.sum(1)], 1)
        M = np.stack([b * (fz[:, 0] + fz[:, 1] - fz[:, 2] - fz[:, 3]),
                      a * (fz[:, 1] + fz[:, 2] - fz[:, 0] - fz[:, 3]),
                      b * (ch[:, 1] - ch[:, 0]) + a * (ch[:, 2] - ch[:, 3])], 1)
        return F, M + np.cross(F, [0.0, 0.0, spec.origin[2]])
    else:
        F, M = ch[:, :3], ch[:, 3:6]           # type 1: M holds CoPx, CoPy (read_platform's) and Tz
    if spec.kind == 1:
        return F, M
    return F, M + np.cross(F, spec.origin)


def read_platform(spec: PlatformSpec, analogs: np.ndarray, rate: float) -> PlatformReading:
    """The platform's force on the body, CoP and free moment in lab axes
    (module docstring), from the scaled analogs (k, A) at ``rate`` Hz."""
    R, centre = plate_axes(spec.corners)
    ch = analogs[:, list(spec.channels)]
    F, M = plate_wrench(spec, ch)
    k = F.shape[0]
    missing = ~np.isfinite(ch).all(1)
    unloaded = ~missing & ~(-F[:, 2] >= UNLOADED_N)
    ok = ~missing & ~unloaded
    cop = np.full((k, 3), np.nan)
    tz = np.full(k, np.nan)
    if spec.kind == 1:
        cop[ok, :2] = ch[ok, 3:5] * np.asarray(spec.factors[3:5])
        tz[ok] = M[ok, 2]
    else:
        cop[ok, 0] = -M[ok, 1] / F[ok, 2]
        cop[ok, 1] = M[ok, 0] / F[ok, 2]
        tz[ok] = M[ok, 2] - (cop[ok, 0] * F[ok, 1] - cop[ok, 1] * F[ok, 0])
    cop[ok, 2] = 0.0
    force = np.where(ok[:, None], F @ R.T, np.nan)
    free = np.where(ok[:, None], tz[:, None] * R[:, 2], np.nan)
    with np.errstate(over="ignore"):
        mag = np.linalg.norm(np.where(missing[:, None], 0.0, F), axis=1) if k else np.zeros(1)
    i = int(np.argmax(mag))
    return PlatformReading(spec.number, spec.kind, np.arange(k) / rate, force, cop @ R.T + centre, free,
                           unloaded, -R[:, 2], np.asarray(spec.corners, float), (float(mag[i]), i / rate))


# ---------------------------------------------------------------- FORCE_PLATFORM parameters

def platform_specs(d, length_m: float) -> tuple[dict[int, PlatformSpec], dict[int, tuple[str, str]]]:
    """Every platform of a C3D file (:class:`seatforce.readers.c3d.C3DData`),
    CORNERS and ORIGIN in POINT:UNITS (``length_m`` metres each): (readable
    platforms by number, number -> (where, problem) of one that cannot be read)."""
    used = d.number("FORCE_PLATFORM", "USED")
    specs, problems = {}, {}
    for n in range(1, int(used or 0) + 1):
        try:
            specs[n] = _spec(d, n, length_m)
        except TrialError as exc:
            problems[n] = (exc.where, exc.problem)
    return specs, problems


def _plate_param(d, name: str, n: int, shape: tuple[int, ...]) -> np.ndarray:
    """Plate n's slice of FORCE_PLATFORM:name, dimensions ``shape`` + (USED,)."""
    p = d.get("FORCE_PLATFORM", name)
    size = int(np.prod(shape))
    v = np.zeros(0) if p is None or p.kind == -1 else np.asarray(p.values, float).ravel(order="F")
    if v.size < n * size:
        raise TrialError(f"{d.path}: parameter FORCE_PLATFORM:{name}",
                         f"holds {v.size} values, platform {n} needs {n * size} ({'x'.join(map(str, shape))} each)")
    return v[(n - 1) * size:n * size].reshape(shape, order="F")


def _spec(d, n: int, length_m: float) -> PlatformSpec:
    where = f"{d.path}: force platform {n}"
    types = d.numbers("FORCE_PLATFORM", "TYPE")
    if types.size < n:
        raise TrialError(f"{d.path}: parameter FORCE_PLATFORM:TYPE", f"has {types.size} values, platform {n} needs one")
    kind = int(types[n - 1])
    if kind not in CHANNELS:
        raise TrialError(where, f"FORCE_PLATFORM:TYPE {kind} is not supported (types 1 to 4 are)")
    ch_param = d.get("FORCE_PLATFORM", "CHANNEL")
    rows = ch_param.dims[0] if ch_param is not None and ch_param.dims else CHANNELS[kind]
    if rows < CHANNELS[kind]:
        raise TrialError(f"{d.path}: parameter FORCE_PLATFORM:CHANNEL",
                         f"has {rows} channels per platform, type {kind} needs {CHANNELS[kind]}")
    chans = _plate_param(d, "CHANNEL", n, (rows,))[:CHANNELS[kind]].astype(int) - 1
    n_an = d.analogs.shape[1]
    if chans.min() < 0 or chans.max() >= n_an:
        raise TrialError(f"{d.path}: parameter FORCE_PLATFORM:CHANNEL",
                         f"platform {n} uses analog channel {int(chans.max()) + 1 if chans.max() >= n_an else 0}, "
                         f"the file has 1 to {n_an}")
    corners = _plate_param(d, "CORNERS", n, (3, 4)).T * length_m
    if not np.linalg.norm(np.cross(corners[0] - corners[1], corners[0] - corners[3])) > 0:
        raise TrialError(f"{d.path}: parameter FORCE_PLATFORM:CORNERS", f"platform {n}'s corners span no surface")
    origin = _plate_param(d, "ORIGIN", n, (3,)) * length_m
    if origin[2] > 0:
        origin = origin * np.array([1.0, 1.0, -1.0]) if kind == 3 else -origin
    cal = _plate_param(d, "CAL_MATRIX", n, (6, 6)) if kind == 4 else None
    if not (np.isfinite(origin).all() and (cal is None or np.isfinite(cal).all())):
        raise TrialError(f"{d.path}: force platform {n}", "FORCE_PLATFORM:ORIGIN or CAL_MATRIX is not finite")
    factors = _factors(d, n, kind, tuple(int(c) for c in chans), length_m)
    return PlatformSpec(n, kind, tuple(int(c) for c in chans), factors, corners, origin, cal)


_ROLES = {1: "FFFLLM", 2: "FFFMMM", 3: "FFFFFFFF"}
"""Per type, what each channel is: F force, M moment, L length (type 1's CoP)."""


def _factors(d, n: int, kind: int, chans: tuple[int, ...], length_m: float) -> tuple[float, ...]:
    """SI factor of each channel from ANALOG:UNITS (an empty unit is the C3D
    default: N, N x POINT:UNITS, POINT:UNITS).  A type-4 plate's channels
    are raw signals (V allowed): its calibrated outputs are N and
    N x POINT:UNITS, unless the channels say N and a moment unit."""
    units = d.strings("ANALOG", "UNITS")
    labels = d.strings("ANALOG", "LABELS")
    u = [units[c] if c < len(units) else "" for c in chans]
    if kind == 4:
        if all(force_factor(x) for x in u[:3]) and all(moment_factor(x) for x in u[3:]):
            return tuple(force_factor(x) for x in u[:3]) + tuple(moment_factor(x) for x in u[3:])
        return (1.0, 1.0, 1.0, length_m, length_m, length_m)
    out = []
    for c, unit, role in zip(chans, u, _ROLES[kind]):
        get, default, what = {"F": (force_factor, 1.0, "a force (N)"),
                              "M": (moment_factor, length_m, "a moment (N mm)"),
                              "L": (length_factor, length_m, "a length (mm)")}[role]
        f = default if unit.strip() == "" else get(unit)
        if f is None:
            name = labels[c] if c < len(labels) else f"analog channel {c + 1}"
            raw = " (volts: a raw signal, not converted by the system)" if is_voltage(unit) else ""
            raise TrialError(f"{d.path}: force platform {n}, ANALOG:UNITS of {name!r}",
                             f"{unit!r}{raw}: a type-{kind} plate's channel must be {what}")
        out.append(f)
    return tuple(out)
