"""The camera process of a live session: read, track, send, record.

Frames come from OpenCV (a device index, a stream URL, or a video file
played at its own frame rate, as a camera would deliver it).  Each frame is
tracked (:class:`~seatforce.camera.track.MarkerTracker`, the same tracker as
``seatforce track``), its markers and LED brightness are sent to the
estimator down a pipe, then it is appended to the recording's video.avi
(:class:`~seatforce.writers.video.MjpegAviWriter`, on disk frame by frame).  For
the operator's page, a JPEG of the latest frame with the tracked markers
drawn on it (480 pixels wide) goes to the page server every ``jpeg_period``
seconds.  Running
apart from the estimator, tracking and JPEG coding use the second core.
"""
from __future__ import annotations

import multiprocessing as mp
import os
import time

import numpy as np

from ..errors import TrialError

from .core import END, MARKERS, TrackedFrame
COLOURS = {"knee": (60, 200, 60), "hip": (230, 120, 40), "shoulder": (40, 40, 230)}   # BGR


def _open_capture(src: str):
    import cv2
    is_file = os.path.exists(src)
    cap = cv2.VideoCapture(int(src) if src.isdigit() and not is_file else src)
    if not cap.isOpened():
        return None, 0.0, False
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not fps or not np.isfinite(fps) or fps <= 0 or fps > 1000:
        fps = 30.0
    return cap, float(fps), is_file


def overlay(img, uv: np.ndarray, names=MARKERS):
    """A copy of a BGR frame with the tracked markers drawn (a ring and the name; nothing where not seen)."""
    import cv2
    out = img.copy()
    for name, (u, v) in zip(names, uv):
        if np.isfinite(u) and np.isfinite(v):
            c = COLOURS.get(name, (255, 255, 255))
            cv2.circle(out, (int(round(u)), int(round(v))), 14, c, 2, cv2.LINE_AA)
            cv2.putText(out, name, (int(u) + 16, int(v) - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
    return out


def _start(conn, src, config_path, video_path):
    """Open the source, the recording and the tracker; tell the parent (fps,
    size) or the error.  Returns (capture, is_file, fps, (w, h), writer,
    tracker), or None after an error."""
    import cv2
    from ..camera.track import MarkerTracker
    from ..readers.config import load_config

    from ..writers.video import MjpegAviWriter
    try:
        cfg = load_config(config_path)
        cap, fps, is_file = _open_capture(src)
        if cap is None:
            conn.send(("error", "cannot open this camera, stream or video file"))
            return None
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or 640
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or 480
        writer = MjpegAviWriter(video_path, fps, (w, h)) if video_path else None
        tracker = MarkerTracker.for_config(cfg)
    except Exception as exc:   # anything that stops the camera from starting: one line to the parent
        conn.send(("error", str(exc)))
        return None
    return cap, is_file, fps, (w, h), writer, tracker


def _page_jpeg(img, UV, size, jpeg_conn):
    """Send the page a 480-pixel JPEG of the frame with the markers drawn; the
    pipe end, or None once the page has gone."""
    import cv2
    w, h = size
    small = cv2.resize(overlay(img, UV), (480, int(round(480 * h / w))), interpolation=cv2.INTER_AREA)
    ok, jpg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 70])
    if ok:
        try:
            jpeg_conn.send_bytes(jpg.tobytes())
        except OSError:
            return None          # the page has gone: go on without it
    return jpeg_conn


def _run(conn, opened, jpeg_conn, jpeg_period, stop, go):
    """Read, track, send, record until the source ends or ``stop``; each frame
    sent with its decode and tracking times (s).  A video file is played from
    ``go`` on (the session is ready: its pace then runs on the session's
    clock, as the CAN log's replay does); a camera runs from the start."""
    cap, is_file, fps, size, writer, tracker = opened
    while is_file and not go.wait(0.05):
        if stop.is_set():
            return
    k, last_jpeg, t_start = 0, -np.inf, time.perf_counter()
    while not stop.is_set():
        t0 = time.perf_counter()
        ok, img = cap.read()
        t_read = time.perf_counter()
        if not ok:
            break
        if is_file:   # deliver at the file's own frame rate, as a camera would
            delay = t_start + k / fps - t_read
            if delay > 0:
                time.sleep(delay)
        arrival = time.perf_counter()
        uv, xy, led = tracker.process(img)
        UV = np.array([uv[m] for m in MARKERS]); XY = np.array([xy[m] for m in MARKERS])
        conn.send(("f", k, UV, XY, led, arrival, t_read - t0, time.perf_counter() - arrival))
        if writer is not None:
            writer.write(img)
        if jpeg_conn is not None and arrival - last_jpeg >= jpeg_period:
            last_jpeg = arrival
            jpeg_conn = _page_jpeg(img, UV, size, jpeg_conn)
        k += 1


def _main(conn, src, config_path, video_path, jpeg_conn, jpeg_period, stop, go, priority=False):
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # Ctrl-C is the session's: it stops us through ``stop``
    from .cadence import name
    name("camera")
    cadence = "unchanged"
    if priority:
        from .cadence import protect
        cadence = protect("camera")[0]
    opened = _start(conn, src, config_path, video_path)
    if opened is None:
        return
    cap, _, fps, (w, h), writer, _ = opened
    conn.send(("open", fps, w, h, cadence))
    error = None
    try:
        _run(conn, opened, jpeg_conn, jpeg_period, stop, go)
    except KeyboardInterrupt:
        pass
    except Exception as exc:   # a camera that stops: say so, keep what was recorded
        error = str(exc)
    finally:
        cap.release()
        if writer is not None:
            writer.close()
        try:
            conn.send(("end", error))
        except OSError:
            pass


class CameraProcess:
    """The camera process seen from the estimator: ``get(timeout)`` gives the
    next TrackedFrame, None if none came within timeout, or END.

    Parameters
    ----------
    src : device index, stream URL or video file; config_path : trial.toml
    ([camera], [markers], body for the tracker's gate); video_path : the
    recording's video.avi or None; jpeg_conn : a pipe end to the page server
    or None; jpeg_period : s between page frames; priority : ask the OS to
    protect the process's cadence (:mod:`.cadence`; ``cadence`` says what it got).
    """

    def __init__(self, src, config_path, *, video_path=None, jpeg_conn=None, jpeg_period: float = 0.2,
                 priority: bool = False):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        self._stop = ctx.Event()
        self._go = ctx.Event()
        self._proc = ctx.Process(target=_main, name="seatforce-camera", daemon=True,
                                 args=(child, str(src), str(config_path), str(video_path) if video_path else None,
                                       jpeg_conn, jpeg_period, self._stop, self._go, priority))
        self._proc.start()
        child.close()
        self.error = None
        self._ended = False
        try:
            first = self._conn.recv()
        except EOFError:
            first = ("error", "the camera process ended before opening the camera")
        if first[0] == "error":
            self._proc.join(timeout=5)
            raise TrialError(f"--camera {src}", first[1])
        _, self.fps, w, h, self.cadence = first
        self.size = (w, h)

    def start(self) -> None:
        """The session is ready: a video file starts playing (a camera runs already)."""
        self._go.set()

    def get(self, timeout: float):
        if self._ended:
            time.sleep(timeout)      # waiting for the last force samples: no busy loop
            return END
        try:
            if not self._conn.poll(timeout):
                return None
            m = self._conn.recv()
        except (EOFError, OSError):
            self._ended = True
            self.error = self.error or "the camera process ended unexpectedly"
            return END
        if m[0] == "f":
            return TrackedFrame(m[1], m[2], m[3], m[4], m[5], m[6], m[7])
        self._ended = True
        self.error = m[1]
        return END

    def close(self) -> None:
        self._stop.set()
        if not self._ended:   # let it finish the recording: drain what it still sends
            deadline = time.perf_counter() + 5.0
            while time.perf_counter() < deadline and self.get(0.1) is not END:
                pass
        self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=2)
        self._conn.close()
