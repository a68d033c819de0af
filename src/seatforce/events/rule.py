"""Extensor-thrust events from the estimated forces and their 95 % bands.

The rule (``docs/events.md`` gives the why of every number):

- **Cues.** An extensor thrust straightens the body against the chair: the
  feet push the footrest (``F_aN`` up), the hip extends (``tau_h`` down: the
  hip's extension torque on the torso is clockwise, negative in MODEL.md's
  frame) and the back presses into the seat back (``F_CN`` up).  Each cue is
  read in its straightening direction, ``e = sign * value``, with the band's
  edge on the side of the baseline.  (``tau_k`` is no cue: its estimate comes
  from smoothed accelerations, which lead the true motion by some 50 ms.)
- **Baseline.** The person's quiet level of each cue is the median of the
  recent quiet rows (rows in no thrust and with no cue departed), its spread
  1.4826 times their median absolute deviation.  It is causal, so that the
  whole-trial and the live drivers give the same events.
- **Confirmation (hysteresis, enter).** A thrust is confirmed once the 95 %
  bands of the seat-back load ``F_CN`` and of the hip extension torque lie
  above their quiet baselines by, on average, at least ``enter_F_CN * W`` and
  ``enter_hip * W * 1 m`` (W: the body's weight; each excess in units of its
  level, both at least ``enter_each``), for ``min_duration_s``.
- **Onset.** Dated back to where the earliest straightening cue that left
  its quiet range (point above ``depart_sigma`` spreads and band clear of
  the baseline), and stayed out of it until the confirmation, began to rise:
  its first two rows out, followed back linearly to the baseline; at most
  ``max_lead_s`` before the confirmation.  The legs start a thrust before
  the back load builds up, so the footrest force usually dates it.
- **End (hysteresis, exit).** The first row of a run of at least
  ``min_gap_s`` in which both ``F_CN`` and the hip extension torque (point
  estimates) are back below ``exit_F_CN * W`` and ``exit_hip * W * 1 m``
  above their baselines.  Peak: the row of the largest ``F_CN`` in the event.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..quantities import QUANTITIES

CUES = (("F_aN", 1.0), ("F_CN", 1.0), ("tau_h", -1.0))
"""Straightening cues and their direction: (quantity, sign); ``sign * value``
rises in a thrust."""
_CUE_COL = np.array([QUANTITIES.index(q) for q, _ in CUES])
_CUE_SIGN = np.array([s for _, s in CUES])
_I_FCN, _I_HIP = 1, 2                       # confirmation cues, indices into CUES
_PEAK_Q = ("F_BN", "F_CN", "tau_h")         # reported at the peak with their bands
_PEAK_COL = np.array([QUANTITIES.index(q) for q in _PEAK_Q])
_NEEDED = np.union1d(_CUE_COL, _PEAK_COL)
_EPS_S = 1e-9                               # time comparisons on sample clocks


@dataclass(frozen=True)
class ThrustOptions:
    """Thresholds of the thrust rule (see the module docstring, docs/events.md).

    Parameters
    ----------
    enter_F_CN : float
        Level of the seat-back load's rise in the confirmation: its band's
        lower edge above the baseline, as a fraction of the body weight W
        (default 0.065 W, 40 N at 62.6 kg).
    enter_hip : float
        Level of the hip extension torque's rise (its band edge ``-tau_h_hi``
        above the baseline) in N m per newton of body weight times 1 m
        (default 0.03, 18 N m at 62.6 kg).
    enter_each : float
        The confirmation pools the two: their rises, each over its level,
        must average at least 1, and each be at least this (both must rise;
        a biased baseline of one is made up by the other).
    exit_F_CN, exit_hip : float
        End: both point estimates back below these fractions (same units).
    min_duration_s : float
        The confirmation must hold this long (s); a shorter rise is no thrust.
    min_gap_s : float
        The exit must hold this long (s), so that a dip while rocking in the
        extended posture does not split one thrust into two.
    depart_sigma : float
        A cue has left its quiet range when its point estimate is this many
        quiet spreads above its baseline and its band no longer holds the
        baseline.
    max_lead_s : float
        The onset lies at most this long (s) before the confirmation.
    baseline_s : float
        Quiet rows of at most this long ago (s) make the baseline.
    min_quiet_s : float
        Quiet time (s) needed before the first test (warm-up; rows before it
        are taken as quiet).
    guard_s : float
        Rows within this time (s) after a thrust's end are not taken as quiet.
    spread_floor : float
        Floor of each cue's quiet spread, as a fraction of W (forces, N) or of
        W * 1 m (torques, N m): a perfectly still baseline must not make a
        newton a departure.
    """

    enter_F_CN: float = 0.065
    enter_hip: float = 0.03
    enter_each: float = 0.5
    exit_F_CN: float = 0.03
    exit_hip: float = 0.015
    min_duration_s: float = 0.10
    min_gap_s: float = 0.25
    depart_sigma: float = 3.0
    max_lead_s: float = 1.5
    baseline_s: float = 20.0
    min_quiet_s: float = 0.25
    guard_s: float = 0.5
    spread_floor: float = 0.002

    def __post_init__(self):
        pos = ("enter_F_CN", "enter_hip", "enter_each", "exit_F_CN", "exit_hip", "depart_sigma", "max_lead_s",
               "baseline_s", "spread_floor")
        bad = [k for k in pos if not getattr(self, k) > 0]
        bad += [k for k in ("min_duration_s", "min_gap_s", "min_quiet_s", "guard_s") if not getattr(self, k) >= 0]
        if bad:
            raise ValueError(f"ThrustOptions: {', '.join(bad)} must be positive")
        if self.exit_F_CN > self.enter_F_CN or self.exit_hip > self.enter_hip:
            raise ValueError("ThrustOptions: exit levels must not exceed the enter levels (hysteresis)")


@dataclass(frozen=True)
class ThrustOnset:
    """A thrust as known when it is confirmed (its end still to come).

    onset_s : the thrust's onset (s, session time, dated back); detected_s :
    time of the row at which the rule was met (s); baseline_F_CN (N),
    baseline_tau_h (N m) : the quiet levels it was measured against.
    """

    onset_s: float
    detected_s: float
    baseline_F_CN: float
    baseline_tau_h: float


@dataclass(frozen=True)
class ThrustEvent:
    """One extensor thrust.

    Times in s (session time, as forces.csv's ``time``): ``onset_s``,
    ``detected_s`` (row at which the rule was met), ``peak_s`` (row of the
    largest seat-back load F_CN), ``end_s``, ``closed_s`` (row at which the
    end was known).  At the peak: ``peak_F_BN``, ``peak_F_CN`` (N) and
    ``peak_tau_h`` (N m), signs as forces.csv (tau_h < 0: hip extension), each
    with its 95 % band ``_lo``/``_hi`` at that row.  ``baseline_F_CN`` (N) and
    ``baseline_tau_h`` (N m): the quiet levels at the confirmation.
    ``complete``: False when the data ended before the rule's end was met
    (``end_s`` is then the start of the exit, or the last row).
    """

    onset_s: float
    detected_s: float
    peak_s: float
    end_s: float
    closed_s: float
    peak_F_BN: float
    peak_F_BN_lo: float
    peak_F_BN_hi: float
    peak_F_CN: float
    peak_F_CN_lo: float
    peak_F_CN_hi: float
    peak_tau_h: float
    peak_tau_h_lo: float
    peak_tau_h_hi: float
    baseline_F_CN: float
    baseline_tau_h: float
    complete: bool = True

    @property
    def duration_s(self) -> float:
        """end_s - onset_s (s)."""
        return self.end_s - self.onset_s


@dataclass(frozen=True)
class ThrustUpdate:
    """What :meth:`ThrustDetector.update` learnt from one block of n rows.

    onsets : thrusts confirmed in this block; events : thrusts whose end
    became known in this block (complete events); active : (n,) bool, a
    confirmed thrust is open after the row; onset_row, end_row : (n,) bool,
    the rows at which an onset / an end was reported; ready : (n,) bool, the
    baseline was established (False while warming up, and on rows without
    forces, which the rule skips).
    """

    onsets: tuple[ThrustOnset, ...]
    events: tuple[ThrustEvent, ...]
    active: np.ndarray
    onset_row: np.ndarray
    end_row: np.ndarray
    ready: np.ndarray


@dataclass(frozen=True)
class _Row:
    t: float
    e: np.ndarray           # (3,) cues in their straightening direction
    e_lo: np.ndarray        # (3,) their band edge on the baseline's side
    peak: np.ndarray        # (3, 3) value, lo, hi of F_BN, F_CN, tau_h


@dataclass
class _Open:
    """An open thrust: its onset, the peak so far, where its exit began."""

    onset: ThrustOnset
    peak: _Row
    exit_since: float | None = None


class _History:
    """The quiet rows of the last ``span_s`` (counted back from the newest):
    a growing ring of their cue values, with the robust baseline of them."""

    def __init__(self, span_s: float, floor: np.ndarray):
        self._span, self._floor = span_s, floor
        self._t = np.empty(256)
        self._e = np.empty((256, floor.size))
        self._head = self._tail = 0
        self._cached: tuple[np.ndarray, np.ndarray] | None = None

    def add(self, row: _Row) -> None:
        if self._tail == self._t.size:
            n = self._tail - self._head
            if 2 * n > self._t.size:
                self._t = np.resize(self._t, 2 * self._t.size)
                self._e = np.resize(self._e, (2 * self._e.shape[0], self._e.shape[1]))
            self._t[:n], self._e[:n] = self._t[self._head:self._tail], self._e[self._head:self._tail]
            self._head, self._tail = 0, n
        self._t[self._tail], self._e[self._tail] = row.t, row.e
        self._tail += 1
        while self._t[self._head] < row.t - self._span - _EPS_S:
            self._head += 1
        self._cached = None

    def span(self) -> float:
        """Time from the oldest to the newest quiet row (s); 0 when empty."""
        return float(self._t[self._tail - 1] - self._t[self._head]) if self._tail > self._head else 0.0

    def baseline(self) -> tuple[np.ndarray, np.ndarray]:
        """(level, spread) of each cue, (3,) each: median and 1.4826 MAD, floored."""
        if self._cached is None:
            e = self._e[self._head:self._tail]
            b = np.median(e, axis=0)
            s = np.maximum(1.4826 * np.median(np.abs(e - b), axis=0), self._floor)
            self._cached = (b, s)
        return self._cached


def _rows(t, x, lo, hi) -> tuple[np.ndarray, list[_Row | None]]:
    """Check a block and turn it into cue rows (None: a row without forces)."""
    t = np.asarray(t, float).reshape(-1)
    x = np.asarray(x, float)
    lo = x if lo is None else np.asarray(lo, float)
    hi = x if hi is None else np.asarray(hi, float)
    n = t.size
    for name, a in (("x", x), ("lo", lo), ("hi", hi)):
        if a.shape != (n, len(QUANTITIES)):
            raise ValueError(f"{name} must have shape ({n}, {len(QUANTITIES)}), not {a.shape}")
    e = x[:, _CUE_COL] * _CUE_SIGN
    e_lo = np.where(_CUE_SIGN > 0, lo[:, _CUE_COL], hi[:, _CUE_COL]) * _CUE_SIGN
    peak = np.stack([x[:, _PEAK_COL], lo[:, _PEAK_COL], hi[:, _PEAK_COL]], axis=2)
    ok = np.isfinite(t) & np.isfinite(x[:, _NEEDED]).all(1) & np.isfinite(lo[:, _NEEDED]).all(1) \
        & np.isfinite(hi[:, _NEEDED]).all(1)
    return t, [_Row(float(t[i]), e[i], e_lo[i], peak[i]) if ok[i] else None for i in range(n)]


class ThrustDetector:
    """Online extensor-thrust detector: feed it rows as they arrive.

    The offline :func:`detect_thrusts` is this detector fed the whole trial
    at once, so both give the same events on the same rows, whatever the
    block sizes.  The rule is the module's (seatforce.events.rule).

    Parameters
    ----------
    weight_N : float
        Body weight W (N) that the thresholds scale with: the modelled
        segments' mass times g (:func:`weight_of` of ``trial.config.body``).
    options : ThrustOptions
        Thresholds.

    Examples
    --------
    >>> det = ThrustDetector(weight_N=614.0)
    >>> up = det.update(t, x, lo, hi)          # doctest: +SKIP
    >>> up.onsets, up.events                    # doctest: +SKIP
    >>> events = det.finish()                   # doctest: +SKIP
    """

    def __init__(self, *, weight_N: float, options: ThrustOptions = ThrustOptions()):
        if not (np.isfinite(weight_N) and weight_N > 0):
            raise ValueError(f"weight_N must be a positive body weight in N, not {weight_N!r}")
        o = self._o = options
        self._enter = np.array([o.enter_F_CN, o.enter_hip]) * weight_N
        self._exit = np.array([o.exit_F_CN, o.exit_hip]) * weight_N
        self._hist = _History(o.baseline_s, np.full(len(CUES), o.spread_floor * weight_N))
        self._pending: deque[_Row] = deque()    # rows since a cue left its quiet range (onset candidates)
        self._runs: list[tuple[float, float] | None] = [None] * len(CUES)   # (first row out, last row in)
        self._calm_t = [-np.inf] * len(CUES)
        self._enter_since: float | None = None
        self._open: _Open | None = None
        self._warm = False
        self._guard_until = -np.inf
        self._last_end = -np.inf
        self._last_t = -np.inf
        self._events: list[ThrustEvent] = []

    @property
    def events(self) -> tuple[ThrustEvent, ...]:
        """The complete thrusts so far, in time order."""
        return tuple(self._events)

    @property
    def active(self) -> bool:
        """A confirmed thrust is open (its end not yet known)."""
        return self._open is not None

    def update(self, t, x, lo=None, hi=None) -> ThrustUpdate:
        """Feed a block of rows.

        Parameters
        ----------
        t : (n,) row times (s), increasing across calls.
        x, lo, hi : (n, 12) estimates and their central 95 % bands in the
            order of ``seatforce.QUANTITIES`` (N, N m); lo, hi None: no bands
            (the rule then runs on the point estimates).  Rows with a NaN in
            F_aN, F_BN, F_CN or tau_h (or their bands) are skipped.
        """
        t, rows = _rows(t, x, lo, hi)
        n = t.size
        flags = {k: np.zeros(n, bool) for k in ("active", "onset_row", "end_row", "ready")}
        onsets, events = [], []
        for i, r in enumerate(rows):
            if r is not None:
                if not r.t > self._last_t:
                    raise ValueError(f"row times must increase: {r.t!r} after {self._last_t!r}")
                self._last_t = r.t
                on, ev = self._step(r)
                flags["ready"][i] = self._warm
                if on is not None:
                    onsets.append(on)
                    flags["onset_row"][i] = True
                if ev is not None:
                    events.append(ev)
                    flags["end_row"][i] = True
            flags["active"][i] = self._open is not None
        return ThrustUpdate(tuple(onsets), tuple(events), **flags)

    def finish(self) -> tuple[ThrustEvent, ...]:
        """End of the data: an open thrust is closed as incomplete (its end
        the start of its exit, or the last row).  Returns all the events."""
        if self._open is not None:
            op = self._open
            end = op.exit_since if op.exit_since is not None else self._last_t
            self._close(end, self._last_t, complete=False)
        return self.events

    # -- one row -------------------------------------------------------------
    def _step(self, r: _Row):
        if not self._warm:
            self._hist.add(r)
            self._warm = self._hist.span() >= self._o.min_quiet_s - _EPS_S
            return None, None
        b, s = self._hist.baseline()
        ex, ex_lo = r.e - b, r.e_lo - b
        departed = (ex > self._o.depart_sigma * s) & (ex_lo > 0)
        for i, d in enumerate(departed):
            if not d:
                self._runs[i], self._calm_t[i] = None, r.t
            elif self._runs[i] is None:
                self._runs[i] = (r.t, self._calm_t[i])
        if self._open is not None:
            return None, self._step_open(r, ex)
        return self._step_quiet(r, ex_lo, departed, b), None

    def _straightened(self, ex_lo) -> bool:
        """The confirmation test of one row: the band-edge excesses of F_CN and
        of the hip extension torque, each in units of its enter level, average
        at least 1 and each is at least ``enter_each``."""
        z = ex_lo[[_I_FCN, _I_HIP]] / self._enter
        return bool(z.mean() >= 1.0 and z.min() >= self._o.enter_each)

    def _step_quiet(self, r: _Row, ex_lo, departed, b) -> ThrustOnset | None:
        enter = self._straightened(ex_lo)
        if not enter:
            self._enter_since = None
        elif self._enter_since is None:
            self._enter_since = r.t
        if enter and r.t - self._enter_since >= self._o.min_duration_s - _EPS_S:
            return self._confirm(r, b)
        if enter or departed.any():
            self._pending.append(r)
            while self._pending[0].t < r.t - self._o.max_lead_s - _EPS_S:
                self._pending.popleft()        # too old to be an onset
        else:
            self._pending.clear()              # a departure that came to nothing: not quiet either
            self._add_quiet(r)
        return None

    def _step_open(self, r: _Row, ex) -> ThrustEvent | None:
        op = self._open
        if r.peak[1, 0] > op.peak.peak[1, 0]:
            op.peak = r
        if not np.all(ex[[_I_FCN, _I_HIP]] < self._exit):
            op.exit_since = None
            return None
        if op.exit_since is None:
            op.exit_since = r.t
        if r.t - op.exit_since < self._o.min_gap_s - _EPS_S:
            return None
        return self._close(op.exit_since, r.t, complete=True)

    # -- bookkeeping ---------------------------------------------------------
    def _rise_start(self, i: int, run: tuple[float, float], r: _Row, b) -> float:
        """Where cue i's rise left its baseline: the line through the first two
        rows of its departure, followed back to the baseline (the rise of a
        load driven by an acceleration starts linearly), kept between the last
        row in the quiet range and the first row out of it."""
        start, calm = run
        pts = ([p for p in self._pending if p.t >= start] + [r])[:2]
        if len(pts) < 2:
            return start
        (t1, t2), (a1, a2) = (pts[0].t, pts[1].t), (pts[0].e[i] - b[i], pts[1].e[i] - b[i])
        if not a2 > a1 > 0:
            return start
        return min(max(t1 - a1 * (t2 - t1) / (a2 - a1), calm), start)

    def _confirm(self, r: _Row, b) -> ThrustOnset:
        lead = self._o.max_lead_s + _EPS_S
        starts = [self._rise_start(i, run, r, b) for i, run in enumerate(self._runs)
                  if run is not None and r.t - run[0] <= lead]
        onset_t = max(min(starts + [self._enter_since]), self._last_end)
        peak = r
        for p in self._pending:
            if p.t >= onset_t and p.peak[1, 0] > peak.peak[1, 0]:
                peak = p
        self._pending.clear()
        self._enter_since = None
        onset = ThrustOnset(onset_t, r.t, float(b[_I_FCN]), float(-b[_I_HIP]))
        self._open = _Open(onset, peak)
        return onset

    def _close(self, end: float, closed: float, *, complete: bool) -> ThrustEvent:
        op, pk = self._open, self._open.peak.peak
        ev = ThrustEvent(op.onset.onset_s, op.onset.detected_s, op.peak.t, end, closed,
                         *(float(v) for v in pk.reshape(-1)), op.onset.baseline_F_CN,
                         op.onset.baseline_tau_h, complete)
        self._events.append(ev)
        self._open = None
        self._last_end = end
        self._guard_until = end + self._o.guard_s
        return ev

    def _add_quiet(self, r: _Row) -> None:
        if r.t >= self._guard_until - _EPS_S:
            self._hist.add(r)


def detect_thrusts(t, x, lo=None, hi=None, *, weight_N: float,
                   options: ThrustOptions = ThrustOptions()) -> tuple[ThrustEvent, ...]:
    """Extensor thrusts of a whole trial (the rule of seatforce.events.rule).

    Parameters
    ----------
    t : (n,) row times (s), increasing.
    x, lo, hi : (n, 12) estimates and central 95 % bands, columns in the
        order of ``seatforce.QUANTITIES`` (N, N m; signs as forces.csv);
        lo, hi None: point estimates only.
    weight_N : body weight (N) the thresholds scale with.
    options : thresholds.

    Returns
    -------
    The thrusts in time order; one still open at the last row has
    ``complete=False``.

    Examples
    --------
    >>> import seatforce
    >>> from seatforce.events import detect_thrusts, weight_of
    >>> trial = seatforce.load_trial("examples/thrust")                       # doctest: +SKIP
    >>> ident = seatforce.identify(trial)                                     # doctest: +SKIP
    >>> detect_thrusts(ident.time, ident.x, ident.lo, ident.hi,
    ...                weight_N=weight_of(trial.config.body))                      # doctest: +SKIP
    """
    det = ThrustDetector(weight_N=weight_N, options=options)
    det.update(t, x, lo, hi)
    return det.finish()


def weight_of(body) -> float:
    """Body weight (N) the thresholds scale with: the three modelled segments'
    mass (``seatforce.model.Body``; feet excluded, as the chair carries
    them through the footrest anyway) times g."""
    from ..model.dynamics import G
    return float(np.sum(body.m) * G)
