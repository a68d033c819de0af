"""The force plate's CAN log -> footrest force samples (FORMATS.md,
"forceplate.log"; the frames of ``forceplate.dbc``).

python-can reads the log (SocketCAN ``candump -L`` and the other formats it
knows: .asc, .blf, .csv, .trc, ...), cantools decodes ``FootrestForce`` on the
DBC.  Times come from the frame counter, not from the log's timestamps (they
jitter): sample slot k of the first frame's counter is time k / rate_hz.
A jump of the counter means lost samples, Status != 0 an invalid one: both are
missing values, counted, never filled.
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .config import ForcePlate
from ..errors import TrialError


MESSAGE = "FootrestForce"
COUNTER_MODULUS = 65536
_CANDUMP = re.compile(r"^\s*\((\d+(?:\.\d+)?)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#([0-9A-Fa-f]*)\s*$")


@dataclass(frozen=True)
class ForcePlateSamples:
    """t : (n,) s from the first frame; F_aN : (n,) N, NaN = lost or invalid;
    raw : (n,) counts (NaN = lost); status : (n,) (-1 = lost); counts of
    frames, lost and invalid samples, other frames ignored, repeated counters
    dropped (duplicates) and FootrestForce frames of the wrong length (malformed)."""

    t: np.ndarray
    F_aN: np.ndarray
    raw: np.ndarray
    status: np.ndarray
    frames: int
    lost: int
    invalid: int
    ignored: int
    duplicates: int
    malformed: int = 0
    signals: dict = field(default_factory=dict)   # DBC signal -> (n,) raw counts per slot ([forceplate] signals)


def default_dbc() -> Path:
    return Path(str(resources.files("seatforce") / "data" / "forceplate.dbc"))


SIGNALS = ("Counter", "RawStrain", "Status")


def dbc_path(fp: ForcePlate | None, trial_dir=None) -> Path:
    """The DBC a trial's [forceplate] names (relative to the trial), else the shipped one."""
    if fp is not None and fp.dbc:
        path = Path(fp.dbc)
        if not path.is_absolute() and trial_dir is not None:
            path = Path(trial_dir) / path
        return path
    return default_dbc()


def load_dbc(fp: ForcePlate | None, trial_dir=None):
    import cantools
    from .files import input_kind

    path = dbc_path(fp, trial_dir)
    why = input_kind(path)
    if why is not None:
        raise TrialError("[forceplate] dbc", f"{path}: {why}")
    try:
        db = cantools.database.load_file(str(path))
        msg = db.get_message_by_name(MESSAGE)
    except KeyError:
        raise TrialError(path, f"no message {MESSAGE}") from None
    except Exception as exc:   # cantools raises several parser errors
        raise TrialError(path, f"not a readable DBC file: {' '.join(str(exc).split())[:200]}") from None
    names = {sig.name for sig in msg.signals}
    missing = [n for n in SIGNALS if n not in names]
    if missing:
        raise TrialError(path, f"message {MESSAGE} has no signal {', '.join(missing)} "
                         f"(it needs {', '.join(SIGNALS)})")
    if fp is not None:
        signal_names(fp, msg, source=path)   # the mapping checked with the DBC, before anything is opened
    return msg


EFF_FLAG = 0x80000000
"""SocketCAN's extended-frame flag: an extended id is kept apart from the
standard id with the same digits (0x00000120 is not FootrestForce's 0x120)."""


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())[:160]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def read_messages(path) -> list:
    """Every data frame of a CAN log (python-can Messages, in log order);
    TrialError for a file python-can cannot read, naming the file (and the row
    for a candump -L log)."""
    import can
    from .files import require_file

    path = Path(path)
    require_file(path)
    if path.stat().st_size == 0:
        raise TrialError(path, "empty file (no CAN frames)")
    if path.suffix.lower() == ".log":
        # check the candump -L lines first: python-can's reader gives no line numbers
        with path.open("rb") as fh:
            for i, raw in enumerate(fh, 1):
                try:
                    line = raw.decode("utf-8")
                except UnicodeDecodeError:
                    line = None
                if line is None or "\0" in line:
                    raise TrialError(f"{path}: row {i}", "binary data, not a candump -L text log")
                if line.strip() and not _CANDUMP.match(line):
                    raise TrialError(f"{path}: row {i}", f"not a candump -L frame: {line.strip()[:60]!r}")
    failure = None
    with warnings.catch_warnings():
        # python-can's readers leave their file open when the constructor fails on a corrupt
        # header: it is closed, quietly, when the failed reader is freed here
        warnings.simplefilter("ignore", ResourceWarning)
        try:
            reader = can.LogReader(str(path))
        except ImportError as exc:
            failure = TrialError(path, f"python-can needs another package to read {path.suffix} logs: "
                                 f"{_one_line(exc)} (pip install asammdf for .mf4)")
        except Exception as exc:   # ValueError for an unknown suffix, parser errors for a corrupt header
            failure = TrialError(path, f"not a CAN log python-can reads: {_one_line(exc)}")
    if failure is not None:
        raise failure
    msgs = []
    try:
        for msg in reader:
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            msgs.append(msg)
    except Exception as exc:   # the readers raise assorted errors on corrupt files
        raise TrialError(path, f"cannot read the CAN log after {len(msgs)} frames: {_one_line(exc)}") from None
    finally:
        try:
            reader.stop()
        except Exception:
            pass
    return msgs


def _read_frames(path: Path):
    """(arbitration_id, data bytes) of every frame, in log order; an extended id
    carries :data:`EFF_FLAG`."""
    return [(m.arbitration_id | (EFF_FLAG if m.is_extended_id else 0), bytes(m.data)) for m in read_messages(path)]


EFF_FLAG = 0x80000000
"""SocketCAN's extended-frame flag, as a log reader may set it on an id:
an extended 0x00000120 is not FootrestForce's standard 0x120."""


class PlateDecoder:
    """Incremental decoder of FootrestForce frames into sample slots.

    Fed one frame at a time (:meth:`feed`: a whole log by
    :func:`decode_forceplate`, the bus by ``live``), so both count alike.
    Slot 0 is the first FootrestForce frame (time zero), slot k lies at
    k / rate_hz; a counter jump leaves the slots between missing (lost), a
    repeated counter is dropped (duplicate), Status != 0 is a missing value
    (invalid), a FootrestForce id with the wrong number of data bytes is
    malformed (counted, its slot stays missing), other ids are ignored.
    The slot arrays grow by doubling: feeding and reading a span cost the
    same however long the session has run.

    Parameters
    ----------
    message : the DBC's FootrestForce message (cantools).
    fp : [forceplate] of trial.toml (rate_hz, gain_N_per_count, offset_counts).
    """

    def __init__(self, message, fp: ForcePlate):
        self.msg = message
        self.fp = fp
        self._raw = np.full(1024, np.nan)
        self._status = np.full(1024, -1, np.int64)
        self._arrival = np.full(1024, -np.inf)
        self.slots = 0          # slots 0 .. slots - 1 exist
        self.frames = 0         # FootrestForce frames used
        self.invalid = 0
        self.malformed = 0
        self.duplicates = 0
        self.ignored = 0
        self._last_counter = None
        self.extra = signal_names(fp, message)      # further DBC signals mapped to quantities
        self._extra = {nm: np.full(1024, np.nan) for nm in self.extra}

    def _grow(self, n: int) -> None:
        cap = self._raw.size
        if n <= cap:
            return
        new = max(n, 2 * cap)
        for name, fill in (("_raw", np.nan), ("_status", -1), ("_arrival", -np.inf)):
            old = getattr(self, name)
            a = np.full(new, fill, old.dtype)
            a[:cap] = old
            setattr(self, name, a)
        for nm, old in self._extra.items():
            a = np.full(new, np.nan)
            a[:cap] = old
            self._extra[nm] = a

    def feed(self, arbitration_id: int, is_extended_id: bool, data: bytes, arrival: float = 0.0) -> str:
        """Take one frame; returns what it was: "sample", "duplicate",
        "malformed" or "ignored".  arrival : when it arrived (s, any clock)."""
        if is_extended_id or arbitration_id & EFF_FLAG:
            is_extended_id = True
            arbitration_id &= ~EFF_FLAG
        if arbitration_id != self.msg.frame_id or is_extended_id != bool(self.msg.is_extended_frame):
            self.ignored += 1
            return "ignored"
        if len(data) != self.msg.length:
            self.malformed += 1
            return "malformed"
        sig = self.msg.decode(bytes(data), decode_choices=False, scaling=False)
        c = int(sig["Counter"])
        if self._last_counter is None:
            slot = 0
        else:
            step = (c - self._last_counter) % COUNTER_MODULUS
            if step == 0:
                self.duplicates += 1
                return "duplicate"
            slot = self.slots - 1 + step
        self._last_counter = c
        self._grow(slot + 1)
        self._raw[slot] = float(sig["RawStrain"])
        self._status[slot] = int(sig["Status"])
        self._arrival[slot] = arrival
        for nm in self.extra:
            self._extra[nm][slot] = float(sig[nm])
        self.slots = slot + 1
        self.frames += 1
        if int(sig["Status"]) != 0:
            self.invalid += 1
        return "sample"

    @property
    def lost(self) -> int:
        """Slots between received frames that no frame filled (counter jumps)."""
        return self.slots - self.frames

    @property
    def t_last(self) -> float:
        """Time of the newest slot (s from time zero); -inf before the first frame."""
        return (self.slots - 1) / self.fp.rate_hz if self.slots else -np.inf

    def _slot_of(self, t: float) -> int:
        return int(np.floor(t * self.fp.rate_hz + 1e-9))

    def has_reached(self, t: float) -> bool:
        """Whether every slot up to time t (s) is known: received, or lost
        behind a later frame (the span up to t will not change)."""
        return self.slots - 1 >= self._slot_of(t)

    def arrival_at(self, t: float) -> float:
        """When the plate passed time t: the arrival of the first received slot
        at or after t (-inf if none yet)."""
        k = max(self._slot_of(t), 0)
        a = self._arrival[k:min(k + 64, self.slots)]
        ok = np.flatnonzero(a > -np.inf)
        return float(a[ok[0]]) if ok.size else -np.inf

    def _force(self, raw, status):
        F = self.fp.gain_N_per_count * (raw - self.fp.offset_counts)
        F[status != 0] = np.nan
        return F

    def _slots(self, t0: float, t1: float) -> tuple[int, int]:
        """The existing slots k0 <= k < k1 with t0 <= k / rate <= t1 (k1 >= k0)."""
        k0 = max(int(np.ceil(t0 * self.fp.rate_hz - 1e-9)), 0)
        return k0, max(min(self._slot_of(t1) + 1, self.slots), k0)

    def span(self, t0: float, t1: float):
        """Slots with t0 <= t <= t1: (t (m,), F_aN (m,) N, NaN = lost or
        invalid, newest arrival among the received ones or -inf)."""
        k0, k1 = self._slots(t0, t1)
        if k1 == k0:
            return np.empty(0), np.empty(0), -np.inf
        arr = self._arrival[k0:k1]
        return (np.arange(k0, k1) / self.fp.rate_hz, self._force(self._raw[k0:k1].copy(), self._status[k0:k1]),
                float(arr.max()))

    def span_mapped(self, t0: float, t1: float) -> dict[str, np.ndarray]:
        """The quantities ``[forceplate] signals`` maps, over the slots of
        :meth:`span` (t0..t1): each (m,) in its unit (N, N m for a torque), NaN =
        lost or invalid."""
        k0, k1 = self._slots(t0, t1)
        return _mapped(self.fp, {nm: a[k0:k1] for nm, a in self._extra.items()}, self._status[k0:k1])

    def samples(self) -> ForcePlateSamples:
        """Everything decoded so far, one value per slot."""
        n = self.slots
        st = self._status[:n].copy()
        return ForcePlateSamples(np.arange(n) / self.fp.rate_hz, self._force(self._raw[:n].copy(), st),
                                 self._raw[:n].copy(), st, self.frames, self.lost, self.invalid, self.ignored,
                                 self.duplicates, self.malformed,
                                 {nm: a[:n].copy() for nm, a in self._extra.items()})


def read_plate(path, fp: ForcePlate, *, trial_dir=None) -> PlateDecoder:
    """A :class:`PlateDecoder` fed every frame of a force-plate log, in log
    order.  A FootrestForce frame with the wrong number of data bytes in a
    file is refused, naming the frame."""
    path = Path(path)
    if not path.is_file():
        raise TrialError(path, "no such file")
    msg = load_dbc(fp, trial_dir)
    dec = PlateDecoder(msg, fp)
    for i, frame in enumerate(_read_frames(path), 1):
        aid, data = frame[0], frame[-1]
        ext = bool(frame[1]) if len(frame) == 3 else False
        if dec.feed(aid, ext, data) == "malformed":
            raise TrialError(f"{path}: frame {i}", f"{MESSAGE} with {len(data)} data bytes, expected {msg.length}")
    if dec.frames == 0:
        raise TrialError(path, f"no {MESSAGE} frame (id 0x{msg.frame_id:X})")
    return dec


def decode_forceplate(path, fp: ForcePlate, *, trial_dir=None) -> ForcePlateSamples:
    """Decode a force-plate log into one value per sample slot (:func:`read_plate`)."""
    return read_plate(path, fp, trial_dir=trial_dir).samples()


def signal_names(fp: ForcePlate, msg, *, source=None) -> tuple[str, ...]:
    """The DBC signals [forceplate] signals maps to quantities; each must exist in the
    message (``source``: the DBC file, named in the refusal)."""
    have = {s.name for s in msg.signals}
    of = f" of {source}" if source is not None else ""
    for m in fp.signals:
        if m.signal not in have:
            raise TrialError(f"[forceplate] signals.{m.quantity}",
                             f"no signal {m.signal!r} in message {MESSAGE}{of} (has {', '.join(sorted(have))})")
    return tuple(dict.fromkeys(m.signal for m in fp.signals))


def mapped_quantities(plate: ForcePlateSamples, fp: ForcePlate) -> dict[str, np.ndarray]:
    """Each mapped quantity per sample slot: gain_N_per_count * (signal - offset_counts),
    NaN where the sample is lost or invalid (Status != 0), as for F_aN."""
    return _mapped(fp, plate.signals, plate.status)


def _mapped(fp: ForcePlate, signals: dict, status) -> dict[str, np.ndarray]:
    """gain * (signal - offset) per mapped quantity, NaN where Status != 0 (or the slot is lost)."""
    out = {}
    for m in fp.signals:
        v = m.gain_N_per_count * (np.asarray(signals[m.signal], float) - m.offset_counts)
        v[np.asarray(status) != 0] = np.nan
        out[m.quantity] = v
    return out
