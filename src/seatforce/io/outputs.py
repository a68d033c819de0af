"""forces.csv (FORMATS.md, "Outputs")."""
from __future__ import annotations

import numpy as np

from .. import KINEMATICS, QUANTITIES
from .csvfiles import write_table


def forces_columns(ident, *, bands: bool = True) -> dict[str, np.ndarray]:
    """Columns of forces.csv: time, the twelve quantities, their bands
    (empty where the method gives none) and the smoothed kinematics."""
    cols = {"time": ident.time}
    for k, q in enumerate(QUANTITIES):
        cols[q] = ident.x[:, k]
    if bands:
        n = ident.time.size
        for k, q in enumerate(QUANTITIES):
            cols[f"{q}_lo"] = ident.lo[:, k] if ident.lo is not None else np.full(n, np.nan)
            cols[f"{q}_hi"] = ident.hi[:, k] if ident.hi is not None else np.full(n, np.nan)
    st = ident.state
    for k, name in enumerate(KINEMATICS):
        arr = (st.theta, st.dtheta, st.ddtheta)[k // 3]
        cols[name] = arr[:, k % 3]
    return cols


def write_forces(path, ident, *, bands: bool = True) -> None:
    write_table(path, forces_columns(ident, bands=bands))
