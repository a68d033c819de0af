"""The forces on the CAN bus, for a seat controller (``seatforce/data/seatforces.dbc``).

Per row with forces one ``SeatForces`` frame (its full session time in ms,
F_BN, F_CN, tau_k, tau_h) and one ``SeatForceBands`` frame (their 95 % band
half-widths), both CAN FD frames of 16 bytes; a classic ``SeatStatus``
frame per row without forces, per row at which a thrust's onset or end
became known, on the first row and at least once a second (sent before the
row's other frames).  Frames are
encoded with cantools from the shipped DBC and sent with python-can's
``bus.send``; every frame of a row is built before the first is sent, and
only from a row whose values are all there (a CAN frame is atomic: it
arrives whole or not at all).  Values outside a signal's range are clipped
to it and counted, never wrapped.  docs/raw_and_live.md, "Forces on the CAN
bus", is the receiver's side.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..quantities import QUANTITIES

ROW_FORCES, ROW_SKIPPED, ROW_UNSOLVED, ROW_MISSING = 0, 1, 2, 3
"""SeatStatus.RowState: forces published; estimation skipped (the machine
could not keep up); unsolved (no trustworthy solve); missing (no estimate for
another reason, e.g. a value not finite)."""
PUBLISHED = ("F_BN", "F_CN", "tau_k", "tau_h")
"""The quantities of SeatForces (and, as ``<name>_hw``, of SeatForceBands)."""
_COLS = np.array([QUANTITIES.index(q) for q in PUBLISHED])
MESSAGES = ("SeatForces", "SeatForceBands", "SeatStatus")


def default_dbc() -> Path:
    """The DBC shipped with seatforce: ``seatforce/data/seatforces.dbc``."""
    return Path(str(resources.files("seatforce") / "data" / "seatforces.dbc"))


def open_bus(interface: str, channel: str, **kwargs):
    """A python-can bus for the seat's frames, opened with CAN FD enabled
    (``fd=True``: socketcan refuses a frame longer than 8 bytes on a bus
    opened without it; udp_multicast and virtual carry FD frames anyway).
    A receiver opens its bus the same way."""
    import can
    return can.Bus(interface=interface, channel=channel, fd=True, **kwargs)


@dataclass(frozen=True)
class PublishStats:
    """What a :class:`SeatPublisher` has done so far.

    rows : rows given; frames : frames sent per message name; clipped :
    values sent clipped to their signal's range, per signal
    (``"SeatForces.F_BN"``...); bands_missing : rows with forces but no
    finite bands (no SeatForceBands frame); send_errors : frames the bus
    refused (python-can ``CanError``; their counters still advanced, so the
    receiver sees them as lost).
    """

    rows: int
    frames: dict[str, int]
    clipped: dict[str, int]
    bands_missing: int
    send_errors: int


@dataclass(frozen=True)
class _RowFlags:
    """What a row's SeatStatus says about thrusts."""

    active: bool = False
    onset: bool = False
    end: bool = False
    age_s: float = 0.0


class SeatPublisher:
    """Sends the rows of a live session to the bus as the DBC's frames.

    Parameters
    ----------
    bus : python-can ``BusABC`` (anything with ``send(msg, timeout)``).
    dbc : path of the DBC; None: :func:`default_dbc`.
    status_every_s : a SeatStatus frame at least this often (row time, s):
        the session's heartbeat (a receiver that hears none for longer knows
        the estimator has stopped).
    send_timeout_s : ``bus.send``'s timeout (s); a frame it refuses is counted.
    say : callable taking one line (a warning), e.g. the session's stderr
        printer; told the first time a signal is clipped or a send fails.
    """

    def __init__(self, bus, *, dbc=None, status_every_s: float = 1.0, send_timeout_s: float = 0.005,
                 say=None):
        import cantools
        path = str(dbc or default_dbc())
        db = cantools.database.load_file(path, strict=True)
        names = {m.name for m in db.messages}
        if not set(MESSAGES) <= names:
            raise ValueError(f"{path}: no message {', '.join(sorted(set(MESSAGES) - names))}")
        self._msgs = {m: db.get_message_by_name(m) for m in MESSAGES}
        for m in self._msgs.values():
            if m.is_extended_frame:
                raise ValueError(f"{path}: {m.name} must be a standard (11-bit id) frame")
        if self._msgs["SeatStatus"].length != 8 or self._msgs["SeatStatus"].is_fd:
            raise ValueError(f"{path}: SeatStatus must be a classic frame of 8 bytes")
        for m in ("SeatForces", "SeatForceBands"):
            if self._msgs[m].get_signal_by_name("TimeMs").length < 32:
                raise ValueError(f"{path}: {m}.TimeMs must carry the full time (32 bits)")
        if not status_every_s > 0:
            raise ValueError(f"status_every_s must be positive, not {status_every_s!r}")
        self._modulus = {m: 1 << self._msgs[m].get_signal_by_name("Counter").length for m in MESSAGES}
        self._bus, self._every, self._timeout = bus, float(status_every_s), float(send_timeout_s)
        self._say = say if say is not None else (lambda line: None)
        self._counter = dict.fromkeys(MESSAGES, 0)
        self._frames = dict.fromkeys(MESSAGES, 0)
        self._clipped: dict[str, int] = {}
        self._rows = self._bands_missing = self._send_errors = 0
        self._thrusts = 0
        self._last_status = -np.inf

    @property
    def stats(self) -> PublishStats:
        """Counts so far (:class:`PublishStats`)."""
        return PublishStats(self._rows, dict(self._frames), dict(self._clipped), self._bands_missing,
                            self._send_errors)

    def publish(self, t, x, lo=None, hi=None, *, status=None, events=None) -> int:
        """Send the frames of a block of rows; returns the number of frames sent.

        Parameters
        ----------
        t : (n,) session times of the rows (s).
        x, lo, hi : (n, 12) estimates and their central 95 % bands, columns in
            ``seatforce.QUANTITIES`` order (N, N m, signs as forces.csv); lo,
            hi None: no SeatForceBands frames.
        status : (n,) RowState codes (:data:`ROW_FORCES`, :data:`ROW_SKIPPED`,
            :data:`ROW_UNSOLVED`, :data:`ROW_MISSING`); None: forces where the
            four published values are finite.  A row said to have forces whose
            values are not all finite is sent as ``missing``.
        events : the :class:`seatforce.events.ThrustUpdate` of the same rows
            (thrust onset, end and active flags), or None.
        """
        t = np.asarray(t, float).reshape(-1)
        x = np.asarray(x, float)
        n = t.size
        if x.shape != (n, len(QUANTITIES)):
            raise ValueError(f"x must have shape ({n}, {len(QUANTITIES)}), not {x.shape}")
        vals = x[:, _COLS]
        hw = None
        if lo is not None and hi is not None:
            lo, hi = np.asarray(lo, float), np.asarray(hi, float)
            if lo.shape != x.shape or hi.shape != x.shape:
                raise ValueError(f"lo and hi must have x's shape {x.shape}, not {lo.shape} and {hi.shape}")
            hw = (hi[:, _COLS] - lo[:, _COLS]) / 2
        state = self._states(vals, status, n)
        flags = _flags(events, t, n)
        sent = 0
        for i in range(n):
            frames = self._row_frames(float(t[i]), vals[i], None if hw is None else hw[i], state[i], flags[i])
            sent += self._send(frames)
        return sent

    # -- one row ---------------------------------------------------------------
    def _states(self, vals, status, n) -> np.ndarray:
        ok = np.isfinite(vals).all(1)
        if status is None:
            return np.where(ok, ROW_FORCES, ROW_MISSING)
        st = np.asarray(status, int).reshape(-1)
        if st.shape != (n,) or not np.isin(st, (ROW_FORCES, ROW_SKIPPED, ROW_UNSOLVED, ROW_MISSING)).all():
            raise ValueError(f"status must be {n} RowState codes 0-3")
        return np.where((st == ROW_FORCES) & ~ok, ROW_MISSING, st)

    def _row_frames(self, t: float, vals, hw, state: int, fl: _RowFlags) -> list:
        """Every frame of one row, encoded (the row's frames are built before any is sent)."""
        self._rows += 1
        ms = round(t * 1000.0)
        frames = []
        if fl.onset:
            self._thrusts += 1
        if state != ROW_FORCES or fl.onset or fl.end or t - self._last_status >= self._every - 1e-9:
            # first, so that a receiver has the full time before the row's SeatForces
            frames.append(self._encode("SeatStatus", {
                "TimeMs": ms, "RowState": state, "ThrustActive": int(fl.active), "ThrustOnset": int(fl.onset),
                "ThrustEnd": int(fl.end), "Reserved": 0, "ThrustCount": self._thrusts % 256,
                "EventAgeMs": round(1000.0 * fl.age_s) if (fl.onset or fl.end) else 0}))
            self._last_status = t
        if state == ROW_FORCES:
            frames.append(self._encode("SeatForces", {"TimeMs": ms, **dict(zip(PUBLISHED, vals))}))
            if hw is not None and np.isfinite(hw).all():
                frames.append(self._encode("SeatForceBands",
                                           {"TimeMs": ms, **{f"{q}_hw": v for q, v in zip(PUBLISHED, hw)}}))
            else:
                self._bands_missing += 1
        return frames

    def _encode(self, name: str, data: dict) -> tuple[int, bytes, str, bool]:
        """One frame: the message's Counter (then advanced, wrapping at its
        modulus) and the values, each clipped to its signal's range."""
        msg = self._msgs[name]
        data = {"Counter": self._counter[name], **data}
        out = {sig.name: self._clip(name, sig, float(data[sig.name])) for sig in msg.signals}
        self._counter[name] = (self._counter[name] + 1) % self._modulus[name]
        # in range by construction: cantools' own range check (strict) would only cost time
        return msg.frame_id, msg.encode(out, scaling=True, strict=False), name, bool(msg.is_fd)

    def _clip(self, name: str, sig, value: float) -> float:
        v = min(max(value, sig.minimum), sig.maximum)
        if v != value:
            key = f"{name}.{sig.name}"
            self._clipped[key] = self._clipped.get(key, 0) + 1
            if self._clipped[key] == 1:
                self._say(f"warning: {key} = {value:g} {sig.unit or ''} is outside the frame's range "
                          f"[{sig.minimum:g}, {sig.maximum:g}]: sent as {v:g} (clipped; counted)")
        return v

    def _send(self, frames) -> int:
        import can
        sent = 0
        for frame_id, data, name, fd in frames:
            try:
                self._bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=fd,
                                           bitrate_switch=fd), timeout=self._timeout)
            except can.CanError as exc:
                self._send_errors += 1
                if self._send_errors == 1:
                    self._say(f"warning: the seat bus refused a {name} frame ({exc}); counted, the session goes on")
                continue
            self._frames[name] += 1
            sent += 1
        return sent


def _flags(events, t, n) -> list[_RowFlags]:
    """Per row: thrust active, onset / end reported here, and how long ago it was (s)."""
    if events is None:
        return [_RowFlags()] * n
    if events.active.shape != (n,):
        raise ValueError(f"events must be the ThrustUpdate of these {n} rows")
    onsets, ends = iter(events.onsets), iter(events.events)
    out = []
    for i in range(n):
        age = 0.0
        if events.onset_row[i]:
            age = t[i] - next(onsets).onset_s
        if events.end_row[i]:
            age = t[i] - next(ends).end_s
        out.append(_RowFlags(bool(events.active[i]), bool(events.onset_row[i]), bool(events.end_row[i]), age))
    return out
