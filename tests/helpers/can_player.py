"""An independent CAN player for the live test: imports first, waits for a
line on stdin (the test sends it when `seatforce live` prints ready), waits the
LED's delay, then plays a candump -L log onto the bus at its own pace."""
import re
import sys
import time

import can

log, interface, channel, delay = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
line = re.compile(r"^\((\d+\.\d+)\)\s+\S+\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)")
frames = []
for text in open(log):
    m = line.match(text)
    if m:
        frames.append((float(m[1]), int(m[2], 16), bytes.fromhex(m[3])))
bus = can.Bus(interface=interface, channel=channel)
print("armed", flush=True)
sys.stdin.readline()
start = time.perf_counter() + delay
t0 = frames[0][0]
for ts, aid, data in frames:
    wait = start + (ts - t0) - time.perf_counter()
    if wait > 0:
        time.sleep(wait)
    bus.send(can.Message(arbitration_id=aid, data=data, is_extended_id=False))
bus.shutdown()
print("done", flush=True)
