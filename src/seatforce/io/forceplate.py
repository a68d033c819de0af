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
from .errors import TrialError

MESSAGE = "FootrestForce"
COUNTER_MODULUS = 65536
_CANDUMP = re.compile(r"^\s*\((\d+(?:\.\d+)?)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#([0-9A-Fa-f]*)\s*$")


@dataclass(frozen=True)
class ForcePlateSamples:
    """t : (n,) s from the first frame; F_aN : (n,) N, NaN = lost or invalid;
    raw : (n,) counts (NaN = lost); status : (n,) (-1 = lost); counts of
    frames, lost and invalid samples, other frames ignored."""

    t: np.ndarray
    F_aN: np.ndarray
    raw: np.ndarray
    status: np.ndarray
    frames: int
    lost: int
    invalid: int
    ignored: int
    duplicates: int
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
    from .atomic import input_kind
    path = dbc_path(fp, trial_dir)
    why = input_kind(path)
    if why is not None:
        raise TrialError(f"[forceplate] dbc", f"{path}: {why}")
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
    from .atomic import require_file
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


def decode_forceplate(path, fp: ForcePlate, *, trial_dir=None) -> ForcePlateSamples:
    """Decode a force-plate log into one value per sample slot."""
    path = Path(path)
    if not path.is_file():
        raise TrialError(path, "no such file")
    msg = load_dbc(fp, trial_dir)
    extra = signal_names(fp, msg)
    frames = _read_frames(path)
    counters, raws, stats = [], [], []
    extra_raw = {nm: [] for nm in extra}
    ignored = 0
    for i, (aid, data) in enumerate(frames, 1):
        if aid != msg.frame_id:
            ignored += 1
            continue
        if len(data) != msg.length:
            raise TrialError(f"{path}: frame {i}", f"{MESSAGE} with {len(data)} data bytes, expected {msg.length}")
        sig = msg.decode(data, decode_choices=False, scaling=False)
        counters.append(int(sig["Counter"])); raws.append(float(sig["RawStrain"])); stats.append(int(sig["Status"]))
        for nm in extra:
            extra_raw[nm].append(float(sig[nm]))
    if not counters:
        raise TrialError(path, f"no {MESSAGE} frame (id 0x{msg.frame_id:X})")
    c = np.asarray(counters, np.int64)
    step = np.diff(c) % COUNTER_MODULUS
    dup = step == 0
    slot = np.concatenate([[0], np.cumsum(step)])
    keep = np.concatenate([[True], ~dup])
    slot, raw, st = slot[keep], np.asarray(raws)[keep], np.asarray(stats)[keep]
    n = int(slot[-1]) + 1
    raw_all = np.full(n, np.nan); st_all = np.full(n, -1, np.int64)
    raw_all[slot] = raw; st_all[slot] = st
    F = fp.gain_N_per_count * (raw_all - fp.offset_counts)
    F[st_all != 0] = np.nan
    lost = int((st_all == -1).sum())
    invalid = int((st_all > 0).sum())
    signals = {}
    for nm, vals in extra_raw.items():
        signals[nm] = np.full(n, np.nan)
        signals[nm][slot] = np.asarray(vals)[keep]
    return ForcePlateSamples(np.arange(n) / fp.rate_hz, F, raw_all, st_all, int(keep.sum()), lost, invalid,
                             ignored, int(dup.sum()), signals)


def signal_names(fp: ForcePlate, msg) -> tuple[str, ...]:
    """The DBC signals [forceplate] signals maps to quantities; each must exist in the message."""
    have = {s.name for s in msg.signals}
    for m in fp.signals:
        if m.signal not in have:
            raise TrialError(f"[forceplate] signals.{m.quantity}",
                             f"no signal {m.signal!r} in message {MESSAGE} (has {', '.join(sorted(have))})")
    return tuple(dict.fromkeys(m.signal for m in fp.signals))


def mapped_quantities(plate: ForcePlateSamples, fp: ForcePlate) -> dict[str, np.ndarray]:
    """Each mapped quantity per sample slot: gain_N_per_count * (signal - offset_counts),
    NaN where the sample is lost or invalid (Status != 0), as for F_aN."""
    out = {}
    for m in fp.signals:
        v = m.gain_N_per_count * (plate.signals[m.signal] - m.offset_counts)
        v[plate.status != 0] = np.nan
        out[m.quantity] = v
    return out
