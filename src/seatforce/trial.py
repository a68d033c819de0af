"""A trial: who sat in which chair (the configuration) and what was measured.

:func:`load_trial` reads a trial folder of any format (CSV files, a video and
a CAN log, a C3D or TRC+MOT lab recording; FORMATS.md); :meth:`Trial.from_arrays`
and :meth:`Trial.from_dataframes` build the same object from data in memory.
Both go through the same validation: the configuration through trial.toml's
own parser (the same keys, ranges and messages), the data through the
checks the CSV readers apply (time strictly increasing, radians not
degrees, metres not millimetres, plausible newtons).
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .model.body import Body, Chair
from .options import SeatContact
from .readers.config import TrialConfig, parse_config
from .readers.csv import Table, check_time
from .readers.measurements import ANGLE_COLUMNS, BODY_MARKERS, ForceSamples, Measurements, from_angles, from_markers
from .readers.trial import TrialFolder, check_angles, check_markers, read_folder

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Subject:
    """A person, for body parameters from the de Leva (1996) regressions.

    mass_kg : body mass (kg); height_m : stature (m); sex : "male" or "female".
    """

    mass_kg: float
    height_m: float
    sex: str


@dataclass(frozen=True)
class Trial:
    """A validated trial.

    config : the trial's settings (body, chair, seat contact, noise, ...);
    measurements : kinematics and forces on one clock (time zero = start of
    force recording); directory : the folder it was read from (None when
    built in memory); inputs : the files it was read from (an output must be
    none of them); truth : known true values by column (simulated trials
    only); read_s : the time it took to read (s).
    """

    config: TrialConfig
    measurements: Measurements
    directory: str | None = None
    inputs: tuple[Path, ...] = ()
    truth: Mapping[str, NDArray[np.float64]] | None = field(default=None, repr=False)
    read_s: float = 0.0

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def body(self) -> Body:
        return self.config.body

    @property
    def chair(self) -> Chair:
        return self.config.chair

    def with_config(self, config: TrialConfig) -> "Trial":
        """The same measurements under other settings (a sensitivity study):
        angles from markers are recomputed for the new chair."""
        meas = self.measurements
        if meas.markers is not None:
            from .model.markers import angles_from_markers
            m = meas.markers
            meas = replace(meas, angles=angles_from_markers(m["knee"], m["hip"], m["shoulder"], config.chair))
        return replace(self, config=config, measurements=meas)

    def with_chair(self, chair: Chair) -> "Trial":
        """The same trial in another chair (e.g. another friction coefficient)."""
        return self.with_config(replace(self.config, chair=chair))

    @classmethod
    def from_folder(cls, folder: TrialFolder, *, progress: bool = False) -> "Trial":
        """The trial of a folder already read (:func:`seatforce.readers.trial.read_folder`):
        its video tracked and its CAN log decoded here."""
        import time
        t0 = time.perf_counter()
        meas = folder.measurements(progress=progress)
        return cls(folder.config, meas, folder.directory, tuple(folder.inputs()), read_s=time.perf_counter() - t0)

    @classmethod
    def from_arrays(cls, time: ArrayLike, *, body: Body | Subject, chair: Chair,
                    angles: ArrayLike | Mapping[str, ArrayLike] | None = None,
                    markers: Mapping[str, ArrayLike] | None = None,
                    forces: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
                    seat_contact: SeatContact | str = SeatContact.ON,
                    noise: Mapping[str, float] | None = None, name: str = "trial") -> "Trial":
        """A trial from numpy arrays.

        Parameters
        ----------
        time : (n,) kinematic sample times (s), strictly increasing; time zero
            is the start of the force recording.
        body : the segments (:class:`seatforce.Body`) or a :class:`Subject`.
        chair : the chair (:class:`seatforce.Chair`; lengths in m, angles in rad).
        angles : (n, 3) theta1..3 (rad; a column all NaN is not measured) or
            {"theta2": (n,), ...}; NaN = missing sample.
        markers : {"knee": (n, 2), "hip": ..., "shoulder": ...} chair-frame
            positions (m) instead of angles.
        forces : {quantity: (t (m,), values (m,))}, e.g. {"F_aN": (tf, F)}
            (N or N m, on the same clock; NaN = lost sample).
        seat_contact : "on", "off" or "auto" (trial.toml's [seat_contact] mode).
        noise : trial.toml's [noise] keys, e.g. {"angle_sd_deg": 0.5, "force_sd_N": 5.0}.
        name : the trial's name in reports.

        Raises
        ------
        seatforce.TrialError
            one line naming the argument, the row or key and the problem.

        Examples
        --------
        From numpy arrays to forces with 95 % bands (3 s of a measured thigh
        angle at 60 Hz and the footrest force at 1 kHz):

        >>> import numpy as np, seatforce
        >>> t, tf = np.arange(180) / 60, np.arange(3000) / 1000
        >>> chair = seatforce.Chair(D1=0.34, D2=0.03, L_alpha=0.46, L_beta=0.40, L_gamma=0.44, seat_back=np.radians(85),
        ...                         footrest=np.radians(20), mu_B=0.3, mu_C=0.3, mu_sd=0.1)
        >>> trial = seatforce.Trial.from_arrays(t, angles={"theta2": np.radians(2 + 1.5 * np.sin(np.pi * t))},
        ...     forces={"F_aN": (tf, 210 + 20 * np.sin(np.pi * tf))}, body=seatforce.Subject(70, 1.75, "male"), chair=chair)
        >>> seatforce.identify(trial).to_dataframe()[["time", "F_BN", "F_BN_lo", "F_BN_hi"]].shape
        (180, 4)
        """
        cfg = parse_config(_raw_config(body, chair, seat_contact, noise, name), "Trial.from_arrays")
        t = np.asarray(time, float)
        if t.ndim != 1 or t.size == 0:
            raise _error("time", f"must be a non-empty 1-D array of times (s), got shape {t.shape}")
        check_time(t, "Trial.from_arrays: time", first=0, unit="sample")
        return cls(cfg, _measurements(t, angles, markers, tuple(_force_samples(forces or {})), cfg.chair))

    @classmethod
    def from_dataframes(cls, kinematics: "pd.DataFrame", forces: "pd.DataFrame | None" = None, *,
                        body: Body | Subject, chair: Chair, seat_contact: SeatContact | str = SeatContact.ON,
                        noise: Mapping[str, float] | None = None, name: str = "trial") -> "Trial":
        """A trial from pandas frames with the CSV files' columns.

        kinematics : a ``time`` column (or the index) and theta1..3, or
        knee_x, knee_y, hip_x, ... (angles.csv or markers.csv); forces : a
        ``time`` column (or the index) and any of F_aN, F_aT, F_CN, F_BN, ...
        (footrest.csv, seatback.csv, seat.csv side by side; NaN = no sample).
        Other arguments as :meth:`from_arrays`.
        """
        kin = _with_time(kinematics, "kinematics")
        t = kin.pop("time")
        force_map = {}
        if forces is not None:
            f = _with_time(forces, "forces")
            tf = f.pop("time")
            force_map = {q: (tf, v) for q, v in f.items()}
        if any(c in kin for c in ANGLE_COLUMNS):
            return cls.from_arrays(t, angles=kin, forces=force_map, body=body, chair=chair,
                                   seat_contact=seat_contact, noise=noise, name=name)
        pts = {nm: np.stack([kin[f"{nm}_x"], kin[f"{nm}_y"]], 1) for nm in BODY_MARKERS
               if f"{nm}_x" in kin and f"{nm}_y" in kin}
        return cls.from_arrays(t, markers=pts, forces=force_map, body=body, chair=chair,
                               seat_contact=seat_contact, noise=noise, name=name)


def load_trial(path: str | Path, *, progress: bool = False) -> Trial:
    """Read and validate a trial folder (FORMATS.md): trial.toml and its data
    files (angles.csv, markers.csv, footrest.csv, ..., a video and a CAN log,
    or a C3D / TRC+MOT lab recording named in [data]).  A video is tracked
    and a CAN log decoded here (``progress``: a bar on stderr while tracking).

    Raises
    ------
    seatforce.TrialError
        one line naming the file, the row or key and the problem.
    """
    import time
    t0 = time.perf_counter()
    trial = Trial.from_folder(read_folder(path), progress=progress)
    return replace(trial, read_s=time.perf_counter() - t0)


def _error(where: str, problem: str) -> Exception:
    from .errors import TrialError
    return TrialError(f"Trial.from_arrays: {where}", problem)


def _raw_config(body: Body | Subject, chair: Chair, seat_contact: SeatContact | str,
                noise: Mapping[str, float] | None, name: str) -> dict[str, Any]:
    """trial.toml's table for these objects, so that trial.toml's parser validates them."""
    raw: dict[str, Any] = {"format": "seatforce-trial/1", "name": str(name),
                           "seat_contact": {"mode": getattr(seat_contact, "value", seat_contact)}}
    if isinstance(body, Subject):
        raw["subject"] = {"mass_kg": body.mass_kg, "height_m": body.height_m, "sex": body.sex}
    elif isinstance(body, Body):
        raw["segments"] = {nm: {"mass_kg": s.mass_kg, "length_m": s.length_m, "com_m": s.com_m,
                                "inertia_kgm2": s.inertia_kgm2}
                           for nm, s in zip(("shank", "thigh", "torso"), body.segments)}
    else:
        raise _error("body", f"must be a seatforce.Body or a seatforce.Subject, not {type(body).__name__}")
    if not isinstance(chair, Chair):
        raise _error("chair", f"must be a seatforce.Chair, not {type(chair).__name__}")
    raw["chair"] = {"D1_m": chair.D1, "D2_m": chair.D2, "L_alpha_m": chair.L_alpha, "L_beta_m": chair.L_beta,
                    "L_gamma_m": chair.L_gamma, "seat_back_deg": math.degrees(chair.seat_back),
                    "footrest_deg": math.degrees(chair.footrest), "mu_B": chair.mu_B, "mu_C": chair.mu_C,
                    "mu_sd": chair.mu_sd}
    if noise:
        raw["noise"] = dict(noise)
    return raw


def _measurements(t: NDArray[np.float64], angles: ArrayLike | Mapping[str, ArrayLike] | None,
                  markers: Mapping[str, ArrayLike] | None, samples: tuple[ForceSamples, ...],
                  chair: Chair) -> Measurements:
    """The kinematics (angles or markers) checked as the CSV readers check them, with the forces."""
    if (angles is None) == (markers is None):
        raise _error("angles / markers", "give the kinematics as angles or as markers (one of them)")
    if angles is not None:
        cols = _angle_columns(angles, t.size)
        check_angles(Table("angles", {"time": t, **cols}))
        return from_angles(t, cols, samples)
    pts = _marker_columns(markers or {}, t.size)
    check_markers(Table("markers", {"time": t, **{f"{nm}_{a}": v[:, k] for nm, v in pts.items()
                                                   for k, a in enumerate("xy")}}))
    return from_markers(t, pts, chair, samples)


def _column(v: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    a = np.asarray(v, float)
    if a.shape != (n,):
        raise _error(what, f"must have one value per time ({n}), got shape {a.shape}")
    return a


def _angle_columns(angles: ArrayLike | Mapping[str, ArrayLike], n: int) -> dict[str, NDArray[np.float64]]:
    if isinstance(angles, Mapping):
        unknown = [k for k in angles if k not in ANGLE_COLUMNS]
        if unknown:
            raise _error("angles", f"unknown angle {unknown[0]!r} (theta1, theta2, theta3)")
        return {c: _column(angles[c], n, f"angles[{c!r}]") for c in ANGLE_COLUMNS if c in angles}
    a = np.asarray(angles, float)
    if a.shape != (n, 3):
        raise _error("angles", f"must be (n, 3) theta1..3 with n = {n}, got shape {a.shape}")
    return {c: a[:, k].copy() for k, c in enumerate(ANGLE_COLUMNS) if np.isfinite(a[:, k]).any()}


def _marker_columns(markers: Mapping[str, ArrayLike], n: int) -> dict[str, NDArray[np.float64]]:
    out = {}
    for nm in BODY_MARKERS:
        if nm not in markers:
            raise _error("markers", f"missing {nm!r} (knee, hip and shoulder are needed)")
        a = np.asarray(markers[nm], float)
        if a.shape != (n, 2):
            raise _error(f"markers[{nm!r}]", f"must be (n, 2) chair-frame x, y with n = {n}, got shape {a.shape}")
        out[nm] = a
    return out


def _force_samples(forces: Mapping[str, tuple[ArrayLike, ArrayLike]]) -> Iterator[ForceSamples]:
    from .quantities import QUANTITIES
    from .readers.csv import check_newtons
    for q, pair in forces.items():
        if q not in QUANTITIES:
            raise _error("forces", f"unknown quantity {q!r} (one of {', '.join(QUANTITIES)})")
        try:
            tq, v = pair
        except (TypeError, ValueError):
            raise _error(f"forces[{q!r}]", "must be a pair (times, values)") from None
        tq = np.asarray(tq, float)
        v = _column(v, tq.size, f"forces[{q!r}]")
        check_time(tq, f"Trial.from_arrays: forces[{q!r}]", first=0, unit="sample")
        check_newtons(Table(f"forces[{q!r}]", {"time": tq, q: v}), [q])
        yield ForceSamples(q, tq, v)


def _with_time(df: "pd.DataFrame", what: str) -> dict[str, NDArray[np.float64]]:
    cols = {str(c): np.asarray(df[c], float) for c in df.columns}
    if "time" not in cols:
        if df.index.name != "time":
            raise _error(what, "needs a 'time' column or a time index named 'time'")
        cols["time"] = np.asarray(df.index, float)
    return cols
