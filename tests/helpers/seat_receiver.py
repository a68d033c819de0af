"""A seat controller's receiving side, as its own process: listens on a
python-can bus, decodes every frame of the seatforces DBC with cantools, and
writes one JSON line per frame (id, length, extended flag, the decoded
signals or the decoding error) to OUT once the bus has been quiet for IDLE
seconds after the first frame (or DEADLINE seconds have passed)."""
import json
import sys
import time

import can
import cantools

dbc, interface, channel, out, idle, deadline = sys.argv[1:4] + [sys.argv[4], float(sys.argv[5]), float(sys.argv[6])]
db = cantools.database.load_file(dbc)
ids = {m.frame_id: m for m in db.messages}
bus = can.Bus(interface=interface, channel=channel, fd=True)      # SeatForces are CAN FD frames
print("ready", flush=True)
frames, last, t_end = [], None, time.monotonic() + deadline
while time.monotonic() < t_end and (last is None or time.monotonic() - last < idle):
    msg = bus.recv(timeout=0.05)
    if msg is None:
        continue
    last = time.monotonic()
    rec = {"id": msg.arbitration_id, "dlc": len(msg.data), "ext": msg.is_extended_id, "fd": bool(msg.is_fd)}
    if msg.arbitration_id in ids and not msg.is_extended_id:
        try:
            rec["name"] = ids[msg.arbitration_id].name
            rec["sig"] = {k: (v if isinstance(v, (int, float)) else int(v.value))
                          for k, v in ids[msg.arbitration_id].decode(msg.data, decode_choices=False).items()}
        except Exception as exc:          # any decoding failure is a malformed frame for the test
            rec["error"] = repr(exc)
    frames.append(rec)
bus.shutdown()
with open(out, "w") as f:
    for rec in frames:
        f.write(json.dumps(rec) + "\n")
print(len(frames), flush=True)
