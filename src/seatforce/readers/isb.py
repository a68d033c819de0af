"""The ISB inverse-dynamics test data (van den Bogert; via BMClab/BMC,
CC-BY-4.0): a simulated running stance with its true joint moments
(``shared/data/isb-running/``)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TrialError


RATE_HZ = 10000.0
# segment parameters of the data set's README: thigh, shank, foot
MASS = {"thigh": 6.85, "shank": 2.86, "foot": 1.00}
INERTIA = {"thigh": 0.145361267, "shank": 0.042996389, "foot": 0.0200}
COM_FROM_PROXIMAL = {"thigh": 0.4324, "shank": 0.4335}


@dataclass(frozen=True)
class IsbRunning:
    t: np.ndarray                # (n,) s
    markers: dict                # hip, knee, ankle, toe -> (n, 2) m
    grf: np.ndarray              # (n, 2) N
    cop_x: np.ndarray            # (n,) m, applied at y = 0
    moments: np.ndarray          # (n, 3) true hip, knee, ankle moments (the data set's signs)


def load_isb_running(directory) -> IsbRunning:
    d = Path(directory)
    arrays = {}
    for name, cols in (("all.kin", 8), ("all.frc", 3), ("all.mom", 3)):
        p = d / name
        if not p.is_file():
            raise TrialError(p, "no such file")
        a = np.loadtxt(p)
        if a.ndim != 2 or a.shape[1] != cols:
            raise TrialError(p, f"expected {cols} columns, found {a.shape}")
        arrays[name] = a
    k = arrays["all.kin"]
    n = k.shape[0]
    mk = {nm: k[:, 2 * i:2 * i + 2] for i, nm in enumerate(("hip", "knee", "ankle", "toe"))}
    return IsbRunning(np.arange(n) / RATE_HZ, mk, arrays["all.frc"][:, :2], arrays["all.frc"][:, 2], arrays["all.mom"])
