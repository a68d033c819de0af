"""Smooth prescribed motions with analytic derivatives."""
from __future__ import annotations

import numpy as np


def smoothstep(t, t0, t1):
    """Quintic (minimum-jerk) step from 0 at t0 to 1 at t1, with its first two
    time derivatives; each (n,)."""
    T = t1 - t0
    tau = np.clip((np.asarray(t, float) - t0) / T, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2 / T
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
    return s, ds, dds


def window_sine(t, t0, t1, amp, freq):
    """amp * sin(2 pi f (t - t0)) faded in and out by smoothsteps over [t0, t1]
    (fade of one period at each end); value and two derivatives."""
    t = np.asarray(t, float)
    fade = min(1.0 / freq, 0.5 * (t1 - t0))
    a, da, dda = smoothstep(t, t0, t0 + fade)
    b, db, ddb = smoothstep(t, t1 - fade, t1)
    w, dw, ddw = a - b, da - db, dda - ddb
    ph = 2 * np.pi * freq * (t - t0)
    om = 2 * np.pi * freq
    y, dy, ddy = amp * np.sin(ph), amp * om * np.cos(ph), -amp * om**2 * np.sin(ph)
    return w * y, dw * y + w * dy, ddw * y + 2 * dw * dy + w * ddy


class Profile:
    """A sum of scaled smoothsteps and windowed sines: value and derivatives at t."""

    def __init__(self, base: float):
        self.base = base
        self.terms = []

    def step(self, t0, t1, delta):
        self.terms.append(("step", t0, t1, delta))
        return self

    def sine(self, t0, t1, amp, freq):
        self.terms.append(("sine", t0, t1, amp, freq))
        return self

    def __call__(self, t):
        t = np.asarray(t, float)
        y = np.full(t.shape, self.base); dy = np.zeros(t.shape); ddy = np.zeros(t.shape)
        for term in self.terms:
            if term[0] == "step":
                s, ds, dds = smoothstep(t, term[1], term[2])
                y += term[3] * s; dy += term[3] * ds; ddy += term[3] * dds
            else:
                s, ds, dds = window_sine(t, *term[1:])
                y += s; dy += ds; ddy += dds
        return y, dy, ddy

    def progress(self, t, full: float):
        """Extension progress (0 at the base, 1 at base + full), clipped."""
        y, _, _ = self(t)
        return np.clip((y - self.base) / full, 0.0, 1.0)
