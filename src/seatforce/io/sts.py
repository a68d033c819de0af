"""Sit-to-stand trials (FORMATS.md, "Sit-to-stand trials")."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.sts import StsBody
from .config import PLAUSIBLE, _Reader, _segment, read_toml
from .csvfiles import Table, check_radians, read_table
from .errors import TrialError

FORMAT = "seatforce-sts/1"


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


def load_sts_trial(directory) -> StsTrial:
    d = Path(directory)
    if not d.is_dir():
        raise TrialError(d, "no such trial directory")
    path = d / "trial.toml"
    raw = read_toml(path)
    where = str(path)
    r = _Reader(where)
    known = {"format", "name", "segments", "support", "sts", "noise", "data", "subject"}
    for k in raw:
        if k not in known:
            r.warnings.append(f"{where}: unknown key or section {k!r} ignored")
    if raw.get("format") != FORMAT:
        if "format" not in raw:
            raise TrialError(where, f'missing key format (expected "{FORMAT}")')
        r.fail("format", f'expected "{FORMAT}", got {raw["format"]!r}')
    seg = r.table(raw, "segments", required=True)
    for nm in ("shank", "thigh", "hat"):
        if nm not in seg:
            raise TrialError(where, f"missing key {nm} in [segments]")
    body = StsBody(*(_segment(r, seg[nm], nm) for nm in ("shank", "thigh", "hat")))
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
    aname = data.get("angles", "angles.csv")
    if not isinstance(aname, str) or not aname:
        r.fail("[data] angles", f"must be a file name, got {aname!r}")
    cols = ("phi1", "phi2", "phi3")
    angles = read_table(d / aname, allowed=lambda h: h in cols, required=cols, what="phi1, phi2, phi3")
    check_radians(angles, cols)
    if len(angles) < 8:
        raise TrialError(d / aname, f"only {len(angles)} rows; a sit-to-stand needs more")
    return StsTrial(str(d), where, str(raw.get("name", d.name)), body, support, tuple(float(x) for x in rv),
                    None if asd is None else math.radians(asd), angles, tuple(r.warnings))
