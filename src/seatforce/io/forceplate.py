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


def load_dbc(fp: ForcePlate | None, trial_dir=None):
    import cantools
    path = default_dbc()
    if fp is not None and fp.dbc:
        path = Path(fp.dbc)
        if not path.is_absolute() and trial_dir is not None:
            path = Path(trial_dir) / path
    if not path.is_file():
        raise TrialError(f"[forceplate] dbc", f"no such file {path}")
    try:
        db = cantools.database.load_file(str(path))
        return db.get_message_by_name(MESSAGE)
    except KeyError:
        raise TrialError(path, f"no message {MESSAGE}") from None
    except Exception as exc:   # cantools raises several parser errors
        raise TrialError(path, f"not a readable DBC file: {exc}") from None


def _read_frames(path: Path):
    """(arbitration_id, data bytes) of every frame, in log order."""
    import can
    if path.suffix.lower() == ".log":
        # check the candump -L lines first: python-can's reader gives no line numbers
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            for i, line in enumerate(fh, 1):
                if line.strip() and not _CANDUMP.match(line):
                    raise TrialError(f"{path}: row {i}", f"not a candump -L frame: {line.strip()[:60]!r}")
    try:
        reader = can.LogReader(str(path))
    except ValueError as exc:
        raise TrialError(path, f"not a CAN log python-can reads: {exc}") from None
    frames = []
    try:
        for msg in reader:
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            frames.append((msg.arbitration_id, bytes(msg.data)))
    except Exception as exc:   # the readers raise assorted errors on corrupt files
        raise TrialError(path, f"cannot read the CAN log: {exc}") from None
    finally:
        try:
            reader.stop()
        except Exception:
            pass
    return frames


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
