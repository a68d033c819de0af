"""Reading video files (any format OpenCV reads) and tracking them."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import TrialError



MAX_FPS = 10000.0
"""Above this a header's frame rate is taken as corrupt (high-speed cameras reach a few kHz)."""


def avi_header_rates(path) -> tuple[float, float] | None:
    """The two frame rates an AVI header states: the main header's
    (1e6 / dwMicroSecPerFrame) and the video stream's (dwRate / dwScale).
    None for other containers or when either is missing."""
    import struct
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if head[:4] != b"RIFF" or head[8:12] != b"AVI ":
        return None
    i, j = head.find(b"avih"), head.find(b"strh")
    while j >= 0 and head[j + 8:j + 12] != b"vids":   # the first video stream's header
        j = head.find(b"strh", j + 4)
    if i < 0 or j < 0 or len(head) < max(i + 12, j + 36):
        return None
    (us,) = struct.unpack("<I", head[i + 8:i + 12])
    scale, rate = struct.unpack("<2I", head[j + 28:j + 36])
    if us == 0 or scale == 0:
        return None
    return 1e6 / us, rate / scale


def open_video(path):
    import cv2
    from .files import require_file

    path = Path(path)
    require_file(path)
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise TrialError(path, "OpenCV cannot open this video")
    fps = cap.get(cv2.CAP_PROP_FPS)
    if not fps or not np.isfinite(fps) or fps <= 0:
        cap.release()
        raise TrialError(path, "the video has no frame rate")
    if fps > MAX_FPS or fps < 1.0:
        cap.release()
        raise TrialError(path, f"the header's frame rate {fps:g} fps is implausible (expected 1 to {MAX_FPS:g}): "
                         "a corrupt header?")
    rates = avi_header_rates(path)
    if rates is not None and abs(rates[0] - rates[1]) > 0.01 * max(rates):
        cap.release()
        raise TrialError(path, f"the AVI header states two frame rates, {rates[0]:.6g} fps (main header) and "
                         f"{rates[1]:.6g} fps (video stream): a corrupt header; the times would be wrong")
    return cap, float(fps)


def track_video(path, cfg, *, progress: bool = False, overlay_frame: int | None = None):
    """Track a trial's video: returns (TrackResult, fps, frame for an overlay or None)."""
    from ..camera.track import MarkerTracker, TrackResult, led_first_lit
    if cfg.camera is None:
        raise TrialError(cfg.path, "missing section [camera] (homography, led_roi), needed to track video")
    if not cfg.markers:
        raise TrialError(cfg.path, "missing section [markers] (HSV ranges), needed to track video")
    names = [m.name for m in cfg.markers]
    for need in ("knee", "hip", "shoulder"):
        if need not in names:
            raise TrialError(cfg.path, f"missing key {need} in [markers]")
    from ..camera.track import homography_problem
    cap, fps = open_video(path)
    width, height = int(cap.get(3)), int(cap.get(4))   # CAP_PROP_FRAME_WIDTH, _HEIGHT
    if width > 0 and height > 0:
        x, y, w, h = cfg.camera.led_roi
        if x + w > width or y + h > height:
            cap.release()
            raise TrialError(f"{cfg.path}: [camera] led_roi", f"{list(cfg.camera.led_roi)} reaches outside the "
                             f"{width} x {height} image of {path}")
        why = homography_problem(cfg.camera.homography, width, height)
        if why:
            cap.release()
            raise TrialError(f"{cfg.path}: [camera] homography", why)
    tracker = MarkerTracker.for_config(cfg)
    uv = {n: [] for n in names}; xy = {n: [] for n in names}; led = []
    declared = cap.get(7)   # CAP_PROP_FRAME_COUNT
    total = int(declared) if np.isfinite(declared) and 0 < declared < 1e9 else None
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, desc="tracking", unit="frame", leave=False)
    keep = None
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            u, x, b = tracker.process(frame)
            for n in names:
                uv[n].append(u[n]); xy[n].append(x[n])
            led.append(b)
            if overlay_frame is not None and tracker.k - 1 == overlay_frame:
                keep = frame.copy()
            if bar is not None:
                bar.update(1)
    finally:
        cap.release()
        if bar is not None:
            bar.close()
    if not led:
        raise TrialError(path, "the video has no frames")
    led = np.asarray(led)
    k_led = led_first_lit(led)
    if k_led is None:
        raise TrialError(path, f"the sync LED never lights inside led_roi {list(cfg.camera.led_roi)}")
    res = TrackResult({n: np.asarray(v) for n, v in uv.items()}, {n: np.asarray(v) for n, v in xy.items()},
                      led, k_led, total)
    return res, fps, keep


def markers_columns(res, fps):
    """markers.csv columns: time, <m>_x, <m>_y, ..., <m>_u, <m>_v (FORMATS.md)."""
    n = res.led_brightness.size
    cols = {"time": (np.arange(n) - res.k_led) / fps}
    for m, v in res.xy.items():
        cols[f"{m}_x"], cols[f"{m}_y"] = v[:, 0], v[:, 1]
    for m, v in res.uv.items():
        cols[f"{m}_u"], cols[f"{m}_v"] = v[:, 0], v[:, 1]
    return cols


