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


def write_report(path, report) -> None:
    """The run's facts as one JSON object (docs/report.md), written atomically."""
    import json
    from ..report import as_json_dict
    from .csvfiles import write_atomic
    write_atomic(path, [json.dumps(as_json_dict(report), indent=2, allow_nan=False) + "\n"])


def write_diagnostics(path, ident) -> None:
    """Per frame: seat contact (1/0), slip state of B and C (+1 sliding forwards
    along t, -1 backwards, 0 sticking, empty when off) and the active bounds (1/0)."""
    from ..estimation.results import BOUND_NAMES
    d = ident.estimate.contacts
    code = {"slide+": 1.0, "slide-": -1.0, "stick": 0.0, "off": np.nan}
    cols = {"time": ident.time, "seat_contact": ident.seat_on.astype(float),
            "slip_B": np.array([code[v] for v in d.slip_B]),
            "slip_C": np.array([code[v] for v in d.slip_C])}
    names = ("active_F_aN_min", "active_F_BN_min", "active_F_CN_min", "active_F_BT_max", "active_F_BT_min",
             "active_F_CT_max", "active_F_CT_min")
    assert len(names) == len(BOUND_NAMES)
    for j, nm in enumerate(names):
        cols[nm] = d.active[:, j].astype(float)
    write_table(path, cols)
