"""Live mode against offline on the same recording, with the CAN log played
on a python-can bus by a separate thread (the in-process ``virtual``
interface; the rig uses socketcan, demos udp_multicast); a CAN stream that
starts late or drops out; bursts and gaps in the frame stream; the recording."""
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.cli.main import main
from seatforce.io import load_trial
from seatforce.io.config import load_config
from seatforce.live.replay import replay_log
from seatforce.live.session import LiveSession
from seatforce.pipeline import identify
from seatforce.sim import SimOptions
from seatforce.sim.raw import RawOptions, write_raw_trial

can = pytest.importorskip("can")
cv2 = pytest.importorskip("cv2")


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


def _run_live(d, tmp_path, *, log=None, delay_frames=9, extra_delay=0.0, camera=None, record=True, channel="live"):
    cfg = load_config(d / "trial.toml")
    rx = can.Bus(interface="virtual", channel=channel)
    tx = can.Bus(interface="virtual", channel=channel)
    said = []
    stop = threading.Event()
    player = threading.Thread(target=replay_log, args=(log or d / "forceplate.log", tx),
                              kwargs={"delay_s": delay_frames / 30 + extra_delay, "stop": stop}, daemon=True)

    def say(m):
        said.append(m)
        if m == "ready":   # the independent player, timed to the LED
            player.start()
    out = tmp_path / "live.csv"
    sess = LiveSession(cfg, d / "trial.toml", camera if camera is not None else d / "video.avi", rx, out,
                       record_dir=tmp_path / "rec" if record else None, say=say)
    try:
        st = sess.run()
    finally:
        stop.set()
        if player.is_alive():
            player.join(timeout=2.0)
        rx.shutdown(); tx.shutdown()
    return st, _read(out), said, sess


def test_live_matches_offline_on_the_same_recording(raw, tmp_path):
    st, cols, said, sess = _run_live(raw, tmp_path)
    assert said[0] == "ready"
    truth = _read(raw / "truth.csv")
    np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)      # a row for every frame from zero
    assert st.skipped == 0
    assert np.isfinite(cols["latency_s"]).all() and (cols["latency_s"] >= 0).all()
    live_err = _nrmse(cols, truth)
    off = identify(load_trial(raw))
    off_err = _nrmse({"time": off.time, **{q: off.x[:, k] for k, q in enumerate(QUANTITIES)}}, truth)
    assert live_err < 0.15 and off_err < 0.12
    assert live_err < 2.5 * off_err + 0.02
    assert (sess.force.lost, sess.force.invalid) == (3, 1)
    # the recording is a trial identify can rerun
    rec = tmp_path / "rec"
    assert {p.name for p in rec.iterdir()} >= {"trial.toml", "video.avi", "forceplate.log"}
    again = identify(load_trial(rec))
    assert again.time.size == truth["time"].size
    assert _nrmse({"time": again.time, **{q: again.x[:, k] for k, q in enumerate(QUANTITIES)}}, truth) < 0.12


def test_can_stream_that_starts_late_or_drops_out(raw, tmp_path):
    lines = (raw / "forceplate.log").read_text().splitlines()
    cut = tmp_path / "dropout.log"
    cut.write_text("\n".join(lines[:900] + lines[1500:]) + "\n")      # 0.6 s of silence
    st, cols, said, sess = _run_live(raw, tmp_path, log=cut, extra_delay=0.3, record=False, channel="drop")
    truth = _read(raw / "truth.csv")
    assert cols["time"].size == truth["time"].size
    assert st.force_timeouts > 0
    assert sess.force.lost >= 590
    ok = np.isfinite(cols["F_aN"])
    assert ok.mean() > 0.8 and np.nanmin(cols["F_BN"]) >= -1e-6


class _BurstyCamera:
    """Frames of a video delivered in bursts with pauses, as a stalling USB camera does."""

    def __init__(self, path):
        self.cap = cv2.VideoCapture(str(path))
        self.k = 0

    def read(self):
        if self.k % 20 == 10:
            time.sleep(0.4)             # a stall, then the frames come at once
        self.k += 1
        return self.cap.read()

    def get(self, prop):
        return self.cap.get(prop)

    def release(self):
        self.cap.release()


def test_bursts_and_gaps_in_the_frame_stream(raw, tmp_path):
    st, cols, said, sess = _run_live(raw, tmp_path, camera=_BurstyCamera(raw / "video.avi"), record=False,
                                     channel="burst")
    truth = _read(raw / "truth.csv")
    assert cols["time"].size == truth["time"].size
    assert _nrmse(cols, truth) < 0.2


def test_live_command_without_a_bus_partner_and_replay_command(raw, tmp_path, capsys):
    out = tmp_path / "l.csv"
    rc = main(["live", "--config", str(raw / "trial.toml"), "--camera", str(raw / "video.avi"),
               "--can-interface", "virtual", "--can-channel", "nobody", "-o", str(out),
               "--record", str(tmp_path / "r"), "--plot", str(tmp_path / "live.png")])
    err = capsys.readouterr().err
    assert rc == 0 and err.splitlines()[0] == "ready"
    cols = _read(out)
    assert cols["time"][0] == 0 and "latency_s" in cols
    assert (tmp_path / "r" / "video.avi").stat().st_size > 10_000
    assert (tmp_path / "live.png").stat().st_size > 10_000
    assert main(["replay", str(raw), "--can-interface", "virtual", "--can-channel", "x", "--speed", "50"]) == 0
    assert "replayed" in capsys.readouterr().err
    assert main(["live", "--config", str(raw / "trial.toml"), "--camera", str(tmp_path / "none.avi"),
                 "--can-interface", "virtual", "--can-channel", "y", "-o", str(tmp_path / "z.csv")]) == 2


def _netns():
    """A network namespace with only loopback (multicast routed on it), so
    that udp_multicast traffic never leaves this test; None where not allowed."""
    import os
    import shutil
    import subprocess
    import uuid
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return None
    name = f"seatforce-{uuid.uuid4().hex[:8]}"
    cmds = [["ip", "netns", "add", name], ["ip", "netns", "exec", name, "ip", "link", "set", "lo", "up"],
            ["ip", "netns", "exec", name, "ip", "link", "set", "lo", "multicast", "on"],
            ["ip", "netns", "exec", name, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"]]
    for c in cmds:
        if subprocess.run(c, capture_output=True).returncode != 0:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
            return None
    return name


def test_live_process_with_an_independent_player_on_udp_multicast(raw, tmp_path):
    """The rig's set-up on one machine: `seatforce live` and a separate player
    process sharing a udp_multicast bus (inside a private network namespace)."""
    import subprocess
    pytest.importorskip("msgpack")
    ns = _netns()
    if ns is None:
        pytest.skip("no network namespace here (needs root and iproute2)")
    try:
        ex = ["ip", "netns", "exec", ns]
        chan = "239.74.163.2"
        player = subprocess.Popen(ex + [sys.executable, str(Path(__file__).parent / "helpers" / "can_player.py"),
                                        str(raw / "forceplate.log"), "udp_multicast", chan, str(9 / 30)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert player.stdout.readline().strip() == "armed"
        out = tmp_path / "live.csv"
        live = subprocess.Popen(ex + [sys.executable, "-m", "seatforce", "live", "--config", str(raw / "trial.toml"),
                                      "--camera", str(raw / "video.avi"), "--can-interface", "udp_multicast",
                                      "--can-channel", chan, "-o", str(out), "--record", str(tmp_path / "rec")],
                                stderr=subprocess.PIPE, text=True)
        first = live.stderr.readline().strip()
        assert first == "ready", first
        player.stdin.write("go\n"); player.stdin.flush()
        rest = live.communicate(timeout=120)[1]
        player.communicate(timeout=30)
        assert live.returncode == 0, rest
        cols = _read(out)
        truth = _read(raw / "truth.csv")
        np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)
        assert _nrmse(cols, truth) < 0.15
        assert np.percentile(cols["latency_s"], 99) < 0.25       # the timing figure is the benchmark's, not a test's
        assert {p.name for p in (tmp_path / "rec").iterdir()} >= {"trial.toml", "video.avi", "forceplate.log"}
        assert "lost 3, invalid 1" in rest
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
