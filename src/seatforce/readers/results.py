"""Reading seatforce's own result files back (forces.csv for an export)."""
from __future__ import annotations

import numpy as np

NEEDED = ("theta1", "theta2", "theta3", "F_aN", "F_aT", "F_BN", "F_BT", "F_CN", "F_CT")
"""The columns of forces.csv an OpenSim export needs."""


def read_forces(path):
    """forces.csv for an export: time, theta1..3 and the contact forces, every row complete."""
    from .csv import read_table

    from ..errors import TrialError

    tab = read_table(path, allowed=lambda h: True, required=NEEDED)
    for c in NEEDED:
        bad = np.flatnonzero(~np.isfinite(tab.columns[c]))
        if bad.size:
            raise TrialError(f"{path}: row {bad[0] + 2}, column {c}",
                             "empty: OpenSim needs every row's kinematics and loads")
    return tab.columns
