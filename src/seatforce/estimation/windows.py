"""Overlapping windows over a long recording: the plan and the stitching.

A trial of n output rows is cut into cores of ``frames`` rows that tile it
exactly; each window solves its core plus ``margin`` rows on either side
(fewer at the trial's ends) and keeps only its core.  The margins let the
smoother and the QP see beyond the core, so that a window's core equals the
whole-trial solve to well within the bands (the smoother's influence decays
over a fraction of a second; the QP couples frames only through its weak
rate prior).  Pure functions of sizes and arrays: no files, no Dask.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    """One window, in output-row indices: the span [start, stop) it solves and
    the core [core_start, core_stop) it keeps."""

    start: int
    stop: int
    core_start: int
    core_stop: int

    @property
    def core(self) -> slice:
        """The core as a slice of the window's own rows."""
        return slice(self.core_start - self.start, self.core_stop - self.start)

    @property
    def size(self) -> int:
        return self.stop - self.start


def plan_windows(n: int, frames: int, margin: int) -> tuple[Window, ...]:
    """Windows over n rows: cores of ``frames`` rows (the last one takes the
    remainder; a remainder shorter than min(margin, frames) joins the
    previous core),
    spans reaching ``margin`` rows beyond each core.

    Raises ValueError for frames < 1, margin < 0 or n < 1.
    """
    if n < 1 or frames < 1 or margin < 0:
        raise ValueError(f"cannot plan windows of {frames} frames with margin {margin} over {n} rows")
    edges = list(range(0, n, frames)) + [n]
    if len(edges) > 2 and edges[-1] - edges[-2] < min(margin, frames):
        del edges[-2]
    return tuple(Window(max(0, a - margin), min(n, b + margin), a, b) for a, b in zip(edges[:-1], edges[1:]))


def stitch(parts):
    """Concatenate the cores of the windows along the first axis: arrays,
    tuples / named tuples of arrays and dicts of arrays alike (None stays
    None)."""
    first = parts[0]
    if first is None:
        return None
    if isinstance(first, np.ndarray):
        return np.concatenate(parts, axis=0)
    if isinstance(first, dict):
        return {k: stitch([p[k] for p in parts]) for k in first}
    if isinstance(first, tuple):
        vals = [stitch([p[i] for p in parts]) for i in range(len(first))]
        return type(first)(*vals) if hasattr(first, "_fields") else tuple(vals)
    raise TypeError(f"cannot stitch {type(first).__name__}")


def take(obj, sl: slice):
    """The rows ``sl`` of an array, a tuple / named tuple or dict of arrays, or
    of a dataclass's array fields (its other fields kept)."""
    import dataclasses
    if obj is None:
        return None
    if isinstance(obj, np.ndarray):
        return obj[sl]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.replace(obj, **{f.name: take(getattr(obj, f.name), sl) for f in dataclasses.fields(obj)
                                           if isinstance(getattr(obj, f.name), np.ndarray)})
    if isinstance(obj, dict):
        return {k: take(v, sl) for k, v in obj.items()}
    if isinstance(obj, tuple):
        vals = [take(v, sl) for v in obj]
        return type(obj)(*vals) if hasattr(obj, "_fields") else tuple(vals)
    raise TypeError(f"cannot take rows of {type(obj).__name__}")


def merge_solver_reports(reports):
    """One SolverReport for the solves of all windows: the worst status (and
    first status), the summed iterations, solver time and objective, the
    loosest tolerance met, and whether any window needed the fallback.
    None when no window had a QP."""
    from .results import SolverReport, SolverStatus
    reps = [r for r in reports if r is not None]
    if not reps:
        return None
    rank = {SolverStatus.SOLVED: 0, SolverStatus.ALMOST_SOLVED: 1}
    worst = max(reps, key=lambda r: rank.get(r.status, 2))
    first = max((r.first_status for r in reps), key=lambda s: rank.get(s, 2))
    return SolverReport(worst.status, sum(r.iterations for r in reps), sum(r.solve_time_s for r in reps),
                        max(r.tolerance for r in reps), any(r.fallback for r in reps), first,
                        float(sum(r.objective for r in reps)))
