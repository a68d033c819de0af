"""The operator's figure during a live session: a separate process that
redraws the last seconds of live.csv (forces with their bands, scrolling)
into a PNG every ``period`` seconds, so drawing never costs the estimator
latency.  ``python -m seatforce.live.monitor live.csv live.png [period] [window]``;
it stops when the parent (the live session) has gone.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

SHOWN = (("F_aN", "F_BN", "F_CN"), ("F_aT", "F_BT", "F_CT"), ("tau_k", "tau_h"))


def _read(path):
    with open(path) as fh:
        lines = fh.read().splitlines()
    if len(lines) < 3:
        return None
    header = lines[0].split(",")
    body = [ln for ln in lines[1:] if ln.count(",") == len(header) - 1]   # skip a half-written last line
    data = np.genfromtxt(body, delimiter=",")
    data = np.atleast_2d(data)
    return {h: data[:, i] for i, h in enumerate(header)}


def draw(csv_path, png_path, *, window_s: float = 10.0) -> bool:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    cols = _read(csv_path)
    if cols is None:
        return False
    t = cols["time"]
    keep = t >= t[-1] - window_s
    fig, axes = plt.subplots(len(SHOWN), 1, figsize=(8, 7), sharex=True)
    for ax, names in zip(axes, SHOWN):
        for q in names:
            (ln,) = ax.plot(t[keep], cols[q][keep], lw=1.3, label=q)
            if f"{q}_lo" in cols:
                ax.fill_between(t[keep], cols[f"{q}_lo"][keep], cols[f"{q}_hi"][keep], color=ln.get_color(),
                                alpha=0.2, lw=0)
        ax.legend(fontsize=8, loc="upper left", ncol=3)
        ax.set_ylabel("N m" if names[0].startswith("tau") else "N")
    lat = cols.get("latency_s")
    title = f"live: t = {t[-1]:.2f} s"
    if lat is not None and np.isfinite(lat[keep]).any():
        title += f", latency median {1000 * np.nanmedian(lat[keep]):.0f} ms"
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    from ..writers.csv import write_file_atomic

    try:       # a uniquely named temporary beside it, renamed into place: never a half-drawn PNG
        write_file_atomic(png_path, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    finally:
        plt.close(fig)
    return True


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    csv_path, png_path = argv[0], argv[1]
    period = float(argv[2]) if len(argv) > 2 else 2.0
    window = float(argv[3]) if len(argv) > 3 else 10.0
    parent = os.getppid()
    while True:
        try:
            draw(csv_path, png_path, window_s=window)
        except (OSError, ValueError):
            pass               # the file is being written: try again next time
        for _ in range(int(period * 10)):
            time.sleep(0.1)
            if os.getppid() != parent:
                return 0


if __name__ == "__main__":
    sys.exit(main())
