"""``seatforce live``: identify forces while the person is still in the chair.

Threads: the camera (frames from OpenCV: a device, a stream, or a video file
played at its own frame rate), the CAN bus (python-can), and the estimator
(this thread).  The recording (``--record DIR``: trial.toml, video.avi,
forceplate.log) is written by the reader threads as the data arrive, so a
slow estimator never loses data and an interrupted session leaves a trial
that ``identify`` can rerun.

Estimation per new frame k (times from the LED's first lit frame):
1. the markers of frame k are tracked (as offline);
2. a fixed-lag Kalman smoother runs over the last ``window`` frames (noise
   levels tuned by maximum likelihood on the first full window, then kept);
3. once the force plate has reached frame k - lag, the constrained QP runs
   over the last ``qp_frames`` frames up to it (structure built once,
   numbers updated), and the row of frame k - lag is written and flushed,
   with its bands and ``latency_s`` = wall time from the arrival of the
   newest sample used (video frame or force sample) to the write.
If frames queue up faster than they are estimated, the estimator says so
and skips estimation (those rows are written with the kinematics only);
the recording is never skipped.
"""
from __future__ import annotations

import gc
import os
import queue
import shutil
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import KINEMATICS, QUANTITIES
from ..camera.track import MarkerTracker
from ..estimation.constrained import EstimationOptions, body_uncertainty, estimate_forces
from ..io.errors import TrialError
from ..io.forceplate import load_dbc
from ..kinematics.kalman import robust_noise_sd, smooth_chain
from ..kinematics.measurement import MarkerMeasurement
from .streams import ForceStream, LedDetector


@dataclass
class LiveStats:
    frames: int = 0
    rows: int = 0
    skipped: int = 0
    latencies: list = field(default_factory=list)
    camera_error: str | None = None
    bus_error: str | None = None
    force_timeouts: int = 0
    emit_s: list = field(default_factory=list)
    statuses: list = field(default_factory=list)


def _open_camera(src):
    """An OpenCV capture from a device index, a URL or a file; an object with
    OpenCV's read()/get() is used as it is (tests feed bursts and gaps so)."""
    import cv2
    if hasattr(src, "read") and hasattr(src, "get"):
        fps = src.get(cv2.CAP_PROP_FPS) or 30.0
        return src, float(fps), False
    s = str(src)
    is_file = os.path.exists(s)
    cap = cv2.VideoCapture(int(s) if s.isdigit() and not is_file else s)
    if not cap.isOpened():
        raise TrialError(f"--camera {s}", "cannot open this camera, stream or video file")
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not fps or not np.isfinite(fps) or fps <= 0 or fps > 1000:
        fps = 30.0
    return cap, float(fps), is_file


class _Recorder:
    """Writes the session as a trial directory as it goes."""

    def __init__(self, directory, config_path, fps, size):
        import cv2
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(config_path, self.dir / "trial.toml")
        self.vw = cv2.VideoWriter(str(self.dir / "video.avi"), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
        self.log = open(self.dir / "forceplate.log", "w", buffering=1)
        self.lock = threading.Lock()
        self._n = 0

    def frame(self, img):
        self.vw.write(img)

    def can(self, msg, channel: str):
        line = f"({msg.timestamp:.6f}) {channel} {msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}\n"
        with self.lock:
            self.log.write(line)

    def close(self):
        try:
            self.vw.release()
        finally:
            with self.lock:
                self.log.close()


class LiveSession:
    """One live session.  ``run()`` returns LiveStats; rows go to ``out`` as they are estimated."""

    def __init__(self, cfg, config_path, camera_src, bus, out_path, *, record_dir=None, lag: int = 6,
                 window: int = 30, qp_frames: int = 5, force_wait_s: float = 0.5, say=print,
                 channel_name: str = "can0", bands: bool = True):
        if cfg.camera is None or not cfg.markers:
            raise TrialError(cfg.path, "live tracking needs [camera] and [markers]")
        if cfg.forceplate is None:
            raise TrialError(cfg.path, "missing section [forceplate] (needed to decode the bus)")
        self.cfg = cfg
        self.config_path = config_path
        self.bus = bus
        self.out_path = Path(out_path)
        self.record_dir = record_dir
        self.lag, self.window, self.qp_frames = lag, window, qp_frames
        self.force_wait_s = force_wait_s
        self.say = say
        self.channel_name = channel_name
        self.bands = bands
        self.msg = load_dbc(cfg.forceplate, Path(config_path).parent)
        self.force = ForceStream(self.msg, cfg.forceplate)
        self.stop = threading.Event()
        self.frames = queue.Queue()
        self.stats = LiveStats()
        self.cap, self.fps, self.is_file = _open_camera(camera_src)

    # -- reader threads -------------------------------------------------------
    def _camera_loop(self, recorder, tracker):
        """Read, record and track every frame (OpenCV releases the GIL while
        it works, so tracking runs beside the estimator on a second core)."""
        k = 0
        t_start = time.perf_counter()
        try:
            while not self.stop.is_set():
                ok, img = self.cap.read()
                if not ok:
                    break
                if self.is_file:   # deliver at the file's own frame rate, as a camera would
                    due = t_start + k / self.fps
                    delay = due - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                arrival = time.perf_counter()
                if recorder is not None:
                    recorder.frame(img)
                uv, xy, b = tracker.process(img)
                self.frames.put((k, xy, b, arrival))
                k += 1
        except Exception as exc:   # a camera that stops: say so, keep what was recorded
            self.stats.camera_error = str(exc)
        finally:
            self.frames.put(None)

    def _bus_loop(self, recorder):
        try:
            while not self.stop.is_set():
                msg = self.bus.recv(timeout=0.05)
                if msg is None:
                    continue
                arrival = time.perf_counter()
                if recorder is not None:
                    recorder.can(msg, self.channel_name)
                if msg.arbitration_id == self.msg.frame_id and not msg.is_error_frame:
                    self.force.add(bytes(msg.data), arrival)
        except Exception as exc:
            self.stats.bus_error = str(exc)

    # -- estimation -----------------------------------------------------------
    def _columns(self):
        cols = ["time", *QUANTITIES]
        if self.bands:
            cols += [f"{q}_{s}" for q in QUANTITIES for s in ("lo", "hi")]
        return cols + list(KINEMATICS) + ["latency_s"]

    def run(self) -> LiveStats:
        import cv2
        cfg = self.cfg
        w = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or 640
        h = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or 480
        recorder = _Recorder(self.record_dir, self.config_path, self.fps, (w, h)) if self.record_dir else None
        tracker = MarkerTracker(cfg.markers, cfg.camera.homography, cfg.camera.led_roi,
                                geometry=(cfg.chair.A, {("ankle", "knee"): cfg.body.L[0],
                                                        ("knee", "hip"): cfg.body.L[1],
                                                        ("hip", "shoulder"): cfg.body.L[2]}))
        led = LedDetector()
        model = MarkerMeasurement(cfg.body, cfg.chair, seat_on=cfg.seat_contact != "off")
        seat_on = cfg.seat_contact != "off"
        from dataclasses import replace
        opts = replace(EstimationOptions(), **body_uncertainty(cfg.body_from))
        ys, arrivals = [], []
        meas_sd = cfg.noise.marker_sd
        self.q_c, self.qp, self.prev = None, None, None
        pending = []      # frame indices (>= k_led) waiting for their row
        cam = threading.Thread(target=self._camera_loop, args=(recorder, tracker), daemon=True)
        canr = threading.Thread(target=self._bus_loop, args=(recorder,), daemon=True)
        cam.start(); canr.start()
        gc.freeze()            # what exists now is never collected again: shorter collector pauses
        self.say("ready")
        T = 1.0 / self.fps
        out_tmp = self.out_path
        fh = open(out_tmp, "w", buffering=1)
        fh.write(",".join(self._columns()) + "\n")
        try:
            done = False
            while not done:
                try:
                    item = self.frames.get(timeout=0.2)
                except queue.Empty:
                    item = "idle"
                if item is None:
                    done = True
                elif item != "idle":
                    k, xy, b, arrival = item
                    ys.append(np.concatenate([xy["knee"], xy["hip"], xy["shoulder"]]))
                    arrivals.append(arrival)
                    self.stats.frames += 1
                    if led.add(b) is not None and k >= led.k_led:
                        pending.append(k)
                    if led.k_led is not None and k == led.k_led:
                        pending = [k]
                backlog = self.frames.qsize()
                # rows ready: frame j needs frames up to j + lag and force up to its interval's end;
                # all rows ready now are estimated from one window
                ready = []
                for j in pending:
                    nframes = len(ys)
                    if not done and nframes - 1 < j + self.lag:
                        break
                    tj = (j - led.k_led) * T
                    if not done and self.force.t_last < tj + 0.5 * T:
                        if time.perf_counter() - arrivals[min(j + self.lag, nframes - 1)] < self.force_wait_s:
                            break
                        self.stats.force_timeouts += 1
                    ready.append(j)
                if ready:
                    skip = backlog > 2 and not done
                    self._emit(fh, ready, led.k_led, ys, arrivals, model, seat_on, opts, skip, meas_sd)
                    pending = pending[len(ready):]
                if done:
                    break
        except KeyboardInterrupt:
            self.say("interrupted: finishing the rows and the recording")
        finally:
            self.stop.set()
            cam.join(timeout=2.0); canr.join(timeout=2.0)
            self.cap.release()
            fh.close()
            if recorder is not None:
                recorder.close()
        if led.k_led is None:
            self.say("warning: the sync LED never lit: no time zero, no rows")
        return self.stats

    def _emit(self, fh, js, k_led, ys, arrivals, model, seat_on, opts, skip, meas_sd):
        """Estimate frames js (consecutive) from one window ending at max(js) + lag; write their rows."""
        from ..estimation.qp import ForceQP
        from ..model.chain import chain_state
        t_emit = time.perf_counter()
        T = 1.0 / self.fps
        n = len(ys)
        j0, j1 = js[0], js[-1]
        hi_k = min(j1 + self.lag, n - 1)
        lo_k = max(0, min(hi_k - self.window + 1, j0 - self.qp_frames + 1))
        tt = (np.arange(lo_k, hi_k + 1) - k_led) * T
        Y = np.asarray(ys[lo_k:hi_k + 1])
        newest = arrivals[hi_k]
        rows_out = [{c: np.nan for c in self._columns()} for _ in js]
        for row, j in zip(rows_out, js):
            row["time"] = (j - k_led) * T
        if np.isfinite(Y).sum() >= 12 and not skip:
            sd = meas_sd or robust_noise_sd(Y) or 2e-3
            tune = self.q_c is None and Y.shape[0] >= min(self.window, 30)
            init = None
            if self.prev is not None:   # warm start: the previous window's trajectory, shifted
                p_lo, p_q = self.prev
                init = np.interp(np.arange(lo_k, hi_k + 1), np.arange(p_lo, p_lo + p_q.shape[0]), p_q[:, 0])[:, None]
            est = smooth_chain(tt, Y, model, meas_sd=sd, q_c=None if tune else (self.q_c or 10.0),
                               tune=tune, max_iter=8, init=init, covariance="batch", tune_tol=0.05,
                               smoothest=False)   # one cheap tuning: its row is the slowest
            self.prev = (lo_k, est.q)
            if tune:
                self.q_c = float(est.q_c[0])
            # QP over the frames js with qp_frames - 1 frames of context before them
            r1 = j1 - lo_k
            r0 = max(0, j0 - lo_k - self.qp_frames + 1)
            rows = np.arange(r0, r1 + 1)
            t_rows = tt[rows]
            y = np.empty(rows.size); yv = np.empty(rows.size)
            sdF = self.cfg.noise.force_sd or 5.0
            for i, tr in enumerate(t_rows):
                m, cnt, arr = self.force.frame_mean(tr - 0.5 * T, tr + 0.5 * T)
                y[i] = m
                yv[i] = sdF**2 / cnt if cnt else np.inf
                newest = max(newest, arr)
            take = np.arange(len(js)) + (rows.size - len(js))
            if rows.size >= 2:
                if self.qp is None or self.qp.n != rows.size:
                    self.qp = ForceQP(np.full(rows.size, seat_on))      # built once per window size
                args = (t_rows, est.q[rows], est.dq[rows], est.ddq[rows], est.cov[rows], y, yv,
                        self.cfg.body, self.cfg.chair, np.full(rows.size, seat_on))
                res = estimate_forces(*args, closed=seat_on, opts=opts, bands=self.bands, qp=self.qp)
                if res.solver.status.value != "solved":
                    # an updated solver keeps the first data's scaling: retry with one built afresh
                    self.qp = ForceQP(np.full(rows.size, seat_on))
                    res = estimate_forces(*args, closed=seat_on, opts=opts, bands=self.bands, qp=self.qp)
                    self.stats.statuses.append(res.solver.status.value)
                if res.solver.usable:
                    for row, i in zip(rows_out, take):
                        for qi, qname in enumerate(QUANTITIES):
                            row[qname] = res.x[i, qi]
                            if self.bands:
                                row[f"{qname}_lo"] = res.lo[i, qi]
                                row[f"{qname}_hi"] = res.hi[i, qi]
            sel = rows[take]
            st = chain_state(est.q[sel], est.dq[sel], est.ddq[sel], self.cfg.body, self.cfg.chair, seat_on=seat_on)
            for r, row in enumerate(rows_out):
                for i, name in enumerate(KINEMATICS):
                    row[name] = (st.theta, st.dtheta, st.ddtheta)[i // 3][r, i % 3]
        elif skip:
            self.stats.skipped += len(js)
            if self.stats.skipped in (1, 10, 100) or self.stats.skipped % 1000 == 0:
                self.say(f"warning: the estimator cannot keep up: estimation skipped for {self.stats.skipped} "
                         "frames (the recording is complete)")
        lat = time.perf_counter() - newest
        for row in rows_out:
            row["latency_s"] = lat
            fh.write(",".join("" if not np.isfinite(v) else f"{v:.10g}" for v in row.values()) + "\n")
            self.stats.rows += 1
            self.stats.latencies.append(lat)
        self.stats.emit_s.append((time.perf_counter() - t_emit, j0))
