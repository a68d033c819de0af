"""The result of identifying a trial: the twelve quantities with their bands,
the kinematics they came from, and the run's facts, labelled.

``Identification.to_dataframe()`` has exactly forces.csv's columns and numbers
(FORMATS.md, "Outputs"): ``time``, the twelve quantities, their ``_lo/_hi``
bands, and the smoothed kinematics.  ``forces``, ``bands`` and ``kinematics``
are the same numbers as frames indexed by time, with their units in
``DataFrame.attrs["units"]``.  pandas is imported only when a frame is asked for.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .estimation.problem import MeasuredForces
from .estimation.results import ForceEstimate
from .kinematics.kalman import KinematicEstimate
from .model.chain import ChainState
from .model.dynamics import IDX
from .options import Method, Smoother
from .quantities import KINEMATICS, QUANTITIES
from .report import IdentifyReport

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

UNITS = {**{q: ("N m" if q.startswith("tau") else "N") for q in QUANTITIES},
         **{k: ("rad/s^2" if k.startswith("dd") else "rad/s" if k.startswith("d") else "rad") for k in KINEMATICS},
         "time": "s"}
"""The unit of every column of forces.csv."""


def forces_table(t: NDArray[np.float64], x: NDArray[np.float64] | None, lo: NDArray[np.float64] | None,
                 hi: NDArray[np.float64] | None, state: ChainState | None, *,
                 bands: bool = True) -> dict[str, NDArray[np.float64]]:
    """Columns of forces.csv: time, the twelve quantities, their bands (empty
    where the method gives none) and the smoothed kinematics (a ChainState,
    or None: empty)."""
    t = np.asarray(t, float)
    n = t.size
    cols = {"time": t}
    for k, q in enumerate(QUANTITIES):
        cols[q] = x[:, k] if x is not None else np.full(n, np.nan)
    if bands:
        for k, q in enumerate(QUANTITIES):
            cols[f"{q}_lo"] = lo[:, k] if lo is not None else np.full(n, np.nan)
            cols[f"{q}_hi"] = hi[:, k] if hi is not None else np.full(n, np.nan)
    for k, name in enumerate(KINEMATICS):
        cols[name] = (state.theta, state.dtheta, state.ddtheta)[k // 3][:, k % 3] if state is not None \
            else np.full(n, np.nan)
    return cols


@dataclass(frozen=True)
class Identification:
    """The identified forces of a trial.

    time : (n,) output rows (s); x : (n, 12) the twelve quantities
    (seatforce.QUANTITIES order, N and N m); lo, hi : (n, 12) central 95 %
    bands, or None; state : the smoothed kinematics (ChainState); measured :
    the measured forces per frame (frame means); seat_on : (n,) bool;
    method, smoother : what was used; estimate : the force estimate (solver,
    contacts, friction, band contributions); report : the run's facts
    (:class:`seatforce.report.IdentifyReport`); smoothed : the Kalman
    smoother's estimate over every kinematic sample (None for the per-angle
    smoothers and for a windowed run); weight_N : the body's weight (N) the
    thrust rule scales with.
    """

    time: NDArray[np.float64]
    x: NDArray[np.float64]
    lo: NDArray[np.float64] | None
    hi: NDArray[np.float64] | None
    state: ChainState
    measured: MeasuredForces
    seat_on: NDArray[np.bool_]
    method: Method
    smoother: Smoother
    estimate: ForceEstimate
    report: IdentifyReport
    smoothed: KinematicEstimate | None = None
    weight_N: float = float("nan")

    def events(self, options: Any = None) -> tuple[Any, ...]:
        """The extensor thrusts of the identification (:mod:`seatforce.events`:
        onset, peak and end; peak F_BN, F_CN and tau_h with their bands),
        by the documented rule (``docs/events.md``; ``options``: a ThrustOptions)."""
        from .events import ThrustOptions, detect_thrusts
        return detect_thrusts(self.time, self.x, self.lo, self.hi, weight_N=self.weight_N,
                              options=options or ThrustOptions())

    @property
    def F_aN_measured(self) -> NDArray[np.float64]:
        """(n,) frame means of the measured footrest force (NaN where none)."""
        return self.measured.column("F_aN")

    def columns(self, *, bands: bool = True) -> dict[str, NDArray[np.float64]]:
        """forces.csv's columns as arrays (``bands``: with the ``_lo/_hi`` columns)."""
        return forces_table(self.time, self.x, self.lo, self.hi, self.state, bands=bands)

    def to_dataframe(self, *, bands: bool = True) -> "pd.DataFrame":
        """forces.csv as a pandas DataFrame: the same columns in the same order
        (``time`` first) and the same numbers; units in ``attrs["units"]``."""
        import pandas as pd
        cols = self.columns(bands=bands)
        df = pd.DataFrame(cols)
        df.attrs["units"] = {c: UNITS[c.rsplit("_", 1)[0] if c.endswith(("_lo", "_hi")) else c] for c in cols}
        return df

    def _frame(self, data: dict[str, Any]) -> "pd.DataFrame":
        import pandas as pd
        df = pd.DataFrame(data, index=pd.Index(self.time, name="time"))
        df.attrs["units"] = {c: UNITS[c.rsplit("_", 1)[0] if c.endswith(("_lo", "_hi")) else c] for c in data}
        return df

    @property
    def forces(self) -> "pd.DataFrame":
        """The twelve quantities (N, N m), indexed by time (s)."""
        return self._frame({q: self.x[:, k] for k, q in enumerate(QUANTITIES)})

    @property
    def bands(self) -> "pd.DataFrame":
        """The central 95 % bands, ``<q>_lo`` and ``<q>_hi`` per quantity, indexed by time (NaN: none)."""
        n = self.time.size
        lo = self.lo if self.lo is not None else np.full((n, 12), np.nan)
        hi = self.hi if self.hi is not None else np.full((n, 12), np.nan)
        data = {}
        for k, q in enumerate(QUANTITIES):
            data[f"{q}_lo"], data[f"{q}_hi"] = lo[:, k], hi[:, k]
        return self._frame(data)

    @property
    def kinematics(self) -> "pd.DataFrame":
        """The smoothed kinematics the forces were computed from: theta1..3
        (rad), their rates (rad/s) and accelerations (rad/s^2), indexed by time."""
        cols = self.columns(bands=False)
        return self._frame({k: cols[k] for k in KINEMATICS})

    def quantity(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64] | None,
                                           NDArray[np.float64] | None]:
        """One quantity by name: (value, lo, hi) (n,) each (lo, hi None without bands)."""
        k = IDX[name]
        return (self.x[:, k], None if self.lo is None else self.lo[:, k], None if self.hi is None else self.hi[:, k])

    def plot(self, path: str | None = None, *, truth: dict[str, Any] | None = None) -> "Figure":
        """The forces with their bands and the angles (matplotlib Figure); saved to
        ``path`` (.png, .pdf, .svg) when given."""
        from .plot import forces_figure, save_figure
        fig = forces_figure(self, truth=truth)
        if path is not None:
            save_figure(fig, path)
        return fig
