"""Figure of the forces with their bands and the thrusts shaded."""
from __future__ import annotations

import numpy as np

from ..quantities import QUANTITIES
from .rule import ThrustEvent

UNITS = {q: ("N m" if q.startswith("tau") else "N") for q in QUANTITIES}


def plot_thrusts(t, x, lo=None, hi=None, events: tuple[ThrustEvent, ...] = (), *,
                 quantities: tuple[str, ...] = ("F_CN", "tau_h", "F_BN", "F_aN"), title: str | None = None):
    """Draw the chosen quantities against time, their 95 % bands shaded, each
    thrust's span (onset to end) shaded and its peak marked.

    Parameters
    ----------
    t : (n,) s; x, lo, hi : (n, 12) in ``seatforce.QUANTITIES`` order (N, N m,
        signs as forces.csv); lo, hi None: no bands drawn.
    events : the thrusts (:func:`seatforce.events.detect_thrusts`).
    quantities : which quantities, one panel each, sharing the time axis.
    title : figure title.

    Returns
    -------
    matplotlib.figure.Figure (not shown, not saved: ``fig.savefig(path)``).
    """
    from matplotlib.figure import Figure
    unknown = [q for q in quantities if q not in QUANTITIES]
    if unknown:
        raise ValueError(f"unknown quantities {unknown}; of {QUANTITIES}")
    t = np.asarray(t, float)
    fig = Figure(figsize=(9.0, 1.9 * len(quantities) + 0.6), layout="constrained")
    axes = fig.subplots(len(quantities), 1, sharex=True, squeeze=False)[:, 0]
    for ax, q in zip(axes, quantities):
        k = QUANTITIES.index(q)
        if lo is not None and hi is not None:
            ax.fill_between(t, np.asarray(lo)[:, k], np.asarray(hi)[:, k], color="C0", alpha=0.25, lw=0,
                            label="95 % band")
        ax.plot(t, np.asarray(x)[:, k], color="C0", lw=1.2, label=q)
        for j, ev in enumerate(events):
            ax.axvspan(ev.onset_s, ev.end_s, color="C3" if ev.complete else "C1", alpha=0.15, lw=0,
                       label="thrust" if j == 0 else None)
            if q in ("F_BN", "F_CN", "tau_h"):
                v, vlo, vhi = (getattr(ev, f"peak_{q}{s}") for s in ("", "_lo", "_hi"))
                ax.errorbar([ev.peak_s], [v], yerr=[[v - vlo], [vhi - v]], fmt="v", color="C3", ms=5, capsize=3)
        ax.set_ylabel(f"{q} ({UNITS[q]})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small", ncols=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title or f"{len(events)} extensor thrust{'s' if len(events) != 1 else ''}")
    return fig
