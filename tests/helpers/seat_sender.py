"""A live session's publishing side, as its own process: rows from an .npz
(t, x, lo, hi, status, weight_N) fed in blocks to the thrust detector and the
SeatPublisher on a python-can bus, one block every PACE seconds.  Prints
"publishing" before the first block and the publisher's counts (JSON) at the
end."""
import json
import sys
import time

import numpy as np

from seatforce.events import ThrustDetector
from seatforce.live.publish import SeatPublisher, open_bus

rows, interface, channel, block, pace = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
d = np.load(rows)
t, x, lo, hi, status = d["t"], d["x"], d["lo"], d["hi"], d["status"]
bus = open_bus(interface, channel)
pub = SeatPublisher(bus, say=lambda line: print(line, file=sys.stderr, flush=True))
det = ThrustDetector(weight_N=float(d["weight_N"]))
print("publishing", flush=True)
start = time.perf_counter()
for k, i in enumerate(range(0, t.size, block)):
    s = slice(i, i + block)
    up = det.update(t[s], x[s], lo[s], hi[s])
    pub.publish(t[s], x[s], lo[s], hi[s], status=status[s], events=up)
    wait = start + (k + 1) * pace - time.perf_counter()
    if wait > 0:
        time.sleep(wait)
st = pub.stats
print(json.dumps({"frames": st.frames, "clipped": st.clipped, "send_errors": st.send_errors,
                  "events": [e.onset_s for e in det.finish()]}), flush=True)
bus.shutdown()
