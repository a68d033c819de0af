"""Reading seatforce's own result files back (forces.csv for an export)."""
from __future__ import annotations

import numpy as np

def _needed() -> tuple[str, ...]:
    """The columns of forces.csv an OpenSim export needs: the twelve
    quantities (the loads, and to check the file belongs to the trial) and
    the kinematics."""
    from ..quantities import KINEMATICS, QUANTITIES

    return (*QUANTITIES, *KINEMATICS)


def read_forces(path):
    """forces.csv for an export: time, the twelve quantities and the kinematics, every row complete."""
    from .csv import read_table

    from ..errors import TrialError

    needed = _needed()
    tab = read_table(path, allowed=lambda h: True, required=needed)
    for c in needed:
        bad = np.flatnonzero(~np.isfinite(tab.columns[c]))
        if bad.size:
            raise TrialError(f"{path}: row {bad[0] + 2}, column {c}",
                             "empty: OpenSim needs every row's kinematics and loads")
    return tab.columns
