"""``seatforce replay``: play a recorded CAN log onto a bus at its own pace."""
from __future__ import annotations

import time
from pathlib import Path

from ..io.errors import TrialError


def replay_log(path, bus, *, speed: float = 1.0, delay_s: float = 0.0, stop=None) -> int:
    """Send every frame of a python-can readable log on ``bus``, keeping the
    log's own time differences (divided by ``speed``).  Returns frames sent."""
    import can
    path = Path(path)
    if not path.is_file():
        raise TrialError(path, "no such file")
    try:
        reader = can.LogReader(str(path))
    except ValueError as exc:
        raise TrialError(path, f"not a CAN log python-can reads: {exc}") from None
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
        raise TrialError(f"bus", f"sending failed: {exc}") from None
    finally:
        try:
            reader.stop()
        except Exception:
            pass
    return sent
