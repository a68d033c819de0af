"""Thread-safe accumulators of what arrives live: force-plate samples and the
sync LED's brightness."""
from __future__ import annotations

import threading

import numpy as np

from ..io.forceplate import COUNTER_MODULUS


class ForceStream:
    """Decoded FootrestForce samples on the sample-slot clock (slot 0 = the
    first frame received = time zero).  Lost slots (counter jumps) and
    invalid ones (Status != 0) stay missing and are counted."""

    def __init__(self, message, fp):
        self.msg = message
        self.fp = fp
        self.lock = threading.Lock()
        self.first = None
        self.last_counter = None
        self.slot = -1
        self.F = {}            # slot -> N (NaN invalid)
        self.arrival = {}      # slot -> wall time
        self.lost = 0
        self.invalid = 0
        self.malformed = 0
        self.frames = 0

    def add(self, data: bytes, arrival: float) -> None:
        try:
            sig = self.msg.decode(data, decode_choices=False, scaling=False)
        except Exception:
            with self.lock:
                self.malformed += 1
            return
        c = int(sig["Counter"])
        with self.lock:
            self.frames += 1
            if self.first is None:
                self.first = c
                self.slot = 0
            else:
                step = (c - self.last_counter) % COUNTER_MODULUS
                if step == 0:
                    return
                self.lost += step - 1
                self.slot += step
            self.last_counter = c
            ok = int(sig["Status"]) == 0
            if not ok:
                self.invalid += 1
            self.F[self.slot] = (self.fp.gain_N_per_count * (float(sig["RawStrain"]) - self.fp.offset_counts)
                                 if ok else np.nan)
            self.arrival[self.slot] = arrival

    @property
    def t_last(self) -> float:
        with self.lock:
            return self.slot / self.fp.rate_hz if self.slot >= 0 else -np.inf

    def frame_mean(self, t0: float, t1: float):
        """Mean of the valid samples with t0 <= t < t1, their count, and the
        latest arrival time among them (NaN, 0, -inf when none)."""
        r = self.fp.rate_hz
        k0, k1 = int(np.ceil(t0 * r - 1e-9)), int(np.ceil(t1 * r - 1e-9))
        vals, arr = [], -np.inf
        with self.lock:
            for k in range(max(k0, 0), k1):
                if k in self.F:
                    arr = max(arr, self.arrival[k])
                    if np.isfinite(self.F[k]):
                        vals.append(self.F[k])
        if not vals:
            return np.nan, 0, arr
        return float(np.mean(vals)), len(vals), arr


class LedDetector:
    """The first lit frame, online: brighter than the running median of the
    frames before by more than ``min_step`` grey levels (and 6 robust sigmas)."""

    def __init__(self, *, min_step: float = 30.0):
        self.b = []
        self.k_led = None
        self.min_step = min_step

    def add(self, brightness: float) -> int | None:
        k = len(self.b)
        self.b.append(float(brightness))
        if self.k_led is None and k >= 2:
            prev = np.asarray(self.b[:-1])
            med = np.median(prev)
            mad = 1.4826 * np.median(np.abs(prev - med))
            if brightness > med + max(self.min_step, 6 * mad):
                self.k_led = k
        return self.k_led
