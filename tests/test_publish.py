"""The forces on the CAN bus: the shipped DBC (SeatForces and SeatForceBands
CAN FD frames of 16 bytes carrying the row's full time, SeatStatus classic),
and a receiver decoding it with cantools gets one SeatForces (and SeatForceBands) frame per row with forces,
equal to the row within the DBC's rounding, a SeatStatus per row without
forces and per thrust event, continuous counters; values out of range
clipped and counted, never wrapped; no frame from a partial row.  In one
process on python-can's virtual bus, then sender and receiver as separate
processes on udp_multicast (inside a private network namespace), the sender
also killed with SIGKILL at a random moment: every frame received decodes."""
import json
import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
from helpers.netns import loopback_namespace
import pytest

import seatforce
from seatforce import QUANTITIES
from seatforce.events import ThrustDetector, weight_of
from seatforce.live.publish import (PUBLISHED, ROW_FORCES, ROW_MISSING, ROW_SKIPPED, ROW_UNSOLVED, SeatPublisher,
                                    default_dbc)
from seatforce.sim import SimOptions, simulate

can = pytest.importorskip("can")
cantools = pytest.importorskip("cantools")
HELPERS = Path(__file__).parent / "helpers"
FORCEPLATE_DBC = Path(__file__).resolve().parents[1] / "src" / "seatforce" / "data" / "forceplate.dbc"
SCALE = {"F_BN": 0.1, "F_CN": 0.1, "tau_k": 0.02, "tau_h": 0.02}


def session_rows(seed=0, duration=12.0):
    """A live session's rows: a simulated trial's truth with noise and 95 %
    bands (t, x, lo, hi), some rows skipped and some unsolved (no forces),
    their RowState codes, and the body weight."""
    opts = SimOptions(kind="long", seed=seed, duration=duration)
    sim = simulate(opts)
    rng = np.random.default_rng(seed)
    x = np.stack([sim.truth[q] for q in QUANTITIES], 1) + rng.normal(0, 3.0, (sim.t_frames.size, 12))
    w = np.where([q.startswith("tau") for q in QUANTITIES], 10.0, 25.0) * rng.uniform(0.5, 1.5, x.shape)
    lo, hi = x - w, x + w
    status = np.full(x.shape[0], ROW_FORCES)
    status[100:104], status[300:302] = ROW_SKIPPED, ROW_UNSOLVED
    for a in (x, lo, hi):
        a[status != ROW_FORCES] = np.nan
    return sim.truth["time"], x, lo, hi, status, weight_of(opts.body)


def decode(frames, db):
    """Decoded frames by message name, in order (every frame carries its row's full TimeMs)."""
    out = {m.name: [] for m in db.messages}
    for name, sig in frames:
        sig = dict(sig)
        sig["time_ms"] = sig["TimeMs"]
        out[name].append(sig)
    return out


def check_session(dec, t, x, lo, hi, status, *, complete=True):
    """Every received frame equals its row; counters continuous; returns the
    fraction of rows with forces whose SeatForces frame arrived."""
    for name, recs in dec.items():
        c = np.array([r["Counter"] for r in recs])
        wrap = 16 if name == "SeatStatus" else 256
        assert (np.diff(c) % wrap == 1).all(), f"{name} counter not continuous"
        assert c.size == 0 or c[0] == 0
    ms = np.round(t * 1000).astype(int)
    row = {m: i for i, m in enumerate(ms)}
    got = np.zeros(t.size, bool)
    for r in dec["SeatForces"]:
        i = row[r["time_ms"]]
        assert status[i] == ROW_FORCES and not got[i]
        got[i] = True
        for q in PUBLISHED:
            assert abs(r[q] - x[i, QUANTITIES.index(q)]) <= SCALE[q] / 2 + 1e-9, (q, r[q], x[i])
    for r in dec["SeatForceBands"]:
        i = row[r["time_ms"]]
        for q in PUBLISHED:
            k = QUANTITIES.index(q)
            assert abs(r[f"{q}_hw"] - (hi[i, k] - lo[i, k]) / 2) <= SCALE[q] / 2 + 1e-9
    states = {row[r["TimeMs"]]: r["RowState"] for r in dec["SeatStatus"]}
    for i in np.flatnonzero(status != ROW_FORCES):
        if complete or i < max(states, default=-1):
            assert states[i] == status[i]
    with_forces = status == ROW_FORCES
    if complete:
        assert len(dec["SeatForceBands"]) == len(dec["SeatForces"]) == with_forces.sum()
    return got[with_forces].mean()


def test_the_shipped_dbc():
    db = cantools.database.load_file(str(default_dbc()), strict=True)
    plate = cantools.database.load_file(str(FORCEPLATE_DBC))
    ids = {m.frame_id for m in db.messages}
    assert ids == {0x300, 0x301, 0x302} and not ids & {m.frame_id for m in plate.messages}
    assert min(ids) > 0x120                       # the force plate's frames keep the bus's priority
    for m in db.messages:
        assert not m.is_extended_frame and m.frame_id < 0x800
        assert all(s.byte_order == "little_endian" for s in m.signals)
        # the row's full session time in every frame (FORMATS.md: TimeMs = round(time x 1000))
        assert m.get_signal_by_name("TimeMs").length == 32 and m.get_signal_by_name("TimeMs").start % 8 == 0
    st = db.get_message_by_name("SeatStatus")
    assert st.length == 8 and not st.is_fd and st.get_signal_by_name("Counter").length == 4
    for name in ("SeatForces", "SeatForceBands"):
        m = db.get_message_by_name(name)
        assert m.is_fd and m.length == 16 and m.get_signal_by_name("Counter").length == 8
    f = db.get_message_by_name("SeatForces")
    assert [s.name for s in f.signals] == ["Counter", "TimeMs", "F_BN", "F_CN", "tau_k", "tau_h"]
    for q in PUBLISHED:
        s = f.get_signal_by_name(q)
        assert s.scale == SCALE[q] and s.scale <= (0.5 if q.startswith("F") else 0.1)
        # any plausible seated load: 6500 N on seat and back (x 6 a 100 kg person's weight), 650 N m at the joints
        assert (s.minimum, s.maximum) == ((0.0, 6553.5) if q.startswith("F") else (-655.36, 655.34))
    # cantools encodes and decodes them: the largest time and the range ends survive
    sig = {"Counter": 255, "TimeMs": 2**32 - 1, "F_BN": 6553.5, "F_CN": 0.0, "tau_k": -655.36, "tau_h": 655.34}
    back = f.decode(f.encode(sig))
    assert len(f.encode(sig)) == 16 and all(abs(back[k] - v) < 1e-6 for k, v in sig.items())


def _virtual_session(rows, blocks, **kw):
    t, x, lo, hi, status, W = rows
    ch = f"seat-{uuid.uuid4().hex[:8]}"
    tx, rx = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    db = cantools.database.load_file(str(default_dbc()))
    pub, det = SeatPublisher(tx, **kw), ThrustDetector(weight_N=W)
    updates, frames = [], []
    try:
        i = 0
        for n in blocks:
            s = slice(i, i + n)
            updates.append((s, det.update(t[s], x[s], lo[s], hi[s])))
            pub.publish(t[s], x[s], lo[s], hi[s], status=status[s], events=updates[-1][1])
            while (m := rx.recv(0)) is not None:
                frames.append((db.get_message_by_frame_id(m.arbitration_id).name,
                               db.decode_message(m.arbitration_id, m.data, decode_choices=False)))
            i += n
    finally:
        tx.shutdown()
        rx.shutdown()
    return decode(frames, db), pub, det, updates


def test_virtual_bus_round_trip_with_thrust_events():
    rows = session_rows()
    t = rows[0]
    blocks = np.random.default_rng(3).integers(1, 9, t.size)
    dec, pub, det, _ = _virtual_session(rows, blocks)
    assert check_session(dec, *rows[:5]) == 1.0
    st = pub.stats
    assert st.frames["SeatForces"] == st.frames["SeatForceBands"] == (rows[4] == ROW_FORCES).sum()
    assert st.clipped == {} and st.send_errors == 0 and st.rows == t.size
    # thrust events: one status at each confirmation and each end, at that row, with how long ago
    events = det.finish()
    assert len(events) >= 2
    ms = np.round(t * 1000).astype(int)
    onsets = [r for r in dec["SeatStatus"] if r["ThrustOnset"]]
    ends = [r for r in dec["SeatStatus"] if r["ThrustEnd"]]
    assert [r["TimeMs"] for r in onsets] == [round(e.detected_s * 1000) for e in events]
    assert [r["TimeMs"] for r in ends] == [round(e.closed_s * 1000) for e in events if e.complete]
    for r, e in zip(onsets, events):
        assert abs(r["EventAgeMs"] - 1000 * (e.detected_s - e.onset_s)) <= 1 and r["ThrustActive"] == 1
    assert [r["ThrustCount"] for r in onsets] == list(range(1, len(events) + 1))
    # at least one status a second: the full time for unwrapping
    gaps = np.diff([r["TimeMs"] for r in dec["SeatStatus"]])
    assert gaps.max() <= 1000 + 1000 / 60 and ms[0] == dec["SeatStatus"][0]["TimeMs"]


class _Say(list):
    def __call__(self, line):
        self.append(line)


def test_out_of_range_values_are_clipped_and_counted_never_wrapped():
    t = np.arange(4) / 60.0
    x = np.zeros((4, 12))
    k = {q: QUANTITIES.index(q) for q in PUBLISHED}
    x[0, k["F_BN"]], x[1, k["F_CN"]], x[2, k["tau_k"]], x[3, k["tau_h"]] = 9000.0, -12.0, 700.0, -1e4
    x[1, k["F_BN"]] = 7000.0
    say = _Say()
    dec, pub, _, _ = _virtual_session((t, x, x - 1.0, x + 1.0, np.zeros(4, int), 600.0), [4], say=say)
    f = dec["SeatForces"]
    assert [r["F_BN"] for r in f] == [6553.5, 6553.5, 0.0, 0.0]
    assert f[1]["F_CN"] == 0.0 and f[2]["tau_k"] == pytest.approx(655.34) and f[3]["tau_h"] == pytest.approx(-655.36)
    assert pub.stats.clipped == {"SeatForces.F_BN": 2, "SeatForces.F_CN": 1, "SeatForces.tau_k": 1,
                                 "SeatForces.tau_h": 1}
    assert len(say) == 4 and all("clipped" in s for s in say)      # said once per signal


def test_no_frame_from_a_partial_row():
    t = np.arange(5) / 60.0
    x = np.full((5, 12), 10.0)
    lo, hi = x - 2.0, x + 2.0
    x[1, QUANTITIES.index("tau_h")] = np.nan        # a partial row: no SeatForces, status "missing"
    hi[2, QUANTITIES.index("F_CN")] = np.nan        # forces but a partial band: no SeatForceBands
    dec, pub, _, _ = _virtual_session((t, x, lo, hi, np.zeros(5, int), 600.0), [5])
    times = [r["time_ms"] for r in dec["SeatForces"]]
    assert times == [0, 33, 50, 67] and [r["time_ms"] for r in dec["SeatForceBands"]] == [0, 50, 67]
    assert [(r["TimeMs"], r["RowState"]) for r in dec["SeatStatus"]] == [(0, ROW_FORCES), (17, ROW_MISSING)]
    assert pub.stats.bands_missing == 1


class _FlakyBus:
    """A bus that refuses every third frame (a full transmit queue)."""

    def __init__(self):
        self.sent, self.n = [], 0

    def send(self, msg, timeout=None):
        self.n += 1
        if self.n % 3 == 0:
            raise can.CanOperationError("transmit buffer full")
        self.sent.append(msg)


def test_refused_frames_are_counted_and_seen_as_lost():
    bus, say = _FlakyBus(), _Say()
    pub = SeatPublisher(bus, say=say)
    t = np.arange(30) / 60.0
    x = np.full((30, 12), 50.0)
    pub.publish(t, x, x - 1, x + 1)
    st = pub.stats
    assert st.send_errors == bus.n // 3 and sum(st.frames.values()) == len(bus.sent) == bus.n - st.send_errors
    assert len(say) == 1 and "refused" in say[0]
    db = cantools.database.load_file(str(default_dbc()))
    c = [db.decode_message(m.arbitration_id, m.data)["Counter"] for m in bus.sent if m.arbitration_id == 0x301]
    assert len(c) < 30 and (np.diff(c) % 256 >= 1).all() and (np.diff(c) % 256 > 1).any()   # the gaps show


def test_bad_inputs():
    pub = SeatPublisher(_FlakyBus())
    with pytest.raises(ValueError, match="shape"):
        pub.publish(np.zeros(2), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="RowState"):
        pub.publish(np.zeros(2), np.zeros((2, 12)), status=np.array([0, 7]))
    with pytest.raises(ValueError, match="no message SeatForceBands, SeatForces, SeatStatus"):
        SeatPublisher(_FlakyBus(), dbc=FORCEPLATE_DBC)


# -- separate processes on udp_multicast ---------------------------------------------

def _netns():
    return loopback_namespace("seatpub")


@pytest.fixture
def netns():
    pytest.importorskip("msgpack")
    ns = _netns()
    if ns is None:
        pytest.skip("no network namespace here (needs root and iproute2)")
    yield ns
    subprocess.run(["ip", "netns", "del", ns], capture_output=True)


CHANNEL = "239.74.163.2"


def _processes(ns, rows, tmp_path, *, block=4, pace=1 / 60):
    """Start the receiver, wait for it, start the sender; both in namespace ns."""
    t, x, lo, hi, status, W = rows
    np.savez(tmp_path / "rows.npz", t=t, x=x, lo=lo, hi=hi, status=status, weight_N=W)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(seatforce.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")])}
    run = ["ip", "netns", "exec", ns, sys.executable]
    rx = subprocess.Popen(run + [str(HELPERS / "seat_receiver.py"), str(default_dbc()), "udp_multicast", CHANNEL,
                                 str(tmp_path / "frames.jsonl"), "1.0", "60"],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    assert rx.stdout.readline().strip() == "ready", rx.stderr.read()
    tx = subprocess.Popen(run + [str(HELPERS / "seat_sender.py"), str(tmp_path / "rows.npz"), "udp_multicast",
                                 CHANNEL, str(block), str(pace)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return rx, tx


def _received(rx, tmp_path):
    _, err = rx.communicate(timeout=60)
    assert rx.returncode == 0, err
    recs = [json.loads(line) for line in (tmp_path / "frames.jsonl").read_text().splitlines()]
    ours = [r for r in recs if r["id"] in (0x300, 0x301, 0x302)]
    assert ours and all(r["dlc"] == (8 if r["id"] == 0x300 else 16) and r["fd"] == (r["id"] != 0x300)
                        and not r["ext"] and "error" not in r for r in ours), [r for r in ours if "error" in r][:3]
    db = cantools.database.load_file(str(default_dbc()))
    return decode([(r["name"], r["sig"]) for r in ours], db)


def test_a_receiver_in_another_process(netns, tmp_path):
    rows = session_rows(seed=1, duration=10.0)
    rx, tx = _processes(netns, rows, tmp_path, pace=1 / 120)      # 2x real time: 5 s
    out, err = tx.communicate(timeout=60)
    assert tx.returncode == 0, err
    sent = json.loads(out.splitlines()[-1])
    dec = _received(rx, tmp_path)
    share = check_session(dec, *rows[:5], complete=False)
    assert share >= 0.99, share
    assert sent["frames"]["SeatForces"] == (rows[4] == ROW_FORCES).sum() and sent["send_errors"] == 0
    assert len([r for r in dec["SeatStatus"] if r["ThrustOnset"]]) == len(sent["events"]) >= 1


@pytest.mark.parametrize("seed", [11, 9])          # killed 0.17 s and 0.88 s into publishing
def test_a_sender_killed_at_any_moment_leaves_no_malformed_frame(netns, tmp_path, seed):
    rows = session_rows(seed=2, duration=10.0)
    rx, tx = _processes(netns, rows, tmp_path, pace=1 / 120)       # 150 blocks in 1.25 s
    assert tx.stdout.readline().strip() == "publishing"
    with pytest.raises(subprocess.TimeoutExpired):
        tx.wait(timeout=float(np.random.default_rng(seed).uniform(0.05, 1.0)))
    tx.send_signal(signal.SIGKILL)
    tx.communicate(timeout=30)
    assert tx.returncode == -signal.SIGKILL
    dec = _received(rx, tmp_path)               # every frame well-formed and decoded (checked there)
    check_session(dec, *rows[:5], complete=False)
    assert 0 < len(dec["SeatForces"]) < (rows[4] == ROW_FORCES).sum()      # killed mid-session
