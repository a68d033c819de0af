"""Writing lab recordings: C3D (ezc3d), TRC and OpenSim Storage (.mot/.sto),
as ``simulate-lab`` and ``export-opensim`` write them."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..readers.lab import LENGTH_UNITS
from .csv import write_atomic, write_file_atomic


def write_c3d(path, t_markers, markers: dict, *, analog_rate=None, analog: dict | None = None,
              analog_units: dict | None = None, unit: str = "mm", platforms=()) -> None:
    """Write markers (label -> (n, 3) m, NaN = missing) and analog channels
    (label -> (k,), at ``analog_rate``, an integer multiple of the marker
    rate; units ``analog_units[label]``, default "N") as a C3D file with ezc3d.

    platforms : type-2 force platforms, each a dict with ``channels`` (the six
        analog labels Fx, Fy, Fz, Mx, My, Mz, moments in N mm), ``corners``
        (4, 3) and ``origin`` (3,) in mm (C3D FORCE_PLATFORM parameters).
    """
    import ezc3d
    t_markers = np.asarray(t_markers, float)
    rate = 1.0 / float(np.median(np.diff(t_markers)))
    c = ezc3d.c3d()
    labels = list(markers)
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = [unit]
    pts = np.ones((4, len(labels), t_markers.size))
    for j, lab in enumerate(labels):
        pts[:3, j, :] = np.asarray(markers[lab], float).T / LENGTH_UNITS[unit]
    c["data"]["points"] = pts
    if analog:
        names = list(analog)
        c["parameters"]["ANALOG"]["RATE"]["value"] = [float(analog_rate)]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(names)
        c["parameters"]["ANALOG"]["UNITS"]["value"] = tuple((analog_units or {}).get(k, "N") for k in names)
        c["data"]["analogs"] = np.stack([np.asarray(analog[k], float) for k in names])[None]
    if platforms:
        fp = c["parameters"]["FORCE_PLATFORM"]
        fp["USED"]["value"] = np.array([len(platforms)])
        fp["TYPE"]["value"] = np.array([2] * len(platforms))
        fp["ZERO"]["value"] = np.array([1, 0])
        fp["CHANNEL"]["value"] = np.array([[names.index(ch) + 1 for ch in pl["channels"]] for pl in platforms]).T
        fp["CORNERS"]["value"] = np.stack([np.asarray(pl["corners"], float).T for pl in platforms], 2)
        fp["ORIGIN"]["value"] = np.stack([np.asarray(pl["origin"], float) for pl in platforms], 1)
    write_file_atomic(path, lambda tmp: c.write(tmp))


def write_trc(path, t, markers: dict, *, unit: str = "mm") -> None:
    """Write markers (label -> (n, 3) m; a missing one is written NaN, as OpenSim does) as a TRC file."""
    path = Path(path)
    t = np.asarray(t, float)
    labels = list(markers)
    rate = 1.0 / float(np.median(np.diff(t)))
    n = t.size
    out = ["PathFileType\t4\t(X/Y/Z)\t" + path.name,
           "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
           f"{rate:.10g}\t{rate:.10g}\t{n}\t{len(labels)}\t{unit}\t{rate:.10g}\t1\t{n}",
           "Frame#\tTime\t" + "\t".join(f"{nm}\t\t" for nm in labels),
           "\t\t" + "\t".join(f"X{j + 1}\tY{j + 1}\tZ{j + 1}" for j in range(len(labels))),
           ""]
    s = 1.0 / LENGTH_UNITS[unit]
    cols = [np.asarray(markers[nm], float) * s for nm in labels]
    for i in range(n):
        f = [str(i + 1), f"{t[i]:.10g}"]
        for p in cols:
            f += ["NaN" if not np.isfinite(v) else f"{v:.10g}" for v in p[i]]
        out.append("\t".join(f))
    _write_text(path, "\n".join(out) + "\n")


def _write_text(path, text: str) -> None:
    write_atomic(path, [text])


def write_storage(path, columns: dict[str, np.ndarray], *, in_degrees: bool = False, name: str | None = None) -> None:
    """Write an OpenSim .mot/.sto file (``time`` first), as OpenSim's own
    STOFileAdapter reads it."""
    path = Path(path)
    labels = list(columns)
    if labels[0] != "time":
        raise ValueError("the first column must be time")
    data = np.stack([np.asarray(columns[k], float) for k in labels], 1)
    out = [name or path.stem, "version=1", f"nRows={data.shape[0]}", f"nColumns={data.shape[1]}",
           f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(labels)]
    txt = np.char.mod("%.12g", data)
    out += ["\t".join(r) for r in txt]
    _write_text(path, "\n".join(out) + "\n")
