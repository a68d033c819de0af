"""``seatforce replay``: play a recorded CAN log onto a bus at its own pace."""
from __future__ import annotations

import math
import time

from ..errors import TrialError



MAX_JUMP_S = 60.0
"""The largest time difference between consecutive frames of a log that
``replay`` plays (s, either way): a force-plate log sends a frame every
millisecond, so a longer silence (a 1e6 s timestamp jump) is a broken or
spliced log, not a pause worth waiting through."""


def check_timing(messages, where) -> None:
    """Refuse a log whose consecutive timestamps jump by more than MAX_JUMP_S
    (or are not finite), naming the first such frame (1-based)."""
    import numpy as np

    t = np.array([m.timestamp for m in messages], float)
    if not t.size:
        return
    with np.errstate(invalid="ignore", over="ignore"):
        bad = ~np.isfinite(t[1:] - t[:-1]) | (np.abs(np.diff(t)) > MAX_JUMP_S)
    if not np.isfinite(t[0]) or bad.any():
        k = 0 if not np.isfinite(t[0]) else int(np.flatnonzero(bad)[0]) + 1
        jump = "" if k == 0 else f" {t[k] - t[k - 1]:+.6g} s after the one before"
        raise TrialError(f"{where}: frame {k + 1}", f"timestamp {t[k]:.6f}{jump}: replay plays jumps of at most "
                         f"{MAX_JUMP_S:g} s (a broken or spliced log?)")


def replay_log(path, bus, *, speed: float = 1.0, delay_s: float = 0.0, stop=None) -> int:
    """Send every frame of a python-can readable log on ``bus``, keeping the
    log's own time differences (divided by ``speed``).  Returns frames sent."""
    import can
    from ..readers.forceplate import read_messages

    if not (math.isfinite(speed) and speed > 0):
        raise TrialError("--speed", f"must be a finite number > 0, got {speed}")
    if not (math.isfinite(delay_s) and delay_s >= 0):
        raise TrialError("--delay", f"must be a finite number >= 0, got {delay_s}")
    reader = read_messages(path)   # the whole log checked before the first frame goes out
    check_timing(reader, path)
    sent = 0
    t_start = time.perf_counter() + delay_s
    t0 = None
    try:
        for msg in reader:
            if stop is not None and stop.is_set():
                break
            if t0 is None:
                t0 = msg.timestamp
            due = t_start + (msg.timestamp - t0) / speed
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data,
                                 is_extended_id=msg.is_extended_id, timestamp=time.time()))
            sent += 1
    except can.CanError as exc:
        raise TrialError("bus", f"sending failed: {exc}") from None
    return sent
