"""Synthetic raw recordings: a video of coloured markers with a sync LED, and
a CAN log of the force plate, made from a simulated trial with known truth.

Used by the tests and benchmarks of ``seatforce track``, ``seatforce
forceplate`` and ``identify`` on raw files.  Occlusions, a stray blob of a
marker's colour, motion blur, sensor noise and MP4 compression can be added;
the log can lose frames, carry invalid samples, start near a counter wrap and
jitter in its timestamps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..camera.track import to_pixel
from ..writers.csv import write_table

from .simulate import SimOptions, _profile, _truth_at, trial_toml

HOMOGRAPHY = ((0.003, 0.0, -0.85), (0.0, -0.003, 0.8), (0.0, 0.0, 1.0))
LED_ROI = (8, 8, 24, 24)
MARKER_HSV = {"knee": (60, 200, 220), "hip": (118, 210, 220), "shoulder": (4, 210, 230)}
MARKER_RANGES = {"knee": ((50, 120, 100), (70, 255, 255)), "hip": ((108, 120, 100), (128, 255, 255)),
                 "shoulder": ((0, 120, 100), (15, 255, 255))}


@dataclass(frozen=True)
class RawOptions:
    """fps, k_led (frames before the LED lights), size (w, h); occlusions:
    [(marker, first frame, n frames)]; stray: [(marker colour, u, v, first
    frame, n frames)]; blur_substeps: exposure samples per frame (1 = sharp);
    pixel_noise: grey levels; codec: "MJPG" (.avi) or "mp4v" (.mp4);
    texture: grey levels of a camera-like background (a room's panels and a
    fine grain, as a real scene has: 0 = the smooth background alone);
    jpeg_quality: MJPG frames encoded at this JPEG quality (None: OpenCV's
    writer; 90 with texture 12 and pixel_noise 4 gives 65-80 KB frames at
    640 x 480, as a USB camera's).
    CAN: rate_hz, gain, offset, drop (sample slots lost), bad (Status 1),
    counter_start, jitter_s, force_noise_counts; shear_gain: > 0 also logs
    the footrest's tangential force F_aT in each frame's last two bytes (the
    DBC's Reserved, as the signed 16-bit ``ShearStrain`` of ``shear.dbc``,
    written beside, mapped by ``[forceplate] signals``) at this N per count."""

    fps: float = 30.0
    k_led: int = 9
    size: tuple[int, int] = (640, 480)
    occlusions: tuple = ()
    stray: tuple = ()
    blur_substeps: int = 3
    pixel_noise: float = 3.0
    codec: str = "MJPG"
    texture: float = 0.0
    jpeg_quality: int | None = None
    rate_hz: float = 1000.0
    gain: float = 0.05
    offset: int = 1200
    drop: tuple = (500, 501, 1200)
    bad: tuple = (1800,)
    counter_start: int = 0
    jitter_s: float = 3e-4
    shear_gain: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class RawTruth:
    t_frames: np.ndarray            # (n,) video frame times
    uv: dict                        # marker -> (n, 2) true pixel centres
    xy: dict                        # marker -> (n, 2) true chair positions
    visible: dict                   # marker -> (n,) bool
    raw_counts: np.ndarray          # (m,) logged RawStrain per slot
    valid: np.ndarray               # (m,) slot has a valid sample in the log
    truth: dict = field(default_factory=dict)   # forces at the frames from time zero


def _to_pixel(xy):
    return to_pixel(HOMOGRAPHY, xy)


def _bgr(hsv):
    import cv2
    return tuple(int(v) for v in cv2.cvtColor(np.uint8([[hsv]]), cv2.COLOR_HSV2BGR)[0, 0])


def _points(opts: SimOptions, t):
    rng = np.random.default_rng(opts.seed)
    prof, full, T = _profile(opts, rng)
    from dataclasses import replace as rep
    chair_true = rep(opts.chair, mu_B=opts.chair.mu_B + opts.mu_offset[0], mu_C=opts.chair.mu_C + opts.mu_offset[1])
    st, x = _truth_at(np.asarray(t, float), opts, prof, full, chair_true, T)
    L3 = opts.body.L[2]
    S = st.hip + L3 * np.stack([np.cos(st.theta[:, 2]), np.sin(st.theta[:, 2])], 1)
    return {"knee": st.knee, "hip": st.hip, "shoulder": S}, st, x, T


def _background(w, h, rng, texture: float = 0.0):
    import cv2
    base = rng.normal(0, 1, (h // 16 + 1, w // 16 + 1))
    base = cv2.resize(base, (w, h), interpolation=cv2.INTER_CUBIC)
    base = 120 + 25 * base / (np.abs(base).max() + 1e-9)
    img = np.repeat(base[..., None], 3, axis=2)
    if texture > 0:
        # a room behind the chair: panels in greys and muted colours (saturation far below the markers'),
        # then a fine grain (wallpaper, fabric)
        for _ in range(14):
            x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
            x1, y1 = x0 + int(rng.integers(20, 200)), y0 + int(rng.integers(10, 160))
            col = rng.uniform(70, 200) + rng.uniform(-8, 8, 3)
            cv2.rectangle(img, (x0, y0), (x1, y1), col.tolist(), -1)
        img += cv2.GaussianBlur(rng.normal(0, texture, (h, w)), (0, 0), 0.8)[..., None]
    return img


def _video_writer(path, raw: RawOptions, size):
    """An MJPG writer at the recording's JPEG quality, or OpenCV's for the codec."""
    import cv2
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if raw.jpeg_quality is not None and raw.codec == "MJPG":
        from ..writers.video import MjpegAviWriter
        return MjpegAviWriter(path, raw.fps, size, quality=raw.jpeg_quality)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*raw.codec), raw.fps, size)
    if not vw.isOpened():
        raise RuntimeError(f"OpenCV cannot write {path} with codec {raw.codec}")
    return vw


def render(opts: SimOptions, raw: RawOptions, path, *, progress=None) -> RawTruth:
    """Write the video and return the truth of every frame."""
    import cv2
    rng = np.random.default_rng(raw.seed + 1)
    w, h = raw.size
    _, _, _, T = _points(opts, np.zeros(1))
    n = raw.k_led + int(math.floor(T * raw.fps + 1e-9))
    t = (np.arange(n) - raw.k_led) / raw.fps
    sub = np.linspace(-0.5, 0.5, raw.blur_substeps + 2)[1:-1] / raw.fps if raw.blur_substeps > 1 else np.zeros(1)
    pts_c, _, _, _ = _points(opts, t)
    uv_c = {m: _to_pixel(p) for m, p in pts_c.items()}
    subs = [_points(opts, t + d)[0] for d in sub]
    A = np.array([[opts.chair.A[0], opts.chair.A[1]]])
    C = np.array([[opts.chair.C[0], opts.chair.C[1]]])
    A_px, C_px, B_px = _to_pixel(A)[0], _to_pixel(C)[0], _to_pixel(np.zeros((1, 2)))[0]
    bg = _background(w, h, rng, raw.texture)
    visible = {m: np.ones(n, bool) for m in MARKER_HSV}
    occl = {m: np.zeros(n, bool) for m in MARKER_HSV}
    for (m, k0, kn) in raw.occlusions:
        occl[m][k0:k0 + kn] = True
        visible[m][k0:k0 + kn] = False
    vw = _video_writer(path, raw, (w, h))
    skin, dark = (170, 190, 225), (80, 85, 90)
    s = 8  # sub-pixel drawing shift (2^3)
    P = lambda q: (int(round(q[0] * s)), int(round(q[1] * s)))  # noqa: E731
    try:
        for k in range(n):
            acc = np.zeros((h, w, 3))
            for sp in subs:
                img = bg.copy().astype(np.uint8)
                cv2.line(img, P(B_px), P(_to_pixel(np.array([[0.45, 0.0]]))[0]), dark, 6, cv2.LINE_AA, 3)
                cv2.line(img, P(_to_pixel(np.array([[0.40, 0.0]]))[0]), P(C_px), dark, 6, cv2.LINE_AA, 3)
                kp, hp, sh = (_to_pixel(sp[m][k:k + 1])[0] for m in ("knee", "hip", "shoulder"))
                cv2.line(img, P(A_px), P(kp), skin, 12, cv2.LINE_AA, 3)
                cv2.line(img, P(kp), P(hp), skin, 14, cv2.LINE_AA, 3)
                cv2.line(img, P(hp), P(sh), skin, 16, cv2.LINE_AA, 3)
                head = sh + 30 * (sh - hp) / (np.linalg.norm(sh - hp) + 1e-9)
                cv2.circle(img, P(head), 32 * s, skin, -1, cv2.LINE_AA, 3)
                for m, p in (("knee", kp), ("hip", hp), ("shoulder", sh)):
                    if not occl[m][k]:
                        cv2.circle(img, P(p), 7 * s, _bgr(MARKER_HSV[m]), -1, cv2.LINE_AA, 3)
                    else:
                        cv2.rectangle(img, (int(p[0]) - 14, int(p[1]) - 14), (int(p[0]) + 14, int(p[1]) + 14),
                                      (95, 100, 105), -1)
                for (m, u0, v0, k0, kn) in raw.stray:
                    if k0 <= k < k0 + kn:
                        cv2.circle(img, P((u0, v0)), 7 * s, _bgr(MARKER_HSV[m]), -1, cv2.LINE_AA, 3)
                acc += img
            img = acc / len(subs)
            x0, y0, lw, lh = LED_ROI
            img[y0 + 4:y0 + lh - 4, x0 + 4:x0 + lw - 4] = (230, 250, 255) if k >= raw.k_led else (100, 100, 100)
            img = img + rng.normal(0, raw.pixel_noise, img.shape)
            vw.write(np.clip(img, 0, 255).astype(np.uint8))
    finally:
        if hasattr(vw, "release"):
            vw.release()
        else:
            vw.close()
    return RawTruth(t, uv_c, pts_c, visible, np.zeros(0), np.zeros(0, bool))


SHEAR_SIGNAL = 'SG_ ShearStrain : 48|16@1- (1,0) [-32768|32767] "counts" Host'


def shear_dbc_text() -> str:
    """The shipped FootrestForce DBC with its Reserved bytes as the signed
    16-bit ``ShearStrain`` (the footrest's tangential strain)."""
    from ..readers.forceplate import default_dbc
    reserved = 'SG_ Reserved : 48|16@1+ (1,0) [0|65535] "" Host'
    text = default_dbc().read_text()
    if reserved not in text:
        raise RuntimeError("the shipped forceplate.dbc has no Reserved bytes to carry ShearStrain")
    return text.replace(reserved, SHEAR_SIGNAL)


def write_can_log(path, t_force, F_true, raw: RawOptions, F_aT=None):
    """candump -L log of FootrestForce frames (id 0x120): counter, RawStrain
    (signed 24 bit), Status, and with ``F_aT`` (N per slot) the signed 16-bit
    ShearStrain F_aT / shear_gain (its own noise stream); lost slots left
    out, bad slots with Status 1."""
    rng = np.random.default_rng(raw.seed + 2)
    counts = np.round(F_true / raw.gain + raw.offset + rng.normal(0, 2.0, F_true.size)).astype(np.int64)
    shear = np.zeros(F_true.size, np.int64)
    if F_aT is not None:
        if not raw.shear_gain > 0:
            raise ValueError(f"shear_gain must be > 0 N per count to log F_aT, not {raw.shear_gain!r}")
        noise = np.random.default_rng(raw.seed + 3).normal(0, 2.0, F_true.size)
        shear = np.round(np.asarray(F_aT) / raw.shear_gain + noise)
        if np.abs(shear).max() > 32767:
            raise ValueError(f"shear_gain {raw.shear_gain!r} N per count: F_aT up to {np.abs(F_aT).max():.0f} N "
                             "does not fit ShearStrain's 16 bits")
        shear = shear.astype(np.int64)
    lines = []
    valid = np.ones(F_true.size, bool)
    drop = set(raw.drop); bad = set(raw.bad)
    t0 = 1734000000.0
    for k in range(F_true.size):
        if k in drop:
            valid[k] = False
            continue
        status = 1 if k in bad else 0
        if status:
            valid[k] = False
        ctr = (raw.counter_start + k) % 65536
        rs = int(counts[k]) & 0xFFFFFF
        sh = int(shear[k]) & 0xFFFF
        data = bytes([ctr & 0xFF, ctr >> 8, rs & 0xFF, (rs >> 8) & 0xFF, (rs >> 16) & 0xFF, status, sh & 0xFF, sh >> 8])
        ts = t0 + t_force[k] + abs(rng.normal(0, raw.jitter_s))
        lines.append(f"({ts:.6f}) can0 120#{data.hex().upper()}")
    Path(path).write_text("\n".join(lines) + "\n")
    return counts, valid


def write_raw_trial(opts: SimOptions, raw: RawOptions, directory, *, video_name: str | None = None):
    """A trial directory holding only trial.toml, the video and forceplate.log (plus truth files)."""
    if not raw.shear_gain >= 0:
        raise ValueError(f"shear_gain must be >= 0 N per count (0: no shear logged), not {raw.shear_gain!r}")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    ext = ".avi" if raw.codec == "MJPG" else ".mp4"
    vname = video_name or f"video{ext}"
    truth = render(opts, raw, d / vname)
    _, _, _, T = _points(opts, np.zeros(1))
    nf = int(round(T * raw.rate_hz))
    tf = np.arange(nf) / raw.rate_hz
    _, _, xf, _ = _points(opts, tf)
    counts, valid = write_can_log(d / "forceplate.log", tf, xf[:, 0], raw,
                                  F_aT=xf[:, 1] if raw.shear_gain > 0 else None)
    from .simulate import SimTrial
    sim = SimTrial(replace(opts, fps=raw.fps), np.zeros(0), np.zeros((0, 3)), {}, tf, np.zeros(0), {})
    toml = trial_toml(sim).replace("[noise]", "[noise]")
    mk = "\n".join(f"{m} = {{ hsv_lo = {list(lo)}, hsv_hi = {list(hi)} }}" for m, (lo, hi) in MARKER_RANGES.items())
    shear = ""
    if raw.shear_gain > 0:
        (d / "shear.dbc").write_text(shear_dbc_text())
        shear = (f'dbc = "shear.dbc"\nsignals = {{ F_aT = {{ signal = "ShearStrain", gain_N_per_count = '
                 f'{raw.shear_gain!r}, offset_counts = 0 }} }}\n')
    toml += (f"\n[forceplate]\nrate_hz = {raw.rate_hz!r}\ngain_N_per_count = {raw.gain!r}\n"
             f"offset_counts = {raw.offset}\n{shear}\n[camera]\nhomography = {[list(r) for r in HOMOGRAPHY]}\n"
             f"led_roi = {list(LED_ROI)}\n\n[markers]\n{mk}\n")
    if video_name:
        toml += f'\n[data]\nvideo = "{video_name}"\n'
    (d / "trial.toml").write_text(toml)
    # truth: markers per frame, forces at the frames from time zero
    cols = {"time": truth.t_frames}
    for m in MARKER_HSV:
        cols[f"{m}_x"], cols[f"{m}_y"] = truth.xy[m][:, 0], truth.xy[m][:, 1]
        cols[f"{m}_u"] = np.where(truth.visible[m], truth.uv[m][:, 0], np.nan)
        cols[f"{m}_v"] = np.where(truth.visible[m], truth.uv[m][:, 1], np.nan)
    write_table(d / "truth_markers.csv", cols)
    keep = truth.t_frames >= 0
    _, st, x, _ = _points(opts, truth.t_frames[keep])
    from ..quantities import QUANTITIES

    tcols = {"time": truth.t_frames[keep]}
    for k in range(3):
        tcols[f"theta{k + 1}"] = st.theta[:, k]
    for k, q in enumerate(QUANTITIES):
        tcols[q] = x[:, k]
    write_table(d / "truth.csv", tcols)
    write_table(d / "truth_forceplate.csv", {"slot": np.arange(nf), "raw_counts": counts.astype(float),
                                             "valid": valid.astype(float)})
    return truth
