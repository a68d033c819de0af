"""Figures a person can look at.

Drawn on matplotlib ``Figure`` objects with the Agg canvas directly: importing
this module never touches pyplot or switches the user's backend.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from .quantities import QUANTITIES



def _subplots(nrows: int, ncols: int = 1, **kw):
    """A headless figure and its axes (like pyplot.subplots, without pyplot)."""
    figsize = kw.pop("figsize", None)
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, **kw)
    return fig, axes

_PANELS = (
    ("Footrest", ("F_aN", "F_aT"), "N"),
    ("Seat and back contacts", ("F_BN", "F_BT", "F_CN", "F_CT"), "N"),
    ("Joint forces", ("F_kx", "F_ky", "F_hx", "F_hy"), "N"),
    ("Joint torques", ("tau_k", "tau_h"), "N m"),
)


def save_figure(fig, path, dpi: int = 110) -> None:
    """Save a figure in the format its name's extension says (.png, .pdf, .svg)."""
    _save(fig, path, dpi)


def _save(fig, path, dpi: int) -> None:
    """Save in the format the output name's extension says (also for a staged
    output path, which has no extension of its own)."""
    from pathlib import Path
    suffix = getattr(path, "suffix", None) or Path(path).suffix
    fig.savefig(path, dpi=dpi, format=suffix.lstrip(".").lower() or "png")


def plot_forces(ident, path, *, truth: dict | None = None, title: str | None = None) -> None:
    """:func:`forces_figure` saved to ``path`` (.png, .pdf or .svg)."""
    _save(forces_figure(ident, truth=truth, title=title), path, 110)


def forces_figure(ident, *, truth: dict | None = None, title: str | None = None) -> Figure:
    """Forces and torques against time, with their 95 % bands where given,
    the measured footrest force, and optionally the truth (dashed)."""
    fig, axes = _subplots(len(_PANELS) + 1, 1, figsize=(9, 13), sharex=True)
    t = ident.time
    idx = {q: i for i, q in enumerate(QUANTITIES)}
    for ax, (name, qs, unit) in zip(axes, _PANELS):
        for q in qs:
            k = idx[q]
            (line,) = ax.plot(t, ident.x[:, k], lw=1.4, label=q)
            if ident.lo is not None:
                ax.fill_between(t, ident.lo[:, k], ident.hi[:, k], color=line.get_color(), alpha=0.2, lw=0)
            if truth is not None and q in truth:
                ax.plot(t, truth[q], ls="--", lw=1, color=line.get_color())
        if name == "Footrest" and np.isfinite(ident.F_aN_measured).any():
            ax.plot(t, ident.F_aN_measured, lw=0.6, color="0.5", label="F_aN measured")
        ax.axhline(0, color="0.8", lw=0.6)
        ax.set_ylabel(unit)
        ax.set_title(name, fontsize=10, loc="left")
        ax.legend(fontsize=8, ncol=5, loc="upper right")
    ax = axes[-1]
    for k in range(3):
        ax.plot(t, np.degrees(ident.state.theta[:, k]), label=f"theta{k + 1}")
    ax.set_ylabel("deg"); ax.set_xlabel("time (s)")
    ax.set_title("Smoothed segment angles", fontsize=10, loc="left")
    ax.legend(fontsize=8, ncol=3, loc="upper right")
    band = " with 95 % bands" if ident.lo is not None else ""
    fig.suptitle(title or f"{ident.report.trial}: --method {ident.report.method} "
                 f"--smoother {ident.report.smoother}{band}", fontsize=11)
    fig.tight_layout()
    return fig


def plot_overlay(frame_bgr, uv: dict, path, led_roi=None, *, title: str = "") -> None:
    """A video frame with the tracked markers drawn on it (missing: listed as not seen)."""
    fig, ax = _subplots(1, 1, figsize=(8, 6))
    ax.imshow(frame_bgr[..., ::-1])
    missing = []
    for k, (name, p) in enumerate(uv.items()):
        if np.isfinite(p).all():
            ax.plot(p[0], p[1], "+", ms=18, mew=1.5, color="white")
            ax.add_patch(Circle((p[0], p[1]), 12, fill=False, color="white", lw=1.2))
            ax.annotate(f"{name} ({p[0]:.1f}, {p[1]:.1f})", (p[0], p[1]), xytext=(14, -14),
                        textcoords="offset points", color="white", fontsize=9,
                        bbox=dict(facecolor="black", alpha=0.5, lw=0))
        else:
            missing.append(name)
    if led_roi is not None:
        x, y, w, h = led_roi
        ax.add_patch(Rectangle((x, y), w, h, fill=False, color="yellow", lw=1))
    ax.set_title(title + (f"; not seen: {', '.join(missing)}" if missing else ""), fontsize=10)
    ax.axis("off")
    fig.tight_layout()
    _save(fig, path, 100)


def plot_sensitivity(keys, rows, path, *, quantities=("F_aN", "F_aT", "F_BN", "F_CN", "tau_k", "tau_h")) -> None:
    """How each output's peak (with its 95 % band) moves with each varied parameter."""
    fig, axes = _subplots(len(quantities), len(keys), figsize=(4.2 * len(keys), 2.2 * len(quantities)),
                             squeeze=False, sharex="col")
    ok = [r for r in rows if r.get("status") == "ok"]
    for j, key in enumerate(keys):
        for i, q in enumerate(quantities):
            ax = axes[i, j]
            others = [k for k in keys if k != key]
            groups = {}
            for r in ok:
                groups.setdefault(tuple(r[k] for k in others), []).append(r)
            for g, rs in groups.items():
                rs = sorted(rs, key=lambda r: r[key])
                x = np.array([r[key] for r in rs]); y = np.array([r[f"peak_{q}"] for r in rs])
                b = np.array([r.get(f"band_{q}", np.nan) for r in rs]) / 2
                lab = ", ".join(f"{k}={v:g}" for k, v in zip(others, g)) if others else None
                ax.errorbar(x, y, yerr=np.where(np.isfinite(b), b, 0), marker="o", ms=3, capsize=2, lw=1,
                            label=lab)
            ax.set_ylabel(f"peak {q}", fontsize=8)
            if i == len(quantities) - 1:
                ax.set_xlabel(key)
            if i == 0 and 1 < len(groups) <= 6:
                ax.legend(fontsize=6)
    fig.suptitle("Sensitivity: peak value and its 95 % band", fontsize=10)
    fig.tight_layout()
    _save(fig, path, 100)
