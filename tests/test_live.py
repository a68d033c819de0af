"""Live mode, deterministically: a fake camera (a recording's frames, each
delivered when the test's clock reaches it: back-pressure), a fake bus (the
recording's CAN log on the same clock) and a clock the test advances, so
that "live equals offline on the same recording" and the skip policy are
checked exactly, whatever the machine's speed or load.  Then the real
thing without any timing assertion: `seatforce live` as a process with a
separate CAN player on udp_multicast, killed with SIGKILL mid-session (the
recording survives), and the operator's page in a headless browser."""
import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from helpers.netns import loopback_namespace
import pytest

from seatforce import QUANTITIES
from seatforce.camera.track import MarkerTracker
from seatforce.cli.main import main
from seatforce import load_trial

from seatforce.readers.config import load_config

from seatforce.readers.forceplate import read_plate

from seatforce.writers.forces import ForcesRowWriter

from seatforce.readers.video import track_video

from seatforce.live.core import END, MARKERS, LiveOptions, TrackedFrame, offline_rows
from seatforce.live.session import LiveSession
from seatforce import identify
from seatforce.sim import SimOptions
from seatforce.sim.raw import RawOptions, write_raw_trial

can = pytest.importorskip("can")
cv2 = pytest.importorskip("cv2")
HELPERS = Path(__file__).parent / "helpers"


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    d = tmp_path_factory.mktemp("live") / "trial"
    write_raw_trial(SimOptions(kind="thrust", seed=12, duration=2.4), RawOptions(seed=5), d)
    return d


def _read(path):
    r = np.genfromtxt(path, delimiter=",", names=True)
    return {k: r[k] for k in r.dtype.names}


def _nrmse(cols, truth):
    idx = np.searchsorted(truth["time"], cols["time"] - 1e-9)
    e = []
    for q in QUANTITIES:
        rng = np.ptp(truth[q])
        if rng > 1:
            d = cols[q] - truth[q][idx]
            e.append(np.sqrt(np.mean(np.where(np.isfinite(d), d, rng) ** 2)) / rng)
    return float(np.mean(e))


class FakeClock:
    """The session's only clock; the fakes and the test move it."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now

    def advance_to(self, t):
        self.now = max(self.now, t)


class FakeCamera:
    """A recording's frames, tracked as the camera process tracks them; frame
    k is due at k / fps (times ``pace``) plus the stall of ``stalls`` before
    it; never delivered before its time (back-pressure: the session waits)."""

    def __init__(self, video, cfg, clock, *, stalls=None):
        cap = cv2.VideoCapture(str(video))
        self.fps = cap.get(cv2.CAP_PROP_FPS)
        self.frames = []
        while True:
            ok, img = cap.read()
            if not ok:
                break
            self.frames.append(img)
        cap.release()
        self.size = self.frames[0].shape[1::-1]
        self.tracker = MarkerTracker.for_config(cfg)
        self.clock = clock
        self.k = 0
        self.stalls = stalls or {}
        self.error = None
        extra = np.cumsum([self.stalls.get(k, 0.0) for k in range(len(self.frames))])
        self.due = np.arange(len(self.frames)) / self.fps + extra

    def get(self, timeout):
        if self.k >= len(self.frames):
            self.clock.now += timeout             # waiting costs time, here too
            return END
        due = self.due[self.k]
        if self.clock() < due:
            if timeout <= 0:
                return None
            self.clock.advance_to(due)        # the session waits for the camera
        uv, xy, led = self.tracker.process(self.frames[self.k])
        f = TrackedFrame(self.k, np.array([uv[m] for m in MARKERS]), np.array([xy[m] for m in MARKERS]), led,
                         float(due))
        self.k += 1
        return f

    def close(self):
        pass


class FakeBus:
    """A candump -L log on the test's clock: its first frame due at ``start``
    (s), the others at their logged spacing (``gaps``: {frame index: extra s})."""

    def __init__(self, log, clock, start, *, gaps=None, extra=()):
        pat = re.compile(r"^\((\d+\.\d+)\)\s+\S+\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)")
        rows = [pat.match(ln) for ln in Path(log).read_text().splitlines()]
        rows = [m for m in rows if m]
        t0 = float(rows[0][1])
        shift = np.cumsum([(gaps or {}).get(i, 0.0) for i in range(len(rows))])
        due = np.maximum.accumulate([start + float(m[1]) - t0 + s for m, s in zip(rows, shift)])
        self.frames = [(float(t), int(m[2], 16), len(m[2]) > 3, bytes.fromhex(m[3])) for t, m in zip(due, rows)]
        for f in extra:       # other frames at their times, the log's order kept
            self.frames.insert(int(np.searchsorted(due, f[0])) + len(self.frames) - len(due), f)
        self.clock = clock
        self.i = 0
        self.error = None

    def drain(self):
        out = []
        while self.i < len(self.frames) and self.frames[self.i][0] <= self.clock():
            due, aid, ext, data = self.frames[self.i]
            out.append((aid, ext, data, due))
            self.i += 1
        return out

    def close(self):
        pass


def _session(d, tmp_path, *, cost=0.0, opts=LiveOptions(), stalls=None, gaps=None, extra=(), name="live.csv",
             bus_delay=0.002, seat_bus=None, record=None):
    cfg = load_config(d / "trial.toml")
    clock = FakeClock()
    cam = FakeCamera(d / "video.avi", cfg, clock, stalls=stalls)
    k_led = 9
    bus = FakeBus(d / "forceplate.log", clock, k_led / cam.fps + bus_delay, gaps=gaps, extra=extra)
    said = []
    sess = LiveSession(cfg, d / "trial.toml", cam, bus, tmp_path / name, opts=opts, say=said.append, clock=clock,
                       seat_bus=seat_bus, record_dir=record)
    if cost:   # each window costs this much time on the test's clock: a slow machine
        import seatforce.live.core as core
        real = core.WindowEstimator.estimate

        def slowed(self, *a, **k):
            out = real(self, *a, **k)
            clock.now += cost
            return out
        core.WindowEstimator.estimate = slowed
        try:
            st = sess.run()
        finally:
            core.WindowEstimator.estimate = real
    else:
        st = sess.run()
    return st, sess, said


def _lines_without_latency(path):
    """live.csv's lines without its timing columns (latency_s, delay_s: the last two)."""
    lines = Path(path).read_text().splitlines()
    head = lines[0].split(",")
    assert head[-2:] == ["latency_s", "delay_s"]
    return [ln.rsplit(",", 2)[0] for ln in lines]


def test_live_rows_equal_the_same_core_offline(raw, tmp_path):
    st, sess, said = _session(raw, tmp_path)
    assert said[0] == "ready"
    assert st.skipped == 0 and st.force_timeouts == 0
    # offline: tracked by track_video, decoded by read_plate, the same blocks and windows
    cfg = load_config(raw / "trial.toml")
    res, fps, _ = track_video(raw / "video.avi", cfg)
    xy = np.stack([res.xy[m] for m in MARKERS], 1)
    plate = read_plate(raw / "forceplate.log", cfg.forceplate)
    w = ForcesRowWriter(tmp_path / "offline.csv", extra=("latency_s", "delay_s"))
    n = offline_rows(cfg, fps, xy, res.k_led, plate, w)
    w.close()
    live = _lines_without_latency(tmp_path / "live.csv")
    off = _lines_without_latency(tmp_path / "offline.csv")
    assert n == st.rows == len(live) - 1
    assert live == off                                           # byte for byte
    cols = _read(tmp_path / "live.csv")
    truth = _read(raw / "truth.csv")
    np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)      # a row for every frame from zero
    assert np.isfinite(cols["F_aN"]).all()
    assert (sess.plate.lost, sess.plate.invalid) == (plate.lost, plate.invalid) == (3, 1)
    assert _nrmse(cols, truth) < 0.15
    # latency on the fake clock: rows are written as their data come (the last block waits, in steps of
    # 5 ms, for the force samples after the video's end)
    lat = cols["latency_s"]
    assert np.all(lat[:-6] == 0.0) and lat.max() <= 0.005 + 1e-12


@pytest.mark.parametrize("lag", [6, 0])
def test_delay_is_counted_from_each_rows_own_frame(raw, tmp_path, lag):
    """delay_s = when the row was written - when its own frame arrived: the
    smoother's lag and the block's wait included (latency_s counts from the
    newest sample used only).  On the fake clock, frame k arrives at k / fps
    and, with a lag of 6, the force plate's samples of a block before frame
    j1 + lag, so a block j0..j1 is written when that frame arrives (plus its
    latency): delay_j = latency + (j1 + lag - j) / fps.  Without lag the force
    plate comes last, and latency counts from it: delay_j = delay_j1 + (j1 - j) / fps
    still, and delay_j1 >= latency."""
    opts = LiveOptions(lag=lag)
    st, sess, _ = _session(raw, tmp_path, opts=opts, cost=0.003)
    cols = _read(tmp_path / "live.csv")
    fps, stride, k_led = 30.0, opts.stride_at(30.0), 9
    j = np.arange(cols["time"].size) + k_led
    j1 = k_led + ((j - k_led) // stride) * stride + stride - 1
    body = j1 + lag <= j[-1] - stride           # the blocks before the video's end
    delay, lat = cols["delay_s"], cols["latency_s"]
    last = {int(k): float(dv) for k, dv in zip(j, delay) if k in set(j1)}          # delay of each block's j1
    np.testing.assert_allclose(delay[body], np.array([last[k] for k in j1[body]]) + (j1 - j)[body] / fps,
                               atol=2e-6)                                          # the CSV's 6 digits
    assert (delay[body] >= lat[body] + lag / fps - 2e-6).all() and (delay >= lat - 2e-6).all()
    assert np.isfinite(delay).all()
    if lag:
        np.testing.assert_allclose(delay[body], (lat + (j1 + lag - j) / fps)[body], atol=2e-6)
        assert np.allclose(lat[body], 0.003, atol=1e-6)          # one window's cost on the fake clock
    assert len(st.delays) == st.rows and st.stages["write"]


def test_rows_on_the_seat_bus_equal_live_csv_and_thrusts_are_flagged(raw, tmp_path):
    """LiveCore publishing: a receiver on the session's seat bus (python-can's
    virtual bus) decodes, with cantools and the shipped DBC, one SeatForces
    frame per row with forces, equal to live.csv's row within half a step of
    the DBC's resolution, with its full TimeMs; rows without forces get a
    SeatStatus saying why; the trial's thrust is flagged there (onset, end)
    and is the event `detect_thrusts` finds on live.csv offline."""
    import uuid
    cantools = pytest.importorskip("cantools")
    from seatforce.events import detect_thrusts, weight_of
    from seatforce.live.publish import PUBLISHED, ROW_FORCES, default_dbc
    ch = f"seat-{uuid.uuid4().hex[:8]}"
    tx, rx = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    try:
        st, sess, said = _session(raw, tmp_path, seat_bus=tx, cost=0.036,
                                  opts=LiveOptions(stride=1, max_delay_s=0.04))
        got = []
        while (m := rx.recv(0)) is not None:
            got.append(m)
    finally:
        tx.shutdown(); rx.shutdown()
    db = cantools.database.load_file(str(default_dbc()))
    dec = {"SeatForces": [], "SeatForceBands": [], "SeatStatus": []}
    for m in got:
        msg = db.get_message_by_frame_id(m.arbitration_id)
        assert m.is_fd == msg.is_fd and len(m.data) == msg.length
        dec[msg.name].append(msg.decode(m.data, decode_choices=False))
    cols = _read(tmp_path / "live.csv")
    ms = np.round(cols["time"] * 1000).astype(int)
    with_forces = np.isfinite(np.stack([cols[q] for q in PUBLISHED], 1)).all(1)
    assert 0 < st.skipped and (~with_forces).sum() == st.skipped          # a slow machine: some skipped
    assert [r["TimeMs"] for r in dec["SeatForces"]] == list(ms[with_forces])
    half = {"F_BN": 0.05, "F_CN": 0.05, "tau_k": 0.01, "tau_h": 0.01}
    for r, i in zip(dec["SeatForces"], np.flatnonzero(with_forces)):
        for q in PUBLISHED:
            assert abs(r[q] - cols[q][i]) <= half[q] + 1e-4, (q, r[q], cols[q][i])   # + the CSV's rounding
    for r, i in zip(dec["SeatForceBands"], np.flatnonzero(with_forces)):
        assert r["TimeMs"] == ms[i]
        assert abs(r["F_CN_hw"] - (cols["F_CN_hi"][i] - cols["F_CN_lo"][i]) / 2) <= 0.05 + 1e-4
    states = {r["TimeMs"]: r["RowState"] for r in dec["SeatStatus"]}
    assert all(states[t] == 1 for t in ms[~with_forces])                # skipped, said so
    assert set(states.values()) <= {ROW_FORCES, 1}
    # the thrust: live's detector = the offline rule on live.csv; flagged on the bus at its confirmation and end
    x = np.stack([cols[q] for q in QUANTITIES], 1)
    lo = np.stack([cols[f"{q}_lo"] for q in QUANTITIES], 1)
    hi = np.stack([cols[f"{q}_hi"] for q in QUANTITIES], 1)
    off = detect_thrusts(cols["time"], x, lo, hi, weight_N=weight_of(load_config(raw / "trial.toml").body))
    assert len(st.events) == len(off) == 1
    assert st.events[0].onset_s == pytest.approx(off[0].onset_s, abs=1e-5)
    assert st.events[0].peak_F_CN == pytest.approx(off[0].peak_F_CN, abs=1e-5)
    onset = [r for r in dec["SeatStatus"] if r["ThrustOnset"]]
    end = [r for r in dec["SeatStatus"] if r["ThrustEnd"]]
    assert [r["TimeMs"] for r in onset] == [round(1000 * st.events[0].detected_s)]
    assert [r["TimeMs"] for r in end] == [round(1000 * st.events[0].closed_s)]
    assert abs(onset[0]["EventAgeMs"] - 1000 * (st.events[0].detected_s - st.events[0].onset_s)) <= 1
    assert sess.seat.stats.frames["SeatForces"] == with_forces.sum() and sess.seat.stats.send_errors == 0


def test_a_slow_machine_skips_rows_and_latency_stays_bounded(raw, tmp_path):
    opts = LiveOptions(max_delay_s=0.04, stride=1)
    cost = 0.05                          # each window costs 1.5 frame intervals at 30 fps
    st, sess, said = _session(raw, tmp_path, cost=cost, opts=opts)
    cols = _read(tmp_path / "live.csv")
    truth = _read(raw / "truth.csv")
    np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)      # still a row for every frame
    lat = cols["latency_s"]
    assert st.skipped > 0 and st.skipped == int(np.isnan(cols["F_aN"]).sum())
    assert 0 < np.isfinite(cols["F_aN"]).mean() < 1
    est = np.isfinite(cols["F_aN"])
    # bounded, never growing: a block waits at most max_delay_s, then costs one window (the last block,
    # after the video's end, is always estimated)
    body = slice(0, -(opts.lag + 1))
    assert lat[body][est[body]].max() <= opts.max_delay_s + cost + 1e-9
    assert lat[body][~est[body]].max() <= opts.max_delay_s + cost + 1e-9
    assert lat[-1] <= opts.max_delay_s + 2 * cost + 1e-9 and est[-1]     # (the end is seen a window late)
    assert any("cannot keep up" in s for s in said)
    # a machine that keeps up (cost below a frame interval) skips nothing
    st2, _, _ = _session(raw, tmp_path, cost=0.02, opts=opts, name="fast.csv")
    assert st2.skipped == 0


def test_bursts_gaps_and_a_can_stream_that_drops_out(raw, tmp_path):
    stalls = {k: 0.4 for k in range(10, 72, 20)}       # the camera stalls, then frames come at once
    gaps = {900: 0.6}                                   # 0.6 s of silence on the bus, then the rest
    ext = [(0.5, 0x120, True, bytes(8)), (0.6, 0x120, False, b"\x01\x02")]   # extended 0x120, a short frame
    st, sess, said = _session(raw, tmp_path, stalls=stalls, gaps=gaps, extra=ext)
    cols = _read(tmp_path / "live.csv")
    truth = _read(raw / "truth.csv")
    np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)
    assert sess.plate.malformed == 1 and sess.plate.ignored == 1
    assert (sess.plate.lost, sess.plate.invalid) == (3, 1)
    assert st.skipped == int(np.isnan(cols["F_aN"]).sum())
    assert np.isfinite(cols["F_aN"]).mean() > 0.8 and np.nanmin(cols["F_BN"]) >= -1e-6
    assert _nrmse(cols, truth) < 0.2


def test_plate_decoder_counts_the_same_fed_frame_by_frame_or_from_a_log(raw, tmp_path):
    cfg = load_config(raw / "trial.toml")
    whole = read_plate(raw / "forceplate.log", cfg.forceplate)
    clock = FakeClock()
    bus = FakeBus(raw / "forceplate.log", clock, 0.0)
    from seatforce.readers.forceplate import PlateDecoder, load_dbc

    dec = PlateDecoder(load_dbc(cfg.forceplate), cfg.forceplate)
    clock.now = 1e9
    for aid, ext, data, t in bus.drain():
        dec.feed(aid, ext, data, t)
    a, b = whole.samples(), dec.samples()
    assert (a.frames, a.lost, a.invalid, a.duplicates) == (b.frames, b.lost, b.invalid, b.duplicates)
    np.testing.assert_array_equal(a.F_aN, b.F_aN)
    assert dec.feed(0x120, True, bytes(8)) == "ignored"             # extended 0x00000120 is not FootrestForce
    assert dec.feed(0x120 | 0x80000000, False, bytes(8)) == "ignored"
    assert dec.feed(0x120, False, b"\x00") == "malformed" and dec.malformed == 1


def _netns():
    return loopback_namespace("seatforce")


def test_live_command_on_a_virtual_bus_and_replay_command(raw, tmp_path, capsys):
    out = tmp_path / "l.csv"
    rc = main(["live", "--config", str(raw / "trial.toml"), "--camera", str(raw / "video.avi"),
               "--can-interface", "virtual", "--can-channel", "nobody", "-o", str(out),
               "--record", str(tmp_path / "r"), "--report", str(tmp_path / "live.json")])
    err = capsys.readouterr().err
    assert rc == 0 and err.splitlines()[0] == "ready", err
    cols = _read(out)
    assert cols["time"][0] == 0 and "latency_s" in cols
    import json
    rep = json.loads((tmp_path / "live.json").read_text())     # the session's facts, keys of docs/report.md
    assert rep["rows"] == cols["time"].size and rep["frames"] >= rep["rows"]
    assert set(rep["latency_s"]) == {"p50", "p99", "max"} and rep["force_plate"]["frames"] == 0   # nobody on the bus
    assert rep["recording"] == str(tmp_path / "r")
    assert (tmp_path / "r" / "video.avi").stat().st_size > 10_000
    assert main(["replay", str(raw), "--can-interface", "virtual", "--can-channel", "x", "--speed", "50"]) == 0
    assert "replayed" in capsys.readouterr().err
    assert main(["live", "--config", str(raw / "trial.toml"), "--camera", str(tmp_path / "none.avi"),
                 "--can-interface", "virtual", "--can-channel", "y", "-o", str(tmp_path / "z.csv"),
                 "--record", str(tmp_path / "never")]) == 2
    assert not (tmp_path / "never").exists() and not (tmp_path / "z.csv").exists()     # no partial output
    assert main(["live", "--config", str(raw / "trial.toml"), "--camera", str(raw / "video.avi"),
                 "--can-interface", "virtual", "--can-channel", "y", "-o", str(tmp_path / "z.csv"),
                 "--serve", "8765"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err and not (tmp_path / "z.csv").exists()


def _kill_after_rows(live, out, rows: int = 80) -> None:
    """SIGKILL the live process once ``out`` (live.csv) holds more than ``rows`` lines (or after 30 s)."""
    for _ in range(600):
        if out.exists() and out.read_text().count("\n") > rows:
            break
        time.sleep(0.05)
    live.send_signal(signal.SIGKILL); live.communicate(timeout=30)


def _live_process(raw, tmp_path, ns, *, record=None, serve=None, extra=()):
    ex = ["ip", "netns", "exec", ns] if ns else []
    chan = "239.74.163.2"
    player = subprocess.Popen(ex + [sys.executable, str(HELPERS / "can_player.py"), str(raw / "forceplate.log"),
                                    "udp_multicast", chan, str(9 / 30)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert player.stdout.readline().strip() == "armed"
    cmd = ex + [sys.executable, "-m", "seatforce", "live", "--config", str(raw / "trial.toml"),
                "--camera", str(raw / "video.avi"), "--can-interface", "udp_multicast", "--can-channel", chan,
                "-o", str(tmp_path / "live.csv"), *extra]
    if record:
        cmd += ["--record", str(record)]
    if serve:
        cmd += ["--serve", serve]
    live = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    first = live.stderr.readline().strip()
    assert first == "ready", first + live.stderr.read()
    player.stdin.write("go\n"); player.stdin.flush()
    return live, player


def test_live_process_with_an_independent_player_on_udp_multicast(raw, tmp_path):
    """The rig's set-up on one machine: `seatforce live` and a separate player
    process sharing a udp_multicast bus (inside a private network namespace)."""
    pytest.importorskip("msgpack")
    ns = _netns()
    if ns is None:
        pytest.skip("no network namespace here (needs root and iproute2)")
    try:
        live, player = _live_process(raw, tmp_path, ns, record=tmp_path / "rec")
        rest = live.communicate(timeout=120)[1]
        player.communicate(timeout=30)
        assert live.returncode == 0, rest
        cols = _read(tmp_path / "live.csv")
        truth = _read(raw / "truth.csv")
        np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)
        assert np.isfinite(cols["latency_s"]).all() and (cols["latency_s"] >= 0).all()
        # no timing figure here (that is the benchmark's): estimated or skipped and counted, never silent
        m = re.findall(r"estimation skipped for (\d+) rows \(the machine", rest)
        assert int(np.isnan(cols["F_aN"]).sum()) == (int(m[-1]) if m else 0)
        assert "lost 3, invalid 1" in rest
        again = identify(load_trial(tmp_path / "rec"))
        assert again.time.size == truth["time"].size
        assert _nrmse({"time": again.time, **{q: again.x[:, k] for k, q in enumerate(QUANTITIES)}}, truth) < 0.12
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture(scope="module")
def long_raw(tmp_path_factory):
    d = tmp_path_factory.mktemp("live_long") / "trial"
    write_raw_trial(SimOptions(kind="thrust", seed=13, duration=5.0), RawOptions(seed=6), d)
    return d


@pytest.mark.parametrize("when", ["mid", "early"])
def test_a_recording_killed_with_sigkill_is_a_trial(long_raw, tmp_path, when):
    pytest.importorskip("msgpack")
    ns = _netns()
    if ns is None:
        pytest.skip("no network namespace here (needs root and iproute2)")
    try:
        rec = tmp_path / "rec"
        live, player = _live_process(long_raw, tmp_path, ns, record=rec)
        if when == "early":
            time.sleep(0.5)
            live.send_signal(signal.SIGKILL); live.communicate(timeout=30)
            assert (rec / "video.avi").stat().st_size > 0
        else:
            # wait until the session has written rows past 2.5 s of the 5 s trial, then kill it
            _kill_after_rows(live, tmp_path / "live.csv")
            time.sleep(0.3)
            ident = identify(load_trial(rec))
            truth = _read(long_raw / "truth.csv")
            assert 60 <= ident.time.size < truth["time"].size
            np.testing.assert_allclose(ident.time, truth["time"][:ident.time.size], atol=1e-9)
        player.kill(); player.communicate(timeout=10)
        assert {p.name for p in rec.iterdir()} >= {"trial.toml", "video.avi", "forceplate.log"}
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)



def test_live_process_publishing_killed_mid_session_leaves_no_malformed_frame(long_raw, tmp_path):
    """`seatforce live --publish-interface udp_multicast` as a process, a seat
    receiver in another process, the session killed with SIGKILL mid-session:
    every frame received decodes with the shipped DBC (SeatForces and
    SeatForceBands as 16-byte CAN FD frames), and each SeatForces equals its
    row of live.csv (written before its frames)."""
    pytest.importorskip("msgpack")
    pytest.importorskip("cantools")
    from seatforce.live.publish import PUBLISHED, default_dbc
    ns = _netns()
    if ns is None:
        pytest.skip("no network namespace here (needs root and iproute2)")
    try:
        rx = subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, str(HELPERS / "seat_receiver.py"),
                               str(default_dbc()), "udp_multicast", "239.74.163.3", str(tmp_path / "frames.jsonl"),
                               "1.5", "120"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert rx.stdout.readline().strip() == "ready"
        live, player = _live_process(long_raw, tmp_path, ns, extra=("--publish-interface", "udp_multicast",
                                                                    "--publish-channel", "239.74.163.3"))
        out = tmp_path / "live.csv"
        _kill_after_rows(live, out)
        player.kill(); player.communicate(timeout=10)
        rx.communicate(timeout=60)
        assert rx.returncode == 0
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
    recs = [json.loads(ln) for ln in (tmp_path / "frames.jsonl").read_text().splitlines()]
    ours = [r for r in recs if r["id"] in (0x300, 0x301, 0x302)]
    assert ours and all("error" not in r and r["dlc"] == (8 if r["id"] == 0x300 else 16) for r in ours)
    cols = _read(out)
    row = {int(m): i for i, m in enumerate(np.round(cols["time"] * 1000).astype(int))}
    forces = [r["sig"] for r in ours if r["id"] == 0x301]
    assert 40 < len(forces) < cols["time"].size + 1 and long_raw.joinpath("truth.csv").exists()
    half = {"F_BN": 0.05, "F_CN": 0.05, "tau_k": 0.01, "tau_h": 0.01}
    for f in forces:
        i = row[f["TimeMs"]]
        for q in PUBLISHED:
            assert abs(f[q] - cols[q][i]) <= half[q] + 1e-4
    c = np.array([f["Counter"] for f in forces])
    assert (np.diff(c) % 256 >= 1).all()                 # in order (a loaded receiver may miss some: not here)


THRUST_SHADE = "#fff1d6"          # rgba(255, 165, 0, 0.16) over the plots' white
THRUST_LINE = "#c05800"
CURVES = {"F_aN": "#d62728", "F_BN": "#1f77b4", "F_CN": "#2ca02c", "tau_k": "#9400d3", "tau_h": "#ff8c00"}


def _chromium_screenshot(url, png, profile):
    exe = shutil.which("chromium")
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-dev-shm-usage", f"--user-data-dir={profile}", "--hide-scrollbars",
           "--window-size=1300,900", "--virtual-time-budget=4000", f"--screenshot={png}", url]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert png.exists(), r.stderr[-2000:]
    img = cv2.imread(str(png))[:, :, ::-1]          # RGB
    return img


def _colour_pixels(img, hexcol, tol=8):
    c = np.array([int(hexcol[i:i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img.astype(int) - c).max(2) <= tol).sum())


def test_operator_page_in_a_headless_browser(raw, tmp_path):
    """The page served by `--serve`: curves with bands, the camera frame with
    markers, counters; it keeps working when reloaded mid-session."""
    if shutil.which("chromium") is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium); the page's browser test needs it")
    import urllib.request
    from seatforce.live.camera import overlay
    from seatforce.live.core import BlockOut, WindowRows
    from seatforce.live.page import PageServer, static_file
    from seatforce.events import ThrustDetector, weight_of
    for name in ("index.html", "live.js", "live.css"):      # nothing from other hosts
        text = static_file(name).decode()
        assert "http:" not in text and "https:" not in text and "//cdn" not in text
    st, sess, _ = _session(raw, tmp_path)                  # a session's rows, published as live publishes them
    cols = _read(tmp_path / "live.csv")
    x = np.stack([cols[q] for q in QUANTITIES], 1)
    lo = np.stack([cols[f"{q}_lo"] for q in QUANTITIES], 1)
    hi = np.stack([cols[f"{q}_hi"] for q in QUANTITIES], 1)
    cap = cv2.VideoCapture(str(raw / "video.avi"))
    for _ in range(30):
        ok, img = cap.read()
    cap.release()
    srv = PageServer(("127.0.0.1", 0))
    try:
        half = cols["time"].size // 2

        det = ThrustDetector(weight_N=weight_of(load_config(raw / "trial.toml").body))

        def publish(a, b):
            for i in range(a, b):
                up = det.update(cols["time"][i:i + 1], x[i:i + 1], lo[i:i + 1], hi[i:i + 1])
                srv.publish(BlockOut(WindowRows(cols["time"][i:i + 1], x[i:i + 1], lo[i:i + 1], hi[i:i + 1], None, 0,
                                                ""), np.zeros(1, int), 0.004, np.array([0.1 + 0.004]), up,
                                     det.events, {"frames": i + 10, "rows": i + 1, "skipped": 0, "lost": 3,
                                                  "invalid": 1, "malformed": 0}))
        publish(0, half)
        uv = np.array([[300.0, 300.0], [250.0, 200.0], [260.0, 100.0]])
        ok, jpg = cv2.imencode(".jpg", overlay(img, uv))
        srv.jpeg_sender().send_bytes(jpg.tobytes())
        for _ in range(100):                                  # the server has taken them
            d = json.loads(urllib.request.urlopen(srv.url + "data?after=-1", timeout=5).read())
            if len(d["rows"]) == half and d["frame"] > 0:
                break
            time.sleep(0.05)
        with urllib.request.urlopen(srv.url, timeout=5) as r:
            assert r.headers["Content-Type"].startswith("text/html")
        shot1 = _chromium_screenshot(srv.url, tmp_path / "page1.png", tmp_path / "profile1")
        publish(half, cols["time"].size)                     # the session goes on; the page is reloaded
        time.sleep(0.3)
        shot2 = _chromium_screenshot(srv.url, tmp_path / "page2.png", tmp_path / "profile2")
        d = json.loads(urllib.request.urlopen(srv.url + f"data?after={half}", timeout=5).read())
        assert len(d["rows"]) == cols["time"].size - half and d["counters"]["lost"] == 3
        assert d["delay_ms"]["p50"] == pytest.approx(104.0)
        # the thrust of this trial, as the detector found it, with its peak values
        ev = det.events
        assert len(ev) == 1 and len(d["thrusts"]) == 1 and not d["thrusts"][0]["open"]
        assert d["thrusts"][0]["onset_s"] == pytest.approx(ev[0].onset_s, abs=1e-5)
        assert d["thrusts"][0]["peak_F_CN"] == pytest.approx(ev[0].peak_F_CN, abs=1e-4)
    finally:
        srv.close()
    for shot in (shot1, shot2):
        plots = shot[:, :800]
        for q, col in CURVES.items():
            assert _colour_pixels(plots, col) > 80, q                # each curve drawn in the plots
        cam = shot[40:420, 800:1300].astype(int)
        assert cam.std() > 20                                        # the camera frame is shown
    # the thrust: shaded in every plot from its onset (shot 1: still open at the half; shot 2: whole), its
    # line and label in the thrust colour
    for shot in (shot1, shot2):
        assert _colour_pixels(shot[:, :800], THRUST_SHADE, tol=6) > 4000
        assert _colour_pixels(shot[:, :800], THRUST_LINE, tol=40) > 60


def test_seat_contact_auto_live(tmp_path):
    """Seat contact "auto": the open chain smoothed per window, the contact
    dropped where ForceProblem.seat_lifted (identify's rule) says so."""
    d = tmp_path / "lift"
    write_raw_trial(SimOptions(kind="liftoff", seed=9, seat_mode="auto", duration=2.4), RawOptions(seed=5), d)
    st, sess, _ = _session(d, tmp_path)
    cols = _read(tmp_path / "live.csv")
    truth = _read(d / "truth.csv")
    idx = np.searchsorted(truth["time"], cols["time"] - 1e-9)
    off = truth["F_BN"][idx] == 0
    assert off.mean() > 0.5
    ok = np.isfinite(cols["F_BN"])
    assert ok.mean() > 0.9
    assert np.mean(cols["F_BN"][off & ok] == 0) > 0.9          # no seat force while lifted
    assert _nrmse(cols, truth) < 0.2


def test_live_fuses_the_forces_the_bus_maps_beside_F_aN(tmp_path):
    """[forceplate] signals (here the footrest's shear, F_aT, on the same frames) reach live's
    windows as they reach identify's: live equals the same core offline byte for byte, and with
    the shear the rows are closer to the truth than the same session without it."""
    from dataclasses import replace
    d = tmp_path / "shear"
    write_raw_trial(SimOptions(kind="thrust", seed=12, duration=2.4), RawOptions(seed=5, shear_gain=0.02), d)
    st, sess, said = _session(d, tmp_path, record=tmp_path / "rec")
    assert said[0] == "ready" and st.skipped == 0
    # the recording carries the DBC its trial.toml names (the fake bus records no log: the real one does)
    assert (tmp_path / "rec" / "shear.dbc").read_bytes() == (d / "shear.dbc").read_bytes()
    from seatforce.live.session import summary_lines
    assert any(ln.startswith("forces fused: F_aN, F_aT (as trial.toml maps them); friction: mu_B 0.3, mu_C 0.3")
               for ln in summary_lines(sess)), summary_lines(sess)
    from seatforce.live.session import live_report
    rep = live_report(sess, config=str(d / "trial.toml"))
    assert rep.fused == ("F_aN", "F_aT") and rep.friction["mu_B"] == 0.3 and rep.friction["sd_B"] == 0.1
    cfg = load_config(d / "trial.toml")
    assert [m.quantity for m in cfg.forceplate.signals] == ["F_aT"]
    res, fps, _ = track_video(d / "video.avi", cfg)
    xy = np.stack([res.xy[m] for m in MARKERS], 1)
    truth = _read(d / "truth.csv")
    errs = {}
    for name, c in (("with", cfg), ("without", replace(cfg, forceplate=replace(cfg.forceplate, signals=())))):
        w = ForcesRowWriter(tmp_path / f"{name}.csv", extra=("latency_s", "delay_s"))
        offline_rows(c, fps, xy, res.k_led, read_plate(d / "forceplate.log", c.forceplate, trial_dir=d), w)
        w.close()
        cols = _read(tmp_path / f"{name}.csv")
        errs[name] = _nrmse(cols, truth)
        errs[name + " F_aT"] = float(np.sqrt(np.nanmean((cols["F_aT"] - truth["F_aT"]) ** 2)))
    assert _lines_without_latency(tmp_path / "live.csv") == _lines_without_latency(tmp_path / "with.csv")
    assert errs["with"] < 0.8 * errs["without"], errs
    assert errs["with F_aT"] < 0.5 * errs["without F_aT"], errs
