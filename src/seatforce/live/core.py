"""The live session's logic, apart from clocks, threads and processes.

:class:`LiveCore` is fed tracked frames and CAN frames as they come (each
with its arrival time) and, when asked (:meth:`LiveCore.poll`), writes every
row whose data are complete.  It reads the time only from the clock it is
given, so a test that feeds it and advances a fake clock gets the same rows
on any machine.  What it estimates it hands to :class:`WindowEstimator`,
which uses the shared estimation core (:class:`ForceProblem`, its binning
rule and its QP) on one window, exactly as it would on the same window of a
recording read offline (:func:`offline_rows`).

Rows come in blocks of ``stride`` consecutive frames j0..j1 (2 at 30 fps,
4 at 60 fps, 8 at 120 fps); a block is estimated from the window of frames that
ends ``lag`` frames after j1 (the smoother's fixed lag), once the force plate
has passed j1's interval; at the end of the video the remaining frames form
one last block.  The blocks are a function of the frame indices only, never
of when the data arrived, so live and offline windows are the same.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..camera.track import LedDetector
from ..estimation.problem import MIN_SAMPLES_FOR_NOISE, ForceSamples, KinematicRows
from ..events import ThrustDetector, weight_of
from ..readers.forceplate import PlateDecoder

from ..model.chain import chain_state
from . import DEFAULT_LAG
from .publish import ROW_FORCES, ROW_MISSING, ROW_SKIPPED, ROW_UNSOLVED

MARKERS = ("knee", "hip", "shoulder")
END = "end"
"""What a frame source returns when the camera has ended."""


@dataclass(frozen=True)
class LiveOptions:
    """Options of a live session.

    lag : frames of fixed lag of the smoother; window : frames the smoother
    sees (its process density is tuned on the first full window: a shorter one
    may catch the subject still and tune it orders of magnitude off);
    smoother_iterations : its Gauss-Newton iterations (warm-started: on the
    40 s benchmark recording 3 give the rows of 8, at three quarters of the
    cost); reweight_iterations : its Student-t passes against glitches (the
    onset of a fast motion in a short window can ask for all eight of the
    offline default, 60 ms on 2 cores; the outright rejection still runs after
    them); qp_frames : frames of the QP (the block plus context before it);
    stride : rows per block (None: ceil(fps / 15): a window every 67 ms at
    most, which a 2-core PC estimates in time; the latency of a row is one
    window's cost, whatever the stride); force_wait_s : s to wait
    for the force plate to pass a block before estimating it without;
    max_delay_s : a block whose data have waited longer than this when its
    turn comes is not estimated (its rows are written without forces and
    counted), so latency stays bounded on a machine that cannot keep up;
    q_c_floor : the smallest process density (white jerk of theta1, rad^2
    s^-5) the tuning may keep: a first window of a person sitting still gives
    maximum-likelihood densities of 1e-5 to 1e-4, with which the fixed-lag
    smoother cannot follow the onset of a thrust for the rest of the session
    (nRMSE 0.040 on the 12 s benchmark recording against 0.009 at 30-100;
    30 is the jerk of an 18 deg extension in half a second);
    bands : 95 % bands in the rows; priority : ask the OS to protect the
    session's cadence (:mod:`seatforce.live.cadence`: real-time scheduling
    where permitted, the estimator and the camera on separate CPUs).
    """

    lag: int = DEFAULT_LAG
    window: int = 30
    smoother_iterations: int = 3
    reweight_iterations: int = 2
    qp_frames: int = 5
    stride: int | None = None
    force_wait_s: float = 0.5
    max_delay_s: float = 0.04
    bands: bool = True
    priority: bool = False
    q_c_floor: float = 30.0

    def stride_at(self, fps: float) -> int:
        return self.stride or max(1, math.ceil(fps / 15.0 - 1e-9))


@dataclass(frozen=True)
class TrackedFrame:
    """One camera frame after tracking: k (index from the camera's start),
    uv, xy : (3, 2) pixels and chair-frame metres of knee, hip, shoulder (NaN
    = not seen), led : the LED region's brightness, arrival : when the camera
    delivered it (s, the session's clock); decode_s, track_s : what reading
    (decoding) and tracking it cost the camera process (s; NaN: not measured)."""

    k: int
    uv: np.ndarray
    xy: np.ndarray
    led: float
    arrival: float
    decode_s: float = float("nan")
    track_s: float = float("nan")


class _Store:
    """Per-frame arrays that grow by doubling (appending costs the same all session long)."""

    def __init__(self, width: int):
        self.xy = np.full((1024, width), np.nan)
        self.arrival = np.zeros(1024)
        self.n = 0

    def add(self, xy, arrival: float) -> None:
        if self.n == self.arrival.size:
            cap = 2 * self.n
            xy_, ar_ = np.full((cap, self.xy.shape[1]), np.nan), np.zeros(cap)
            xy_[:self.n] = self.xy; ar_[:self.n] = self.arrival
            self.xy, self.arrival = xy_, ar_
        self.xy[self.n] = xy
        self.arrival[self.n] = arrival
        self.n += 1


@dataclass(frozen=True)
class WindowRows:
    """The rows of one block: t (m,) s; x, lo, hi (m, 12) (NaN: not
    estimated); state : ChainState of the rows or None; force_arrival : newest
    arrival among the force samples used (-inf: none); status : the solver's
    status ("" when nothing was solved)."""

    t: np.ndarray
    x: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    state: object
    force_arrival: float
    status: str


class WindowEstimator:
    """Kinematics and forces of one block of rows from its window (the same
    offline and live): the live driver of the one
    :class:`~seatforce.estimation.estimator.Estimator`.

    It cuts the window (frames ``window`` back from the block's lag, the
    force plate's samples of the block's QP frames) and calls the estimator:
    its live smoother (:meth:`Estimator.window_motion`: process density tuned
    on the first full window, then kept; warm-started from the previous
    window), its seat-contact rule, its force noise (resolved once, on the
    first window with enough samples), the session's friction (decided once:
    trial.toml's prior, whatever is measured: a live window is too short to
    estimate it) and its forces (the QP's structure
    reused per size and contact pattern).
    """

    def __init__(self, cfg, fps: float, opts: LiveOptions):
        from ..estimation.estimator import Estimator
        self.cfg = cfg
        self.fps = float(fps)
        self.T = 1.0 / self.fps
        self.opts = opts
        self.estimator = Estimator.for_config(cfg, bands=opts.bands)
        self.measured = ("F_aN",) + tuple(m.quantity for m in getattr(cfg.forceplate, "signals", ()))
        self._noise_open = any(self.estimator.problem.noise_of(q).sd is None for q in self.measured)
        self.friction = self.estimator.friction(None, measured=self.measured, seat_any=True)
        self.closed = cfg.seat_contact == "on"
        self.q_c = None
        self._prev = None
        self._qps = {}
        self.unsolved = 0

    def _window(self, j0: int, hi_k: int, k_led: int, frames: _Store):
        """The window's first frame, its marker samples (n, 6) and times (n,)."""
        o = self.opts
        lo_k = max(0, min(hi_k - o.window + 1, j0 - o.qp_frames + 1))
        return lo_k, frames.xy[lo_k:hi_k + 1], (np.arange(lo_k, hi_k + 1) - k_led) * self.T

    def _smooth(self, lo_k: int, hi_k: int, tt, Y):
        o = self.opts
        init = None
        if self._prev is not None:   # warm start: the previous window's trajectory, shifted
            p_lo, p_q = self._prev
            ks = np.arange(lo_k, hi_k + 1)
            init = np.stack([np.interp(ks, np.arange(p_lo, p_lo + p_q.shape[0]), p_q[:, i])
                             for i in range(p_q.shape[1])], 1)
        tune = self.q_c is None and Y.shape[0] >= min(o.window, 30)
        est = self.estimator.window_motion(tt, Y, q_c=None if tune else (self.q_c or 10.0), init=init,
                                           iterations=o.smoother_iterations, reweight=o.reweight_iterations)
        self._prev = (lo_k, est.q)
        if tune:      # kept for the session, never below what a thrust needs (LiveOptions.q_c_floor)
            self.q_c = max(float(np.atleast_1d(est.q_c)[0]), o.q_c_floor)
        return est

    def _measured(self, t_rows, plate: PlateDecoder):
        """The window's measured forces binned per row: F_aN and every quantity
        ``[forceplate] signals`` maps (the same frames carry them), and the
        newest arrival among their samples."""
        t0, t1 = t_rows[0] - 0.5 * self.T, t_rows[-1] + 0.5 * self.T
        ts, F, f_arr = plate.span(t0, t1)
        samples = [ForceSamples("F_aN", ts, F)] + [ForceSamples(q, ts, v)
                                                   for q, v in plate.span_mapped(t0, t1).items()]
        if self._noise_open and samples[0].valid > MIN_SAMPLES_FOR_NOISE:
            self.estimator = self.estimator.with_noise_from(samples)
            self._noise_open = False
        return self.estimator.measure(t_rows, samples), f_arr

    def _qp(self, seat_on):
        from ..estimation.qp import ForceQP
        key = (seat_on.size, seat_on.tobytes())
        if key not in self._qps:
            if len(self._qps) > 16:
                self._qps.clear()
            self._qps[key] = ForceQP(seat_on)
        return self._qps[key]

    def estimate(self, j0: int, j1: int, hi_k: int, k_led: int, frames: _Store, plate: PlateDecoder) -> WindowRows:
        from ..estimation.estimator import Span
        m = j1 - j0 + 1
        t_blk = (np.arange(j0, j1 + 1) - k_led) * self.T
        nan = np.full((m, 12), np.nan)
        lo_k, Y, tt = self._window(j0, hi_k, k_led, frames)
        if np.isfinite(Y).sum() < 12:
            return WindowRows(t_blk, nan, nan.copy(), nan.copy(), None, -np.inf, "")
        est = self._smooth(lo_k, hi_k, tt, Y)
        rows = np.arange(max(0, j0 - lo_k - self.opts.qp_frames + 1), j1 - lo_k + 1)
        measured, f_arr = self._measured(tt[rows], plate)
        seat_on = self.estimator.seat_on_rows(est, rows)
        take = slice(rows.size - m, rows.size)
        sel = rows[take]
        state = chain_state(est.q[sel], est.dq[sel], est.ddq[sel], self.cfg.body, self.cfg.chair, seat_on=self.closed)
        if rows.size < 2:
            return WindowRows(t_blk, nan, nan.copy(), nan.copy(), state, f_arr, "")
        span = Span(tt[rows], KinematicRows.from_estimate(est, rows, closed=self.closed), measured, seat_on, state,
                    take)
        res = self.estimator.forces(span, self.friction, problem=self.estimator.span_problem(
            span, qp=self._qp(seat_on)), strict=False).estimate
        if not res.solver.usable:
            self.unsolved += m
            return WindowRows(t_blk, nan, nan.copy(), nan.copy(), state, f_arr, res.solver.status.value)
        lo = res.lo if res.lo is not None else nan.copy()
        hi = res.hi if res.hi is not None else nan.copy()
        return WindowRows(t_blk, res.x, lo, hi, state, f_arr, res.solver.status.value)


@dataclass(frozen=True)
class BlockOut:
    """What one block of rows gives the session's outputs (the operator's
    page, the seat's bus), after its rows are written to live.csv.

    rows : the block's WindowRows; state : (m,) RowState codes
    (:data:`seatforce.live.publish.ROW_FORCES`, ``ROW_SKIPPED``,
    ``ROW_UNSOLVED``, ``ROW_MISSING``); latency_s : the block's latency (s,
    from its newest sample); delay_s : (m,) each row's whole delay (s, from
    its own frame's arrival); thrusts : the thrust detector's
    :class:`~seatforce.events.ThrustUpdate` of these rows; events : every
    complete thrust so far; counters : the page's counters."""

    rows: WindowRows
    state: np.ndarray
    latency_s: float
    delay_s: np.ndarray
    thrusts: object
    events: tuple
    counters: dict


@dataclass
class LiveStats:
    """What a session counted: frames tracked, rows written, rows written
    without estimation (skipped: the machine could not keep up), blocks
    estimated without waiting longer for the force (force_timeouts), rows the
    solver left unsolved, the latency and the whole delay of every row (s),
    what each window's estimate cost (s), what each stage cost (s; per frame:
    decode, track; per block: write and each output, e.g. publish, page), the
    thrusts found (complete ones, and at the end an open one as incomplete)
    and a camera or bus error, if any."""

    frames: int = 0
    rows: int = 0
    skipped: int = 0
    force_timeouts: int = 0
    unsolved: int = 0
    latencies: list = field(default_factory=list)
    delays: list = field(default_factory=list)
    window_s: list = field(default_factory=list)
    stages: dict = field(default_factory=dict)
    events: tuple = ()
    camera_error: str | None = None
    bus_error: str | None = None


class LiveCore:
    """The session's state: frames, force plate, time zero, the next row.

    Parameters
    ----------
    cfg : TrialConfig; message : the DBC's FootrestForce; fps : camera rate;
    writer : a :class:`seatforce.writers.forces.ForcesRowWriter` (columns with
    ``latency_s`` and ``delay_s``); clock : () -> s, the only source of time;
    opts : LiveOptions; say : one line to the operator (stderr); outputs :
    (name, callable) pairs, each callable given every block's
    :class:`BlockOut` once its rows are written (the seat's bus, the page);
    what each costs is counted under its name (LiveStats.stages).

    Every block's rows also go to the online thrust detector
    (:class:`seatforce.events.ThrustDetector`, the rule ``seatforce events``
    applies offline); :meth:`close` closes an open thrust as incomplete.
    """

    def __init__(self, cfg, message, fps: float, writer, clock: Callable[[], float], *,
                 opts: LiveOptions = LiveOptions(), say=print, outputs=()):
        self.cfg, self.fps, self.T = cfg, float(fps), 1.0 / float(fps)
        self.opts = opts
        self.stride = opts.stride_at(fps)
        self.writer = writer
        self.clock = clock
        self.say = say
        self.outputs = tuple(outputs)
        self.thrusts = ThrustDetector(weight_N=weight_of(cfg.body))
        self.frames = _Store(2 * len(MARKERS))
        self.led = LedDetector()
        self.plate = PlateDecoder(message, cfg.forceplate)
        self.estimator = WindowEstimator(cfg, fps, opts)
        self.stats = LiveStats()
        self.next_row: int | None = None
        self.statuses: dict[str, int] = {}
        self.ended_at = -np.inf

    @property
    def k_led(self) -> int | None:
        return self.led.k_led

    def add_frame(self, f: TrackedFrame) -> None:
        if f.k != self.frames.n:
            raise ValueError(f"frame {f.k} arrived after frame {self.frames.n - 1}: frames must come in order")
        self.frames.add(np.asarray(f.xy, float).reshape(-1), f.arrival)
        self.stats.frames += 1
        if math.isfinite(f.decode_s):
            self._cost("decode", f.decode_s)
            self._cost("track", f.track_s)
        if self.led.k_led is None and self.led.add(f.led) is not None:
            self.next_row = self.led.k_led

    def add_can(self, arbitration_id: int, is_extended_id: bool, data: bytes, arrival: float) -> str:
        return self.plate.feed(arbitration_id, is_extended_id, data, arrival)

    def _block(self, done: bool):
        """The next block (j0, j1, hi_k) whose frames are in, or None."""
        n = self.frames.n
        j0 = self.next_row
        if j0 is None or j0 >= n:
            return None
        j1 = j0 + self.stride - 1
        if j1 + self.opts.lag <= n - 1:
            return j0, j1, j1 + self.opts.lag
        if done:
            return j0, n - 1, n - 1
        return None

    @property
    def finished(self) -> bool:
        """Every frame's row is written (or there is no time zero)."""
        return self.next_row is None or self.next_row >= self.frames.n

    def end(self) -> None:
        """The camera has ended (now, by the clock)."""
        self.ended_at = self.clock()

    def close(self) -> None:
        """The session is over: an open thrust is closed as incomplete (LiveStats.events)."""
        self.stats.events = self.thrusts.finish()

    def poll(self, *, done: bool = False, wait: bool = True) -> int:
        """Write every row that can be written now; returns how many.
        done : the camera has ended (the last frames form one block); wait :
        False writes every remaining row now, with the force samples there are
        (Ctrl-C)."""
        written = 0
        while True:
            blk = self._block(done)
            if blk is None:
                return written
            j0, j1, hi_k = blk
            now = self.clock()
            frame_at = float(self.frames.arrival[hi_k])
            t_end = (j1 - self.k_led) * self.T + 0.5 * self.T
            ready_at = frame_at
            if done:
                frame_at = max(frame_at, self.ended_at)     # the end of the video readied the last block
            if not self.plate.has_reached(t_end) and wait:
                if now - frame_at < self.opts.force_wait_s:
                    return written
                self.stats.force_timeouts += 1
                ready_at = frame_at + self.opts.force_wait_s
            else:
                ready_at = max(frame_at, self.plate.arrival_at(t_end))
            late = now - ready_at
            if late > self.opts.max_delay_s and j1 < self.frames.n - 1:   # the last row is always estimated
                self._skip(j0, j1, frame_at)
            else:
                t_est = self.clock()
                res = self.estimator.estimate(j0, j1, hi_k, self.k_led, self.frames, self.plate)
                self.stats.window_s.append(self.clock() - t_est)
                if res.status:
                    self.statuses[res.status] = self.statuses.get(res.status, 0) + 1
                newest = max(frame_at, res.force_arrival)
                self._write(res, newest, j0, self._states(res))
            self.next_row = j1 + 1
            written += j1 - j0 + 1

    def _skip(self, j0: int, j1: int, newest: float) -> None:
        m = j1 - j0 + 1
        self.stats.skipped += m
        s = self.stats.skipped
        if s == m or (s // 100) != ((s - m) // 100):
            self.say(f"warning: the estimator cannot keep up: estimation skipped for {s} rows so far "
                     "(written without forces; the recording is complete)")
        nan = np.full((m, 12), np.nan)
        self._write(WindowRows((np.arange(j0, j1 + 1) - self.k_led) * self.T, nan, nan, nan, None, -np.inf, ""),
                    newest, j0, np.full(m, ROW_SKIPPED))

    @staticmethod
    def _states(res: WindowRows) -> np.ndarray:
        """RowState of an estimated block's rows: forces, unsolved (the solver
        gave no usable answer) or missing (no estimate: too few markers)."""
        ok = np.isfinite(res.x).all(1)
        return np.where(ok, ROW_FORCES, ROW_UNSOLVED if res.status else ROW_MISSING)

    def _cost(self, stage: str, seconds: float) -> None:
        self.stats.stages.setdefault(stage, []).append(seconds)

    def _write(self, res: WindowRows, newest: float, j0: int, state: np.ndarray) -> None:
        now = self.clock()
        lat = now - newest
        m = res.t.size
        delay = now - self.frames.arrival[j0:j0 + m]      # from each row's own frame: the smoother's lag included
        self.writer.write(res.t, res.x, res.lo, res.hi, res.state, latency_s=lat, delay_s=delay)
        self._cost("write", self.clock() - now)
        self.stats.rows += m
        self.stats.latencies.extend([lat] * m)
        self.stats.delays.extend(delay.tolist())
        self.stats.unsolved = self.estimator.unsolved
        # the rule as `seatforce events` applies it to live.csv: rows without forces (or bands) skipped
        bands = self.opts.bands
        up = self.thrusts.update(res.t, res.x, res.lo if bands else None, res.hi if bands else None)
        if self.outputs:
            out = BlockOut(res, state, lat, delay, up, self.thrusts.events, self.counters())
            for name, emit in self.outputs:
                t0 = self.clock()
                emit(out)
                self._cost(name, self.clock() - t0)

    def counters(self) -> dict:
        """The numbers the operator's page shows."""
        p = self.plate
        return {"frames": self.stats.frames, "rows": self.stats.rows, "skipped": self.stats.skipped,
                "lost": p.lost, "invalid": p.invalid, "malformed": p.malformed, "can_frames": p.frames,
                "force_timeouts": self.stats.force_timeouts, "k_led": self.k_led}


def offline_rows(cfg, fps: float, xy, k_led: int, plate: PlateDecoder, writer, *,
                 opts: LiveOptions = LiveOptions()) -> int:
    """The rows live gives, computed offline from a whole recording: the same
    blocks and windows, in the same order, by the same :class:`WindowEstimator`.

    xy : (n, 3, 2) chair-frame markers of every frame (knee, hip, shoulder;
    e.g. from :func:`seatforce.readers.video.track_video`); k_led : time zero's
    frame; plate : a decoder fed the whole CAN log; writer : a ForcesRowWriter
    (latency_s and delay_s written empty).  Returns the rows written.
    """
    xy = np.asarray(xy, float).reshape(len(xy), -1)
    store = _Store(xy.shape[1])
    for row in xy:
        store.add(row, 0.0)
    est = WindowEstimator(cfg, fps, opts)
    stride = opts.stride_at(fps)
    n = store.n
    j0, rows = k_led, 0
    while j0 < n:
        j1 = j0 + stride - 1
        if j1 + opts.lag <= n - 1:
            hi_k = j1 + opts.lag
        else:
            j1 = hi_k = n - 1
        res = est.estimate(j0, j1, hi_k, k_led, store, plate)
        writer.write(res.t, res.x, res.lo, res.hi, res.state, latency_s=np.nan, delay_s=np.nan)
        rows += res.t.size
        j0 = j1 + 1
    return rows


__all__ = ["BlockOut", "END", "LiveCore", "LiveOptions", "LiveStats", "TrackedFrame", "WindowEstimator", "WindowRows",
           "offline_rows"]
