"""Marker tracking by colour, with the body's geometry as a gate.

Per frame and marker: pixels inside the marker's HSV range (OpenCV scale,
H 0-179; a range with hsv_lo H > hsv_hi H wraps through red), a small
opening against speckle, connected blobs, and the centroid of each blob
(sub-pixel).  Which blob is the marker:

- its area must be like the marker's (after the first sightings, within 0.35x
  to 3x of the running median);
- in the chair frame the knee must lie about L1 from the ankle A, the hip
  about L2 from the knee and the shoulder about L3 from the hip (the segment
  lengths of trial.toml, with a tolerance), which a stray blob of the same
  colour elsewhere fails;
- among the remaining ones, the nearest to the marker's predicted position
  (constant velocity from its last sightings).

No acceptable blob: the marker is hidden in that frame (NaN), never a guess
and never its last position.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MARKER_ORDER = ("knee", "hip", "shoulder")


def to_chair(H, uv):
    """Pixel (u, v) -> chair (x, y) in metres through the homography H (3 x 3)."""
    uv = np.atleast_2d(np.asarray(uv, float))
    p = np.concatenate([uv, np.ones((uv.shape[0], 1))], 1) @ np.asarray(H, float).T
    return p[:, :2] / p[:, 2:3]


def to_pixel(H, xy):
    return to_chair(np.linalg.inv(np.asarray(H, float)), xy)


def homography_problem(H, width: int, height: int) -> str | None:
    """Why the homography cannot map this image (None: it can): not finite, singular or
    ill-conditioned, or sending a corner of the width x height image to infinity."""
    H = np.asarray(H, float)
    if H.shape != (3, 3) or not np.isfinite(H).all():
        return "not a finite 3 x 3 matrix"
    s = np.linalg.svd(H, compute_uv=False)
    if s[-1] <= 1e-12 * s[0]:
        return f"singular (condition number {s[0] / s[-1] if s[-1] > 0 else np.inf:.3g})"
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1]], float) @ H.T
    w = corners[:, 2]
    if not np.isfinite(corners).all() or np.any(np.abs(w) <= 1e-9 * np.abs(corners[:, :2]).max(1)) \
            or not (np.all(w > 0) or np.all(w < 0)):
        return f"maps part of the {width} x {height} image to infinity (the horizon crosses the image)"
    xy = corners[:, :2] / w[:, None]
    if not np.isfinite(xy).all() or np.abs(xy).max() > 1e3:
        return f"maps the {width} x {height} image's corners beyond 1 km (|x| up to {np.abs(xy).max():.3g} m)"
    return None


def homography_from_points(xy, uv):
    """Homography pixel -> chair from four or more point pairs (direct linear
    transform with normalisation, least squares); returns H and the
    reprojection errors in pixels and metres."""
    import cv2
    xy = np.asarray(xy, float); uv = np.asarray(uv, float)
    def spread(p):   # smallest singular value of the centred points: 0 when collinear
        c = p - p.mean(0)
        s = np.linalg.svd(c, compute_uv=False)
        return s[-1] / max(s[0], 1e-300)
    if spread(xy) < 1e-6 or spread(uv) < 1e-6:
        raise ValueError("the points are collinear (or coincide): a homography needs four points not on one line")
    H, _ = cv2.findHomography(uv, xy, 0)
    if H is None or not np.isfinite(H).all() or abs(H[2, 2]) < 1e-300:
        raise ValueError("the points do not determine a homography (collinear?)")
    H = H / H[2, 2]
    if not np.isfinite(H).all() or np.linalg.cond(H) > 1e15:
        raise ValueError("the points give a singular homography (collinear or repeated points?)")
    err_m = np.linalg.norm(to_chair(H, uv) - xy, axis=1)
    err_px = np.linalg.norm(to_pixel(H, xy) - uv, axis=1)
    return H, err_px, err_m


class LedDetector:
    """The sync LED's first lit frame, decided frame by frame (the one rule,
    offline and live): frame k is lit when its LED brightness exceeds the
    median of the frames before it by more than ``min_step`` grey levels and
    6 robust sigmas (1.4826 x the median absolute deviation).  Needs two
    earlier frames; the median runs over at most the last ``history`` frames,
    so each frame costs the same however long the LED stays dark.
    """

    def __init__(self, *, min_step: float = 30.0, history: int = 256):
        self.min_step = min_step
        self._b = np.empty(history)
        self._n = 0
        self.k_led: int | None = None

    def add(self, brightness: float) -> int | None:
        """Take the next frame's brightness; returns the first lit frame's index once known."""
        k = self._n
        self._n += 1
        if self.k_led is not None:
            return self.k_led
        h = self._b.size
        if k >= 2:
            prev = self._b[:min(k, h)]
            med = float(np.median(prev))
            mad = 1.4826 * float(np.median(np.abs(prev - med)))
            if brightness > med + max(self.min_step, 6.0 * mad):
                self.k_led = k
                return k
        self._b[k % h] = float(brightness)
        return None


def led_first_lit(brightness, *, min_step: float = 30.0):
    """Index of the first lit frame of a whole recording (:class:`LedDetector`
    fed frame by frame, as live does); None if the LED never lights."""
    det = LedDetector(min_step=min_step)
    for b in np.asarray(brightness, float):
        if det.add(b) is not None:
            break
    return det.k_led


@dataclass
class _History:
    uv: list = field(default_factory=list)     # (k, u, v) of sightings
    areas: list = field(default_factory=list)


@dataclass(frozen=True)
class TrackResult:
    """uv : {marker: (n, 2) pixels}, xy : {marker: (n, 2) metres}, NaN = not seen;
    led_brightness : (n,); k_led : first lit frame or None."""

    uv: dict
    xy: dict
    led_brightness: np.ndarray
    k_led: int | None
    frames_declared: int | None = None   # the video header's frame count (None: not given)


class MarkerTracker:
    """Frame-by-frame marker detection (stateful over a video).

    Parameters
    ----------
    markers : sequence of MarkerSpec (name, hsv_lo, hsv_hi).
    homography : 3 x 3, pixel -> chair.
    led_roi : (x, y, w, h) in pixels, excluded from marker search.
    geometry : optional (A (2,), {(from, to): length}) for the gate, e.g.
        {("ankle", "knee"): L1, ("knee", "hip"): L2, ("hip", "shoulder"): L3}.
    length_tol : m, how far a marker may sit from where the segment lengths put it.
    regions : search each marker around its prediction (False: always the whole frame).
    """

    def __init__(self, markers, homography, led_roi, *, geometry=None, length_tol: float = 0.06,
                 min_area: int = 8, gate_px: float = 40.0, regions: bool = True):
        import cv2
        self.cv2 = cv2
        self.specs = list(markers)
        self.H = np.asarray(homography, float)
        self.roi = tuple(int(v) for v in led_roi)
        self.geometry = geometry
        self.length_tol = length_tol
        self.min_area = min_area
        self.gate_px = gate_px
        self.hist = {m.name: _History() for m in self.specs}
        self.k = 0
        self.regions = regions
        self.region_searches = 0
        self.full_searches = 0
        self._kernel = np.ones((3, 3), np.uint8)

    @classmethod
    def for_config(cls, cfg, **kw) -> "MarkerTracker":
        """The tracker of a trial.toml: its [markers], [camera] and the body's
        segment lengths as the gate."""
        body, chair = cfg.body, cfg.chair
        geometry = (chair.A, {("ankle", "knee"): body.L[0], ("knee", "hip"): body.L[1],
                              ("hip", "shoulder"): body.L[2]})
        return cls(cfg.markers, cfg.camera.homography, cfg.camera.led_roi, geometry=geometry, **kw)

    def _mask(self, hsv, spec, x0: int = 0, y0: int = 0):
        """The marker's colour mask of an HSV image whose top-left pixel is (x0, y0) of the frame."""
        cv2 = self.cv2
        lo, hi = np.array(spec.hsv_lo, np.uint8), np.array(spec.hsv_hi, np.uint8)
        if lo[0] <= hi[0]:
            mask = cv2.inRange(hsv, lo, hi)
        else:   # hue range through 180 -> 0
            mask = cv2.inRange(hsv, lo, np.array([179, hi[1], hi[2]], np.uint8)) | \
                cv2.inRange(hsv, np.array([0, lo[1], lo[2]], np.uint8), hi)
        x, y, w, h = self.roi
        mask[max(y - y0, 0):max(y + h - y0, 0), max(x - x0, 0):max(x + w - x0, 0)] = 0
        return cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)

    def _candidates(self, mask):
        n, lab, stats, cent = self.cv2.connectedComponentsWithStats(mask, connectivity=8)
        out = []
        for i in range(1, n):
            area = int(stats[i, self.cv2.CC_STAT_AREA])
            if area >= self.min_area:
                out.append((cent[i, 0], cent[i, 1], area, i))
        return out, lab, stats

    def _refine(self, hsv, lab, stats, i, spec):
        """Sub-pixel centre: a centroid weighted by how well each pixel near the
        blob matches the marker's colour (hue distance and saturation), which
        removes the bias of a thresholded mask at blurred, compressed edges."""
        cv2 = self.cv2
        x, y, w, h = (int(stats[i, j]) for j in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                 cv2.CC_STAT_HEIGHT))
        pad = 3
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, lab.shape[1]), min(y + h + pad, lab.shape[0])
        reg = cv2.dilate((lab[y0:y1, x0:x1] == i).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(float)
        sub = hsv[y0:y1, x0:x1].astype(float)
        lo, hi = np.array(spec.hsv_lo, float), np.array(spec.hsv_hi, float)
        width = ((hi[0] - lo[0]) % 180) / 2.0 + 4.0
        centre = (lo[0] + ((hi[0] - lo[0]) % 180) / 2.0) % 180
        dh = np.abs(((sub[..., 0] - centre + 90.0) % 180.0) - 90.0)
        s_lo = 0.6 * lo[1]
        wgt = np.clip(1.0 - dh / width, 0, 1) * np.clip((sub[..., 1] - s_lo) / (255.0 - s_lo), 0, 1) * reg
        tot = wgt.sum()
        if tot <= 0:
            return None
        ys, xs = np.mgrid[y0:y1, x0:x1]
        return float((wgt * xs).sum() / tot), float((wgt * ys).sum() / tot)

    def _predict(self, h: _History):
        if not h.uv:
            return None, np.inf
        k1, u1, v1 = h.uv[-1]
        age = self.k - k1
        if len(h.uv) >= 2 and h.uv[-2][0] == k1 - 1:
            _, u0, v0 = h.uv[-2]
            vel = np.array([u1 - u0, v1 - v0])
        else:
            vel = np.zeros(2)
        return np.array([u1, v1]) + vel * age, self.gate_px * (1 + 0.5 * (age - 1))

    def _geom_ok(self, name, xy, found):
        if self.geometry is None:
            return True
        A, lengths = self.geometry
        anchors = {"knee": ("ankle", A)}
        prev = {"hip": "knee", "shoulder": "hip"}
        ok = True
        if name == "knee":
            L = lengths.get(("ankle", "knee"))
            ok &= L is None or abs(np.linalg.norm(xy - A) - L) < self.length_tol
        elif name in prev and prev[name] in found and np.isfinite(found[prev[name]]).all():
            L = lengths.get((prev[name], name))
            ok &= L is None or abs(np.linalg.norm(xy - found[prev[name]]) - L) < self.length_tol
        del anchors
        return bool(ok)

    def _search(self, bgr, spec, hist, xy_out, box):
        """The marker in one region of the frame (box = x0, y0, x1, y1; the whole
        frame to acquire): its (u, v, area, xy) or None, and whether the chosen
        blob touches the region's edge (then only the whole frame can tell)."""
        cv2 = self.cv2
        x0, y0, x1, y1 = box
        hsv = cv2.cvtColor(bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV)
        cands, lab, stats = self._candidates(self._mask(hsv, spec, x0, y0))
        cands = [(u + x0, v + y0, area, i) for (u, v, area, i) in cands]
        med_area = np.median(hist.areas[-30:]) if len(hist.areas) >= 3 else None
        pred, gate = self._predict(hist)
        best, best_d = None, np.inf
        for (u, v, area, i) in cands:
            if med_area is not None and not (0.35 * med_area <= area <= 3.0 * med_area):
                continue
            xy = to_chair(self.H, [[u, v]])[0]
            if not self._geom_ok(spec.name, xy, xy_out):
                continue
            d = np.hypot(u - pred[0], v - pred[1]) if pred is not None else -area
            if pred is not None and d > gate:
                continue
            if d < best_d:
                best, best_d = (u, v, area, xy, i), d
        if best is None and pred is not None and cands:
            # lost track for long: accept a geometry-consistent blob anywhere
            age = self.k - hist.uv[-1][0]
            if age > 15:
                for (u, v, area, i) in cands:
                    xy = to_chair(self.H, [[u, v]])[0]
                    if self._geom_ok(spec.name, xy, xy_out) and (best is None or area > best[2]):
                        best = (u, v, area, xy, i)
        if best is None:
            return None, False
        u, v, area, xy, i = best
        st = stats[i]
        edge = (st[0] == 0 and x0 > 0) or (st[1] == 0 and y0 > 0) or \
            (st[0] + st[2] >= x1 - x0 and x1 < bgr.shape[1]) or (st[1] + st[3] >= y1 - y0 and y1 < bgr.shape[0])
        ref = self._refine(hsv, lab, stats, i, spec)
        if ref is not None:
            u, v = ref[0] + x0, ref[1] + y0
            xy = to_chair(self.H, [[u, v]])[0]
        return (u, v, area, xy), bool(edge)

    def _region(self, hist, shape):
        """The box around a marker's prediction that holds every blob its gate
        admits (None: no recent sighting, search the whole frame)."""
        pred, gate = self._predict(hist)
        if pred is None or self.k - hist.uv[-1][0] > 15 or not np.isfinite(pred).all():
            return None
        size = np.sqrt(3.0 * max(hist.areas[-30:])) if hist.areas else 20.0
        r = gate + size + 8.0
        h, w = shape[:2]
        x0, y0 = int(max(pred[0] - r, 0)), int(max(pred[1] - r, 0))
        x1, y1 = int(min(pred[0] + r + 1, w)), int(min(pred[1] + r + 1, h))
        if x1 - x0 < 4 or y1 - y0 < 4:
            return None
        return x0, y0, x1, y1

    def process(self, frame_bgr):
        """Detect all markers in one BGR frame: ({name: (u, v)}, {name: (x, y)}, LED brightness).

        Each marker is searched in the region around its prediction that its
        gate allows (the whole frame only to acquire it, to re-acquire it
        after 15 frames unseen, or when the blob found touches the region's
        edge), so a frame costs a few small regions, not three full frames.
        """
        cv2 = self.cv2
        x, y, w, h = self.roi
        full = (0, 0, frame_bgr.shape[1], frame_bgr.shape[0])
        if w > 0 and h > 0:
            led = float(cv2.cvtColor(frame_bgr[y:y + h, x:x + w], cv2.COLOR_BGR2HSV)[..., 2].mean())
        else:
            led = np.nan
        uv_out, xy_out = {}, {}
        order = sorted(self.specs, key=lambda s: MARKER_ORDER.index(s.name) if s.name in MARKER_ORDER else 99)
        for spec in order:
            hist = self.hist[spec.name]
            box = self._region(hist, frame_bgr.shape) if self.regions else None
            found, edge = self._search(frame_bgr, spec, hist, xy_out, box or full)
            if box is not None and edge:
                found, _ = self._search(frame_bgr, spec, hist, xy_out, full)
            if box is not None:
                self.region_searches += 1
            else:
                self.full_searches += 1
            if found is None:
                uv_out[spec.name] = np.array([np.nan, np.nan]); xy_out[spec.name] = np.array([np.nan, np.nan])
                continue
            u, v, area, xy = found
            hist.uv.append((self.k, u, v)); hist.areas.append(area)
            if len(hist.uv) > 64:          # bounded history: the same cost per frame all session long
                del hist.uv[:32], hist.areas[:32]
            uv_out[spec.name] = np.array([u, v]); xy_out[spec.name] = xy
        self.k += 1
        return uv_out, xy_out, led
