"""``seatforce live``: identify forces while the person is still in the chair.

Processes (a 2-core PC: the interpreter must not be the bottleneck):

- the camera process (:mod:`seatforce.live.camera`) reads frames (a device,
  a stream, or a video file played at its own frame rate), appends each to
  the recording's video.avi, tracks the markers (each in the region around
  its prediction) and sends the tracked frame down a pipe;
- this process: a thread reads the CAN bus, appends every frame to the
  recording's forceplate.log (one line per write), and queues it; the main
  thread feeds both to :class:`~seatforce.live.core.LiveCore`, which writes
  each row as soon as its data are complete;
- with ``--serve``, the operator's page (:mod:`seatforce.live.page`) is
  served by a third process;
- with a seat bus (``--publish-interface``), each row's forces go out as the
  DBC's frames (:mod:`seatforce.live.publish`) as soon as the row is written.

With ``LiveOptions.priority`` each process asks the OS to protect its
cadence (:mod:`seatforce.live.cadence`: real-time scheduling where
permitted, the estimator and the camera on separate CPUs, the page at low
priority); the session says what it got.

The recording is written by the camera process and the bus thread as the
data arrive, so a slow estimator never loses data and a session killed at
any moment leaves a trial directory that ``identify`` reads.
"""
from __future__ import annotations

import collections
import gc
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np


from ..errors import TrialError

from ..readers.forceplate import load_dbc

from ..writers.forces import ForcesRowWriter

from .core import END, LiveCore, LiveOptions, LiveStats


def candump_line(msg, channel: str) -> str:
    """One candump -L line of a python-can Message (an extended id as 8 hex digits)."""
    ts = msg.timestamp or time.time()
    aid = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    return f"({ts:.6f}) {channel} {aid}#{bytes(msg.data).hex().upper()}\n"


class BusReader:
    """A thread that reads the bus, records every well-formed frame to
    forceplate.log (one ``os.write`` per line: a killed session leaves whole
    lines) and queues (id, extended, data, arrival) for the estimator.
    FootrestForce frames of the wrong length are kept out of the log (the
    estimator counts them); error and remote frames are dropped.
    """

    def __init__(self, bus, message, clock, *, log_path=None, channel: str = "can0"):
        self.bus, self.msg, self.clock, self.channel = bus, message, clock, channel
        self._q = collections.deque()
        self._fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o666) \
            if log_path is not None else None
        self.error = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="can-bus", daemon=True)
        self._thread.start()

    def _run(self):
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.05)
                if msg is None or msg.is_error_frame or msg.is_remote_frame:
                    continue
                arrival = self.clock()
                data = bytes(msg.data)
                malformed = (msg.arbitration_id == self.msg.frame_id and not msg.is_extended_id
                             and len(data) != self.msg.length)
                if self._fd is not None and not malformed:
                    os.write(self._fd, candump_line(msg, self.channel).encode())
                self._q.append((msg.arbitration_id, bool(msg.is_extended_id), data, arrival))
        except Exception as exc:   # a bus that fails: say so, keep what was recorded
            self.error = str(exc)

    def drain(self) -> list:
        out = []
        q = self._q
        while q:
            out.append(q.popleft())
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class LiveSession:
    """One live session.  ``run()`` returns LiveStats; rows go to ``out_path``
    as they are written.

    Parameters
    ----------
    cfg : TrialConfig; config_path : its trial.toml (copied into the recording).
    camera : a device index, stream URL or video file (a camera process is
        started), or a frame source (``fps``, ``size``, ``get(timeout)`` ->
        TrackedFrame, None when nothing is due yet, or END; ``close()``),
        as the tests give.
    bus : a python-can bus (read by a thread), or a CAN source (``drain()``
        -> [(id, extended, data, arrival)], ``close()``).
    record_dir : save the session as a trial directory as it goes.
    clock : () -> s; the session's only source of time (default
        time.perf_counter, which the camera process shares).
    serve : (host, port) of the operator's page, or None.
    seat_bus : a python-can bus (opened with CAN FD: :func:`.publish.open_bus`)
        to publish each row's forces on, or None.
    """

    def __init__(self, cfg, config_path, camera, bus, out_path, *, record_dir=None, opts: LiveOptions = LiveOptions(),
                 say=print, channel_name: str = "can0", clock=time.perf_counter, serve=None, seat_bus=None):
        if cfg.camera is None or not cfg.markers:
            raise TrialError(cfg.path, "live tracking needs [camera] and [markers]")
        names = [m.name for m in cfg.markers]
        for need in ("knee", "hip", "shoulder"):
            if need not in names:
                raise TrialError(cfg.path, f"missing key {need} in [markers]")
        if cfg.forceplate is None:
            raise TrialError(cfg.path, "missing section [forceplate] (needed to decode the bus)")
        self.cfg, self.config_path = cfg, Path(config_path)
        self.out_path = Path(out_path)
        self.record_dir = Path(record_dir) if record_dir is not None else None
        self.opts, self.say, self.channel_name, self.clock = opts, say, channel_name, clock
        self.msg = load_dbc(cfg.forceplate, self.config_path.parent)
        self.serve = serve
        self._camera_arg, self._bus_arg = camera, bus
        self.core: LiveCore | None = None
        self.page = None
        self.url = None
        self.seat = None
        if seat_bus is not None:
            from .publish import SeatPublisher
            self.seat = SeatPublisher(seat_bus, say=say)
        self.cadence = "unchanged"
        self._saved = None

    @property
    def stats(self) -> LiveStats:
        return self.core.stats if self.core is not None else LiveStats()

    @property
    def plate(self):
        return self.core.plate if self.core is not None else None

    def _open(self):
        """The page, the recording, the camera and the bus; on a failure, no recording is left behind."""
        if self.serve is not None:
            from .page import PageServer
            self.page = PageServer(self.serve, bands=self.opts.bands)
            self.url = self.page.url
        made = self.record_dir is not None and not self.record_dir.exists()
        try:
            return self._open_sources()
        except BaseException:
            if made:
                shutil.rmtree(self.record_dir, ignore_errors=True)
            if self.page is not None:
                self.page.close()
                self.page = None
            raise

    def _record_dbc(self) -> None:
        """A DBC that trial.toml names relative to itself is copied to the same place in the
        recording, so that the recording reads as the session did; one outside the trial's
        folder ("../") is said, not copied."""
        fp = self.cfg.forceplate
        if fp is None or not fp.dbc or Path(fp.dbc).is_absolute():
            return
        rel = Path(fp.dbc)
        if ".." in rel.parts:
            self.say(f"warning: the recording's trial.toml names dbc = {fp.dbc!r} outside its folder: copy it "
                     "there before reading the recording")
            return
        from ..readers.forceplate import dbc_path
        dst = self.record_dir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(dbc_path(fp, Path(self.config_path).parent), dst)

    def _open_sources(self):
        if self.record_dir is not None:
            self.record_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(self.config_path, self.record_dir / "trial.toml")
            self._record_dbc()
        if hasattr(self._camera_arg, "get") and hasattr(self._camera_arg, "close"):
            frames = self._camera_arg
        else:
            from .camera import CameraProcess
            frames = CameraProcess(self._camera_arg, self.config_path,
                                   video_path=self.record_dir / "video.avi" if self.record_dir else None,
                                   jpeg_conn=self.page.jpeg_sender() if self.page else None,
                                   priority=self.opts.priority)
            if self.opts.priority:       # after the children started (they ask for their own), before the bus thread
                from .cadence import protect
                self.cadence, self._saved = protect("estimator")
                self.cadence = f"estimator {self.cadence}; camera {frames.cadence}"
        if hasattr(self._bus_arg, "drain"):
            can_src = self._bus_arg
        else:
            can_src = BusReader(self._bus_arg, self.msg, self.clock, channel=self.channel_name,
                                log_path=self.record_dir / "forceplate.log" if self.record_dir else None)
        return frames, can_src

    def run(self) -> LiveStats:
        frames, can_src = None, None
        writer = blas = None
        try:
            frames, can_src = self._open()
            writer = ForcesRowWriter(self.out_path, bands=self.opts.bands, extra=("latency_s", "delay_s"))
            self.core = core = LiveCore(self.cfg, self.msg, frames.fps, writer, self.clock, opts=self.opts,
                                        say=self.say, outputs=self._outputs())
            from ..linalg import single_threaded_blas
            blas = single_threaded_blas()      # the blocks are small: one thread, set once for the session
            gc.collect()
            gc.freeze()          # what exists now is never collected again: shorter collector pauses
            if hasattr(frames, "start"):
                frames.start()   # a video file plays from now, on the session's clock
            self.say("ready")
            if self.url:
                self.say(f"operator's page: {self.url}")
            if self.opts.priority:
                self.say(f"cadence: {self.cadence}")
            self._loop(core, frames, can_src)
        finally:
            if blas is not None:
                blas.restore_original_limits()
            if self.core is not None:
                self.core.close()
            if self._saved is not None:
                from .cadence import restore
                restore(self._saved)
            if frames is not None:
                frames.close()
                if self.core is not None:
                    self.core.stats.camera_error = getattr(frames, "error", None)
            if can_src is not None:
                can_src.close()
                if self.core is not None:
                    self.core.stats.bus_error = getattr(can_src, "error", None)
            if writer is not None:
                writer.close()
            if self.page is not None:
                self.page.close()
        if self.core.k_led is None:
            self.say("warning: the sync LED never lit: no time zero, no rows")
        return self.core.stats

    def _loop(self, core: LiveCore, frames, can_src) -> None:
        """Feed every frame and CAN frame that has come to the core and write the rows, until the
        camera ends and every row is written; Ctrl-C finishes the rows with the samples there are."""
        done = False
        try:
            while not (done and core.finished):
                item = frames.get(0.005)
                while item is not None:          # every frame that has come, then the rows
                    if item is END:
                        if not done:
                            core.end()
                        done = True
                        break
                    core.add_frame(item)
                    item = frames.get(0.0)
                for fr in can_src.drain():
                    core.add_can(*fr)
                core.poll(done=done)
        except KeyboardInterrupt:
            self.say("interrupted: finishing the rows and the recording")
            for fr in can_src.drain():
                core.add_can(*fr)
            core.end()
            core.poll(done=True, wait=False)

    def _outputs(self) -> list:
        """Where each block goes after live.csv: the seat's bus first (a controller waits for it), then the page."""
        out = []
        if self.seat is not None:
            seat, bands = self.seat, self.opts.bands

            def to_bus(b):
                r = b.rows
                seat.publish(r.t, r.x, r.lo if bands else None, r.hi if bands else None, status=b.state,
                             events=b.thrusts)
            out.append(("publish", to_bus))
        if self.page is not None:
            out.append(("page", self.page.publish))
        return out


LIVE_FRICTION = "trial.toml's; a window is too short to estimate them"
"""Where a live session's friction coefficients come from (its summary and report say it)."""


def live_report(sess: LiveSession, *, config: str, recording: str | None = None):
    """The session's facts as a typed report (``live --report``)."""
    from .._version import __version__

    from ..report import LiveReport, percentiles
    st, p = sess.stats, sess.plate
    plate = None if p is None else {"frames": int(p.frames), "lost": int(p.lost), "invalid": int(p.invalid),
                                    "malformed": int(p.malformed), "duplicates": int(p.duplicates)}
    seat = None
    if sess.seat is not None:
        ps = sess.seat.stats
        seat = {"rows": ps.rows, "frames": ps.frames, "clipped": ps.clipped, "bands_missing": ps.bands_missing,
                "send_errors": ps.send_errors}
    fused, friction = (), None
    if sess.core is not None:
        we = sess.core.estimator
        fused = we.measured
        friction = {"mu_B": we.friction.mu_B, "mu_C": we.friction.mu_C, "sd_B": we.friction.sd_B,
                    "sd_C": we.friction.sd_C, "source": LIVE_FRICTION}
    return LiveReport(str(config), str(sess.out_path), st.frames, st.rows, st.skipped, st.unsolved,
                      percentiles(st.latencies), percentiles(st.window_s), plate, st.force_timeouts,
                      None if recording is None else str(recording), st.camera_error, st.bus_error, __version__,
                      percentiles(st.delays), {k: percentiles(v) for k, v in st.stages.items()}, tuple(st.events),
                      seat, sess.cadence, fused, friction)


def _ms(d: dict) -> str:
    return f"p50 {1000 * d['p50']:.1f} ms, p99 {1000 * d['p99']:.1f} ms, max {1000 * d['max']:.1f} ms"


def summary_lines(sess: LiveSession) -> list[str]:
    """What the command line says at the end of a session."""
    from ..report import percentiles
    st, p = sess.stats, sess.plate
    lat, w, dl = percentiles(st.latencies), percentiles(st.window_s), percentiles(st.delays)
    out = [f"{st.frames} frames, {st.rows} rows written to {sess.out_path}"
           + (f"; latency {_ms(lat)}" if lat else "") + (f"; delay {_ms(dl)}" if dl else "")
           + (f"; estimation skipped for {st.skipped} rows (the machine could not keep up)" if st.skipped else "")]
    if w:
        out.append(f"{len(st.window_s)} windows estimated; cost per window p50 {1000 * w['p50']:.1f} ms, "
                   f"p99 {1000 * w['p99']:.1f} ms")
    if st.stages:
        out.append("stages (p50 / p99 ms): " + ", ".join(
            f"{k} {1000 * np.percentile(v, 50):.2f} / {1000 * np.percentile(v, 99):.2f}" for k, v in st.stages.items()))
    if p is not None:
        out.append(f"force plate: {p.frames} frames, lost {p.lost}, invalid {p.invalid}"
                   + (f", malformed {p.malformed}" if p.malformed else "")
                   + (f", duplicates {p.duplicates}" if p.duplicates else "")
                   + (f"; {st.force_timeouts} blocks estimated without waiting longer for the force"
                      if st.force_timeouts else ""))
    if sess.core is not None:
        we = sess.core.estimator
        f = we.friction
        out.append(f"forces fused: {', '.join(we.measured)} (as trial.toml maps them); friction: mu_B "
                   f"{f.mu_B:.3g}, mu_C {f.mu_C:.3g} ({LIVE_FRICTION})")
    out += _thrust_lines(st.events)
    if sess.seat is not None:
        ps = sess.seat.stats
        out.append("seat bus: " + ", ".join(f"{n} {c}" for n, c in ps.frames.items()) + " frames sent"
                   + (f", {ps.send_errors} refused" if ps.send_errors else "")
                   + (f", {sum(ps.clipped.values())} values clipped" if ps.clipped else ""))
    if st.unsolved:
        out.append(f"warning: {st.unsolved} rows left without forces: the QP solver did not converge")
    if st.camera_error:
        out.append(f"warning: the camera stopped: {st.camera_error}")
    if st.bus_error:
        out.append(f"warning: the bus failed: {st.bus_error}")
    return out


def _thrust_lines(events) -> list[str]:
    out = [f"extensor thrusts: {len(events)}"]
    for e in events:
        out.append(f"  thrust {e.onset_s:.2f}-{e.end_s:.2f} s (peak at {e.peak_s:.2f} s: F_CN {e.peak_F_CN:.0f} N, "
                   f"F_BN {e.peak_F_BN:.0f} N, tau_h {e.peak_tau_h:.1f} N m)" + ("" if e.complete else "; incomplete"))
    return out
