"""Long recordings: ``identify`` in overlapping windows, in bounded memory.

A trial is cut into windows (:func:`seatforce.estimation.windows.plan_windows`:
cores of ``frames`` rows plus ``margin`` rows on either side); each window is
identified on its own (smoother, QP, bands) and keeps only its core, so the
memory of one window does not grow with the recording; only the output, one
row per frame, does.  What must be the same for the whole recording is
decided once, before the windows:

- the force noise levels, from every force sample of the trial;
- the seat contact: from trial.toml, or ("auto", Kalman smoother) from each
  window's unconstrained smoothing of its own span (a first pass of windows);
  the chain is closed only if no window shows a lift-off, as for one solve;
- the Kalman smoother's noise levels (process density, and the measurement
  sd unless trial.toml fixes it): tuned by maximum likelihood on the first
  window only, then fixed for every window (tuning per window would let the
  smoothing change from window to window and show at the seams).

Windows run one after another in this process by default, or side by side
on a Dask cluster: a local one of ``workers`` processes (the one ``batch``
uses) or an existing scheduler.  In-process is the default because on the
2-core machine this was measured on, two windows at once are slower than one
after another (the sparse factorisations are memory-bound: two 6000-frame QP
solves at once took 2.3 s each, one alone 0.9 s).  The result is one
:class:`seatforce.pipeline.Identification` and one IdentifyReport for the
whole run: counts summed over the cores, the worst solver status, the band
shares of the whole.
"""
from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

from ._version import __version__

from .estimation.problem import ForceProblem, ForceSamples, MeasuredForces
from .estimation.results import ContactDiagnostics
from .estimation.windows import Window, merge_solver_reports, plan_windows, stitch, take
from .pipeline import (FixedChoices, Identification, Measurements, decide_contact, identify_measured, run_summary,
                       smooth_kinematics, _kinematics_report)
from .report import ForceDataReport

AUTO_WINDOW_FRAMES = 20_000
"""``identify`` without window options windows a trial (in-process) above this many frames."""

DEFAULT_WINDOW_FRAMES = 5000
DEFAULT_MARGIN_FRAMES = 300


@dataclass(frozen=True)
class WindowOptions:
    """How to cut and where to solve a long trial.

    frames : rows per window's core; None: automatic (windows of
    DEFAULT_WINDOW_FRAMES above AUTO_WINDOW_FRAMES rows, else one solve);
    0: never window.  margin : rows solved on either side of a core and
    discarded.  scheduler : tcp://host:port of a running Dask scheduler;
    workers : local Dask worker processes (None or 1: in this process, one
    window after another, as for fewer than 3 windows); progress : a tqdm
    bar on stderr;
    kin_noise : (process density (d,), measurement sd) of the Kalman smoother
    for every window instead of tuning them once on the whole recording.
    """

    frames: int | None = None
    margin: int = DEFAULT_MARGIN_FRAMES
    scheduler: str | None = None
    workers: int | None = None
    progress: bool = False
    kin_noise: tuple | None = None


def use_windows(windows: WindowOptions | None, n_rows: int) -> WindowOptions | None:
    """The window options (frames resolved) for a trial of n_rows output rows,
    or None for one whole-trial solve.  Without options (the API's default)
    a long trial is windowed in this process."""
    if windows is None:
        windows = WindowOptions()
    frames = windows.frames
    if frames is None:
        return replace(windows, frames=DEFAULT_WINDOW_FRAMES) if n_rows > AUTO_WINDOW_FRAMES else None
    if frames <= 0 or n_rows <= frames:
        return None
    return windows


@dataclass(frozen=True)
class WindowPart:
    """What one window hands back: its core's Identification (kinematics
    dropped) and the core's kinematic counts (missing, rejected samples)."""

    ident: Identification
    missing: int
    rejected: int


def _span(meas: Measurements, rows, w: Window, n_rows: int):
    """The window's measurements (kinematic samples s0..s1, the force samples
    about them) and its output rows as indices into them."""
    s0 = 0 if w.start == 0 else int(rows[w.start])
    s1 = meas.t.size if w.stop == n_rows else int(rows[w.stop - 1]) + 1
    t = meas.t[s0:s1]
    step = float(np.median(np.diff(meas.t))) if meas.t.size > 1 else 1.0
    lo, hi = t[0] - 2 * step, t[-1] + 2 * step
    forces = []
    for f in meas.forces:
        keep = (f.t >= lo) & (f.t <= hi)
        forces.append(ForceSamples(f.name, f.t[keep], f.values[keep]))
    markers = None if meas.markers is None else {k: v[s0:s1] for k, v in meas.markers.items()}
    sub = replace(meas, t=t, angles=meas.angles[s0:s1], forces=tuple(forces), markers=markers, plate=None,
                  video_frames_missing=None)
    return sub, np.asarray(rows[w.start:w.stop]) - s0


def _decide_window(trial, meas_w, rows_w, core: slice, smoother: str):
    """First pass (seat contact auto): this window's own contact decision over its core."""
    closed, seat_on, _ = decide_contact(trial, meas_w, rows_w, smoother=smoother)
    return closed, np.asarray(seat_on, bool)[core]


def _core_of(ident: Identification, core: slice) -> Identification:
    e = ident.estimate
    contacts = None if e.contacts is None else ContactDiagnostics(e.contacts.slip_B[core], e.contacts.slip_C[core],
                                                                  e.contacts.active[core])
    est = replace(e, t=e.t[core], x=e.x[core], lo=take(e.lo, core), hi=take(e.hi, core), sd=take(e.sd, core),
                  contacts=contacts, contributions=take(e.contributions, core))
    m = ident.measured
    return replace(ident, time=ident.time[core], x=ident.x[core], lo=take(ident.lo, core), hi=take(ident.hi, core),
                   state=take(ident.state, core), measured=MeasuredForces(m.y[core], m.var[core], m.count[core]),
                   seat_on=ident.seat_on[core], estimate=est, kinematics=None)


def _solve_window(trial, meas_w, rows_w, core: slice, kw: dict, fixed: FixedChoices) -> WindowPart:
    """One window: identify its span with the recording's fixed choices, keep the core."""
    ident = identify_measured(trial, meas_w, rows_w, fixed=fixed, **kw)
    rc = rows_w[core]
    est = ident.kinematics
    if est is not None:
        missing, rejected = int(est.missing[rc].any(1).sum()), int(est.rejected[rc].sum())
    else:
        missing, rejected = int(np.isnan(meas_w.angles[rc][:, list(meas_w.available)]).sum()), 0
    return WindowPart(_core_of(ident, core), missing, rejected)


class _InProcess:
    """Runs the tasks one after another here (memory of one window at a time)."""

    name = "in-process"

    def map(self, fn, args_list, bar):
        out = []
        for args in args_list:
            out.append(fn(*args))
            bar.update(1)
        return out


class _OnDask:
    name = "dask"

    def __init__(self, client):
        self.client = client

    def map(self, fn, args_list, bar):
        from dask.distributed import as_completed
        futs = [self.client.submit(fn, *args, pure=False) for args in args_list]
        index = {f.key: i for i, f in enumerate(futs)}
        out = [None] * len(futs)
        for fut in as_completed(futs):
            out[index[fut.key]] = fut.result()      # a window's error stops the run, with its own message
            bar.update(1)
            fut.release()
        return out


@contextlib.contextmanager
def _executor(opts: WindowOptions, n_windows: int):
    if opts.scheduler is None and (opts.workers is None or opts.workers <= 1 or n_windows < 3):
        yield _InProcess()
        return
    from .cluster import dask_client
    with dask_client(opts.scheduler, workers=opts.workers) as client:
        yield _OnDask(client)


def _bar(total: int, desc: str, on: bool):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="window", disable=not on, file=sys.stderr, leave=False)


def identify_windowed(trial, meas: Measurements, rows, *, method: str, smoother: str, bands: bool,
                      use_all_angles: bool, options, windows: WindowOptions, t_start: float) -> Identification:
    """:func:`seatforce.pipeline.identify` of a long trial in overlapping windows
    (module docstring); same arguments, same result type."""
    clock = time.perf_counter
    t_read = clock() - t_start
    cfg = trial.config
    n = rows.size
    plan = plan_windows(n, windows.frames, windows.margin)
    light = replace(trial, angles=None, markers=None, footrest=None, video=None, forceplate_log=None)
    spans = [_span(meas, rows, w, n) for w in plan]
    problem = ForceProblem.from_config(cfg, bands=bands and method == "qp", options=options).with_noise_from(meas.forces)
    kw = dict(method=method, smoother=smoother, bands=bands, use_all_angles=use_all_angles, options=options)
    timings = {"read": t_read}
    t0 = clock()
    per_window_contact = (cfg.seat_contact == "auto" and smoother == "kalman"
                          and meas.available[0] and meas.available[1])
    with _executor(windows, len(plan)) as ex:
        if per_window_contact:
            with _bar(len(plan), "seat contact", windows.progress) as bar:
                dec = ex.map(_decide_window, [(light, m, r, w.core, smoother) for (m, r), w in zip(spans, plan)], bar)
            seat = np.concatenate([d[1] for d in dec])
            closed = all(d[0] for d in dec)
            lifted = ~seat
            if closed:
                seat_note = "seat contact auto: the thigh never clears the seat edge -> on"
            elif lifted.all():
                seat_note = "seat contact auto: the thigh clears the seat edge throughout -> off"
            else:
                seat_note = (f"seat contact auto: off in {int(lifted.sum())} of {n} frames "
                             f"(decided window by window)")
        else:
            closed, seat, seat_note = decide_contact(trial, meas, rows, smoother=smoother)
            seat = np.asarray(seat, bool)
        # the smoother's noise: tuned once on the whole recording (one pass of the linear-time
        # smoother, O(n) memory like the output itself), then fixed in every window, so the
        # windows reproduce the whole-trial solve (docs/long-recordings.md)
        kin_noise, kin_first = None, None
        if smoother == "kalman" and windows.kin_noise is not None:
            kin_noise = (np.asarray(windows.kin_noise[0], float), np.asarray(windows.kin_noise[1], float))
        elif smoother == "kalman":
            _, _, _, rep0, est0 = smooth_kinematics(light, meas, rows, smoother="kalman", seat_on=closed,
                                                    use_all_angles=use_all_angles)
            kin_noise = (np.asarray(est0.q_c, float), np.asarray(est0.meas_sd, float))
            kin_first = _kinematics_report(rep0, meas, est0)
            del est0
        t_setup = clock() - t0
        tasks = [(light, m, r, w.core, kw, FixedChoices(problem, kin_noise, closed, seat[w.start:w.stop], seat_note))
                 for (m, r), w in zip(spans, plan)]
        del spans
        t1 = clock()
        with _bar(len(plan), "windows", windows.progress) as bar:
            parts = ex.map(_solve_window, tasks, bar)
        executor = ex.name
    timings["setup"] = t_setup
    timings["windows"] = clock() - t1
    del tasks
    ident = _stitch(parts, meas, rows, seat_note=seat_note, kin_first=kin_first, problem=problem,
                    plan=plan, windows=windows, executor=executor, timings=timings, t_start=t_start)
    return ident


def _stitch(parts, meas, rows, *, seat_note, kin_first, problem, plan, windows, executor, timings, t_start):
    """One Identification and IdentifyReport from the windows' cores."""
    ids = [p.ident for p in parts]
    first = ids[0]
    es = [i.estimate for i in ids]
    contacts = None
    if es[0].contacts is not None:
        contacts = ContactDiagnostics(*(np.concatenate([getattr(e.contacts, f) for e in es])
                                        for f in ("slip_B", "slip_C", "active")))
    solver = merge_solver_reports([e.solver for e in es])
    estimate = replace(es[0], t=stitch([e.t for e in es]), x=stitch([e.x for e in es]),
                       lo=stitch([e.lo for e in es]), hi=stitch([e.hi for e in es]), sd=stitch([e.sd for e in es]),
                       solver=solver, contacts=contacts, contributions=stitch([e.contributions for e in es]))
    measured = MeasuredForces(*(np.concatenate([getattr(i.measured, f) for i in ids]) for f in ("y", "var", "count")))
    seat_on = np.concatenate([i.seat_on for i in ids])
    x = estimate.x
    reps = [i.report for i in ids]
    rmse, counts = run_summary(x, seat_on, measured, contacts, has_F_aN=meas.samples_of("F_aN") is not None)
    missing = sum(p.missing for p in parts)
    kin = replace(kin_first if kin_first is not None else reps[0].kinematics,
                  missing=missing, bridged=missing if first.smoother == "kalman" else 0,
                  rejected=sum(p.rejected for p in parts), video_frames_missing=meas.video_frames_missing)
    forces = tuple(ForceDataReport(s.name, int(s.t.size), s.missing, measured.frames_without(s.name),
                                   problem.noise_of(s.name).sd, problem.noise_of(s.name).source)
                   for s in meas.forces)
    frames = windows.frames
    how = f"{len(plan)} windows of {frames} frames (margins {windows.margin}, {executor})"
    solve = (f"QP ({solver.describe()}) in {how}" if solver is not None else f"{reps[0].solve} in {how}")
    warnings = []
    for r in reps:
        warnings += [w for w in r.warnings if w not in warnings]
    for key in ("kinematics", "forces"):
        timings[key] = float(sum((r.timings_s or {}).get(key, 0.0) for r in reps))
    timings["total"] = time.perf_counter() - t_start
    report = replace(reps[0], frames=int(rows.size), kinematics=kin, forces=forces, seat=seat_note, solve=solve,
                     solver=solver, contacts=counts,
                     band_share=estimate.band_share() if estimate.lo is not None else None,
                     unsolved_frames=int(np.isnan(x).any(1).sum()), F_aN_rmse_vs_measured=rmse,
                     warnings=tuple(warnings), timings_s=timings, version=__version__,
                     windows={"count": len(plan), "frames": frames, "margin": windows.margin, "executor": executor})
    lo, hi = (estimate.lo, estimate.hi) if first.lo is not None else (None, None)
    return replace(first, time=stitch([i.time for i in ids]), x=x, lo=lo, hi=hi, state=stitch([i.state for i in ids]),
                   measured=measured, seat_on=seat_on, estimate=estimate, report=report, kinematics=None)
