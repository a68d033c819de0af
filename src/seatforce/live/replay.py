"""``seatforce replay``: play a recorded CAN log onto a bus at its own pace."""
from __future__ import annotations

import math
import time

from ..errors import TrialError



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
