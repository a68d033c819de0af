"""Identify a recorded trial: the driver of the estimator for whole trials
and for long recordings cut into overlapping windows.

Both are one procedure (:func:`identify`): the recording's motion is
smoothed once (the smoother's noise tuned once on the whole of it, in memory
linear in its length like the output), its forces binned once, and the rows
cut into spans: one span for a whole trial, or windows of ``frames`` rows
with ``margin`` rows on either side (:mod:`.estimation.windows`) whose cores
tile it.  The friction coefficients are estimated once for the recording
from the spans' summed profile derivatives, then every span is solved at
them and keeps its core.  The spans run here, one after another, or side by
side on Dask (a local cluster, an existing scheduler, or a client given).
In-process is the default because on the 2-core machine this was measured
on, two windows at once are slower than one after another (the sparse
factorisations are memory-bound).
"""
from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

from ._version import __version__
from .errors import TrialError
from .estimation import friction as fr
from .estimation.estimator import (Estimator, ProfileQuery, RecordingMotion, SpanResult, span_forces,
                                   span_profile)
from .estimation.constrained import EstimationOptions
from .estimation.problem import MeasuredForces
from .estimation.results import ContactDiagnostics, FrictionEstimate
from .estimation.windows import merge_solver_reports, plan_windows, stitch
from .identification import Identification
from .model.dynamics import IDX
from .options import AUTO_WINDOW_FRAMES, DEFAULT_WINDOW_FRAMES, Kalman, Method, Smoother, Windows, method_of, smoother_of
from .readers.measurements import Measurements
from .report import ForceDataReport, IdentifyReport


def identify(trial, *, method: Method | str = Method.QP, smoother: Smoother | str = Kalman(), bands: bool = True,
             window: Windows | None = None, client=None, options: EstimationOptions | None = None,
             use_all_angles: bool = True, kin_noise=None) -> Identification:
    """Identify the forces of a trial (:class:`seatforce.Trial`).

    method : ``Method.QP`` (constrained estimate with bands) or ``Method.EXACT``
        (the paper's G1/G2); smoother : ``Kalman()``, ``Poly4()`` (the paper's),
        ``Butterworth(hz)`` or ``Spline()``; their words ("qp", "poly4", ...) too.
    bands : 95 % bands (QP only).
    window : how to cut a long recording (:class:`seatforce.Windows`); None:
        windows of 5000 frames in this process above 20 000 frames, else one solve.
    client : a ``dask.distributed.Client`` to solve the windows on.
    options : the QP's modelling choices (EstimationOptions).
    use_all_angles : with three angles and a per-angle smoother, use all (case 1) or one (case 2).
    kin_noise : (process density (d,), measurement sd) to fix the Kalman smoother's noise.
    """
    if trial.measurements.span is not None:
        return _over_span(trial, method=method, smoother=smoother, bands=bands, window=window, client=client,
                          options=options, use_all_angles=use_all_angles, kin_noise=kin_noise)
    clock = time.perf_counter
    t_start = clock()
    method, smoother = method_of(method), smoother_of(smoother)
    est = Estimator.for_config(trial.config, method=method, smoother=smoother, bands=bands, options=options,
                               use_all_angles=use_all_angles)
    meas: Measurements = trial.measurements
    rows = meas.output_rows()
    where = trial.directory or trial.name
    if rows.size < 6:
        raise TrialError(where, f"only {rows.size} kinematic samples between time zero and the end of the force "
                         "recording")
    win = _windows(window, rows.size, client)
    mot = est.motion(meas, rows, kin_noise=kin_noise)
    t_kin = clock()
    est = est.with_noise_from(meas.forces)
    measured = est.measure(mot.t, meas.forces)
    _check_force_data(where, meas, measured, mot.seat_on, method)
    plan = plan_windows(rows.size, win.frames, win.margin) if win is not None else (None,)
    spans = [est.span(mot, measured, w, meas.samples_of("F_aN")) for w in plan]
    with _runner(win, client, len(spans)) as runner:
        friction, parts = _solve(est, spans, runner, measured, mot, progress=win is not None and win.progress)
    timings = {"kinematics": t_kin - t_start, "forces": clock() - t_kin}
    windows = None if win is None else {"count": len(plan), "frames": win.frames, "margin": win.margin,
                                        "executor": runner.name}
    ident = _assemble(trial, est, mot, parts, friction, windows)
    timings["total"] = clock() - t_start
    return replace(ident, report=replace(ident.report, timings_s=timings))


def _over_span(trial, **kw) -> Identification:
    """A lab recording seen whole only over a span: identified there, every
    other output row left empty (never extrapolated), and said."""
    meas = trial.measurements
    ident = identify(replace(trial, measurements=meas.within_span()), **kw)
    t_all = meas.t[meas.output_rows()]
    at = np.searchsorted(t_all, ident.time - 1e-9)
    n = t_all.size

    def full(a):
        if a is None:
            return None
        a = np.asarray(a)
        fill = np.nan if a.dtype.kind == "f" else (False if a.dtype.kind == "b" else ("" if a.dtype.kind == "O" else 0))
        out = np.full((n,) + a.shape[1:], fill, dtype=a.dtype)
        out[at] = a
        return out

    e = ident.estimate
    contacts = None if e.contacts is None else ContactDiagnostics(full(e.contacts.slip_B), full(e.contacts.slip_C),
                                                                  full(e.contacts.active))
    estimate = replace(e, t=t_all, x=full(e.x), lo=full(e.lo), hi=full(e.hi), sd=full(e.sd), contacts=contacts,
                       contributions={k: full(v) for k, v in e.contributions.items()})
    m = ident.measured
    var = full(m.var)
    var[np.isnan(var)] = np.inf
    outside = n - ident.time.size
    note = (f"{outside} of {n} rows outside the analysed span {meas.span[0]:.3f}-{meas.span[1]:.3f} s "
            "(where every mapped marker is seen) left empty")
    rep = replace(ident.report, frames=n, unsolved_frames=ident.report.unsolved_frames + outside,
                  warnings=ident.report.warnings + ((note,) if outside else ()))
    return replace(ident, time=t_all, x=estimate.x, lo=full(ident.lo), hi=full(ident.hi),
                   state=type(ident.state)(*(full(v) for v in ident.state)),
                   measured=MeasuredForces(full(m.y), var, full(m.count)), seat_on=full(ident.seat_on),
                   estimate=estimate, report=rep, smoothed=None)


def _windows(window: Windows | None, n_rows: int, client) -> Windows | None:
    """The windows of a trial of n_rows rows, or None for one solve (a
    client given: windows of the automatic size even below the threshold)."""
    if window is None:
        window = Windows(frames=DEFAULT_WINDOW_FRAMES) if client is not None else Windows()
    return window.resolved(n_rows)


def _check_force_data(where, meas: Measurements, measured: MeasuredForces, seat_on, method: Method) -> None:
    """Refuse a trial that holds nothing to estimate the forces from."""
    if not seat_on.any() or any(np.isfinite(measured.column(s.name)).any() for s in meas.forces):
        return
    if not meas.forces:
        raise TrialError(where, "with the seat contact on, the footrest force (footrest.csv or forceplate.log) is "
                         "needed to make the problem determinate")
    if method is Method.QP:
        s0, t = meas.forces[0], meas.t
        raise TrialError(where, f"no valid {s0.name} sample within the kinematics' frames ({s0.missing} of "
                         f"{s0.t.size} samples missing, recording {s0.t[0]:.3g}-{s0.t[-1]:.3g} s, frames "
                         f"{t[0]:.3g}-{t[-1]:.3g} s): nothing to estimate the forces from")


class _InProcess:
    """Runs tasks one after another here (the memory of one span at a time)."""

    name = "in-process"
    local = True

    def map(self, fn, items, *args, bar=None):
        out = []
        for it in items:
            out.append(fn(it, *args))
            if bar is not None:
                bar.update(1)
        return out


class _OnDask:
    """Runs tasks on a Dask cluster, the estimator sent once to every worker."""

    name = "dask"
    local = False

    def __init__(self, client):
        self.client = client

    def map(self, fn, items, *args, bar=None):
        from dask.distributed import as_completed
        # a fresh key per call (hash=False): the same estimator scattered again under its content hash
        # would share the key of an earlier call's future, and lose it when that one is released
        args = [self.client.scatter(a, broadcast=True, hash=False) if isinstance(a, Estimator) else a for a in args]
        futs = [self.client.submit(fn, it, *args, pure=False) for it in items]
        index = {f.key: i for i, f in enumerate(futs)}
        out = [None] * len(futs)
        for fut in as_completed(futs):
            out[index[fut.key]] = fut.result()      # a window's error stops the run, with its own message
            if bar is not None:
                bar.update(1)
            fut.release()
        return out


@contextlib.contextmanager
def _runner(win: Windows | None, client, n_spans: int):
    if client is not None:
        yield _OnDask(client)
        return
    if win is None or win.scheduler is None and (win.workers is None or win.workers <= 1 or n_spans < 3):
        yield _InProcess()
        return
    from .cluster import dask_client
    with dask_client(win.scheduler, workers=win.workers) as c:
        yield _OnDask(c)


def _bar(total: int, desc: str, on: bool):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="window", disable=not on, file=sys.stderr, leave=False)


def _solve(est: Estimator, spans, runner, measured: MeasuredForces, mot: RecordingMotion, *, progress: bool):
    """The recording's friction, then every span's forces at it.  In this
    process, a recording that fits in memory keeps its spans' problems between
    the friction search and the final solves (built once); a long one, or one
    on Dask, rebuilds each span's problem where it runs (bounded memory)."""
    names = [q for q, j in IDX.items() if np.isfinite(measured.y[:, j]).any()]
    seat_any = bool(mot.seat_on.any())
    if est.method is Method.QP and runner.local and mot.t.size <= AUTO_WINDOW_FRAMES:
        problems = [est.span_problem(sp) for sp in spans]

        def evaluate(mu, sd, P, **kw):
            return fr.sum_derivatives([p.profile(mu, sd, P, **kw) for p in problems])
        friction = est.friction(evaluate, measured=names, seat_any=seat_any)
        return friction, [est.forces(sp, friction, problem=p) for sp, p in zip(spans, problems)]

    def evaluate(mu, sd, P, **kw):
        with _bar(len(spans), "friction", progress) as bar:
            return fr.sum_derivatives(runner.map(span_profile, spans, est, ProfileQuery(mu, sd, P, kw), bar=bar))
    friction = est.friction(evaluate, measured=names, seat_any=seat_any)
    with _bar(len(spans), "windows", progress) as bar:
        return friction, runner.map(span_forces, spans, est, friction, bar=bar)


def _assemble(trial, est: Estimator, mot: RecordingMotion, parts: list[SpanResult], friction: FrictionEstimate,
              windows: dict | None) -> Identification:
    """One Identification of the recording from its spans' cores."""
    es = [p.estimate for p in parts]
    contacts = None
    if es[0].contacts is not None:
        contacts = ContactDiagnostics(*(np.concatenate([getattr(e.contacts, f) for e in es])
                                        for f in ("slip_B", "slip_C", "active")))
    solver = merge_solver_reports([e.solver for e in es])
    estimate = replace(es[0], t=stitch([e.t for e in es]), x=stitch([e.x for e in es]),
                       lo=stitch([e.lo for e in es]), hi=stitch([e.hi for e in es]), sd=stitch([e.sd for e in es]),
                       solver=solver, contacts=contacts, contributions=stitch([e.contributions for e in es]),
                       friction=friction)
    measured = MeasuredForces(*(np.concatenate([getattr(p.measured, f) for p in parts]) for f in ("y", "var", "count")))
    seat_on = np.concatenate([p.seat_on for p in parts])
    report = _report(trial, est, mot, estimate, MeasuredCore(measured, seat_on), windows)
    lo, hi = (estimate.lo, estimate.hi) if est.problem.bands else (None, None)
    smoothed = mot.motion.smoothed if windows is None else None
    from .events import weight_of
    return Identification(mot.t, estimate.x, lo, hi, mot.state, measured, seat_on, est.method, est.smoother,
                          estimate, report, smoothed, weight_of(trial.config.body))


@dataclass(frozen=True)
class MeasuredCore:
    """The recording's measured forces per output row and its seat contact (the spans' cores joined)."""

    measured: MeasuredForces
    seat_on: np.ndarray


def _report(trial, est: Estimator, mot: RecordingMotion, estimate, core: MeasuredCore,
            windows: dict | None) -> IdentifyReport:
    """The run's facts (:class:`seatforce.report.IdentifyReport`)."""
    meas = trial.measurements
    measured, seat_on = core.measured, core.seat_on
    x, solver = estimate.x, estimate.solver
    if est.method is Method.EXACT:
        solve = "G2" if seat_on.all() else "G1" if not seat_on.any() else "G2/G1"
    else:
        solve = f"QP ({solver.describe()})"
    if windows is not None:
        solve += f" in {windows['count']} windows of {windows['frames']} frames (margins {windows['margin']}, " \
                 f"{windows['executor']})"
    noise = est.problem.noise_of
    forces = tuple(ForceDataReport(s.name, int(s.t.size), s.missing, measured.frames_without(s.name),
                                   noise(s.name).sd, noise(s.name).source) for s in meas.forces)
    warnings = list(trial.config.warnings) + list(meas.notes) + list(mot.motion.notes)
    if solver is not None and solver.status.value != "solved":
        warnings.append(f"the QP solver reached only reduced accuracy ({solver.describe()})")
    rmse, counts = run_summary(x, seat_on, measured, estimate.contacts, has_F_aN=meas.samples_of("F_aN") is not None)
    return IdentifyReport(
        trial=trial.config.name, method=est.method.value, smoother=est.smoother.name, frames=int(mot.t.size),
        kinematics=mot.motion.report, forces=forces, seat=mot.seat_note, solve=solve, solver=solver,
        friction=estimate.friction, contacts=counts,
        band_share=estimate.band_share() if estimate.lo is not None else None,
        unsolved_frames=int(np.isnan(x).any(1).sum()), F_aN_rmse_vs_measured=rmse, warnings=tuple(warnings),
        version=__version__, windows=windows, lab_events=tuple(meas.events))


def run_summary(x, seat_mask, measured: MeasuredForces, contacts, *, has_F_aN: bool):
    """The report's G1 validation (RMSE of the estimated against the measured
    F_aN where the seat contact is off; None without such frames) and the
    contact counts ({"B": .., "C": .., "active": ..}; None without diagnostics)."""
    rmse = None
    if (~seat_mask).any() and has_F_aN:
        Fm = measured.column("F_aN")
        off = ~seat_mask & np.isfinite(Fm) & np.isfinite(x[:, 0])
        if off.any():
            rmse = float(np.sqrt(np.mean((x[off, 0] - Fm[off]) ** 2)))
    counts = None
    if contacts is not None:
        counts = {"B": contacts.slip_counts("B"), "C": contacts.slip_counts("C"), "active": contacts.active_counts()}
    return rmse, counts
