"""forces.csv (FORMATS.md, "Outputs")."""
from __future__ import annotations

import numpy as np

from ..identification import forces_table

from .csv import format_rows, write_table


def forces_columns(ident, *, bands: bool = True) -> dict[str, np.ndarray]:
    """Columns of forces.csv of an identification (:func:`seatforce.identification.forces_table`)."""
    return ident.columns(bands=bands)


def write_forces(path, ident, *, bands: bool = True) -> None:
    write_table(path, forces_columns(ident, bands=bands))


class ForcesRowWriter:
    """forces.csv written row by row as rows are estimated (``live``): the
    columns of :func:`forces_table` plus ``extra`` ones (live: ``latency_s``),
    the numbers of :func:`seatforce.writers.csv.format_rows`, each batch of
    rows flushed to the file at once so a killed session keeps every row
    written before."""

    def __init__(self, path, *, bands: bool = True, extra: tuple[str, ...] = ("latency_s",)):
        self.bands = bands
        self.extra = tuple(extra)
        empty = forces_table(np.empty(0), None, None, None, None, bands=bands)
        self.columns = [*empty, *self.extra]
        self._fh = open(path, "w", buffering=1, newline="")
        self._fh.write(",".join(self.columns) + "\n")
        self._fh.flush()
        self.rows = 0

    def write(self, t, x, lo, hi, state, **extra) -> list[str]:
        """Write rows (see :func:`forces_table`); extra : {name: (n,)}.  Returns the lines written."""
        cols = forces_table(t, x, lo, hi, state, bands=self.bands)
        for k in self.extra:
            cols[k] = np.broadcast_to(np.asarray(extra[k], float), np.shape(t))
        lines = format_rows(cols)
        self._fh.write("".join(lines))
        self._fh.flush()
        self.rows += len(lines)
        return lines

    def close(self) -> None:
        self._fh.close()


def write_report(path, report) -> None:
    """The run's facts as one JSON object (docs/report.md), written atomically."""
    import json
    from ..report import as_json_dict
    from .csv import write_atomic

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
