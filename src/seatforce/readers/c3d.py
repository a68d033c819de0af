"""The C3D file format, read with numpy alone (c3d.org, "The C3D File Format
User Guide"): the header, the parameter section and the 3D/analog data, in
all three processor formats (Intel, DEC, MIPS) and both storage formats
(16-bit integers scaled by ``POINT:SCALE``, or 32-bit floats).

This module knows bytes, not biomechanics: it returns the numbers the file
stores, analog channels already scaled by ``ANALOG:OFFSET``, ``SCALE`` and
``GEN_SCALE`` (C3D: value = (raw - OFFSET) * SCALE * GEN_SCALE).  What they
mean (markers, units, force platforms, events) is :mod:`seatforce.readers.lab`'s.

Every inconsistency that would make the numbers wrong is a :class:`TrialError`
naming the file, the parameter or the byte, and what was expected; the ones
a reader can resolve (a header frame count that disagrees with
``POINT:FRAMES``, ``USED`` counts that disagree with the header) are resolved
as documented and said in :attr:`C3DData.warnings`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TrialError

PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
"""Processor type byte (parameter section, byte 4) -> name: Intel and DEC
store integers little-endian, MIPS (SGI) big-endian; DEC stores VAX F floats."""

BLOCK = 512
"""A C3D file is made of 512-byte blocks; header word 1 and POINT:DATA_START count them from 1."""

SATURATED = 65535
"""A header frame number at this value cannot say the frame count (more than 65535 frames)."""


@dataclass(frozen=True)
class Param:
    """One C3D parameter: ``kind`` -1 (characters), 1 (bytes), 2 (16-bit
    integers) or 4 (floats); ``dims`` as stored (first index fastest);
    ``values``: a tuple of strings for characters (one per string, trailing
    blanks and NULs removed), else a numpy array of shape ``dims``."""

    kind: int
    dims: tuple[int, ...]
    values: tuple[str, ...] | np.ndarray


@dataclass(frozen=True)
class C3DHeader:
    """The header block (words counted from 1 as in the C3D guide)."""

    processor: str              # "Intel" | "DEC" | "MIPS"
    n_points: int               # word 2
    analog_words: int           # word 3: analog samples per frame, all channels
    first_frame: int            # word 4, 1-based
    last_frame: int             # word 5
    scale: float                # words 7-8: negative for float storage
    data_start: int             # word 9: first block of the data section
    samples_per_frame: int      # word 10: analog samples per channel per frame
    rate: float                 # words 11-12: 3D frame rate, Hz


@dataclass(frozen=True)
class C3DData:
    """A C3D file's content.

    points : (n, P, 4) float, x y z in POINT:UNITS and the residual word
        (negative: the sample is not valid); analogs : (n * spf, A) float,
        scaled; rate : 3D frames per second (POINT:RATE); analog_rate :
        samples per second per channel (rate * spf); params[group][name].
    """

    path: str
    header: C3DHeader
    params: dict[str, dict[str, Param]]
    points: np.ndarray
    analogs: np.ndarray
    rate: float
    analog_rate: float
    warnings: tuple[str, ...]

    def get(self, group: str, name: str) -> Param | None:
        """The parameter GROUP:NAME, or None."""
        return self.params.get(group, {}).get(name)

    def strings(self, group: str, name: str) -> tuple[str, ...]:
        """See :func:`param_strings`."""
        return param_strings(self.params, group, name, path=self.path)

    def numbers(self, group: str, name: str) -> np.ndarray:
        """See :func:`param_numbers`."""
        return param_numbers(self.params, group, name, path=self.path)

    def number(self, group: str, name: str) -> float | None:
        """The first value of a numeric parameter, or None when absent or empty."""
        v = self.numbers(group, name)
        return float(v[0]) if v.size else None


def param_strings(params, group: str, name: str, *, path: str = "") -> tuple[str, ...]:
    """A character parameter's strings, followed by those of ``NAME2``,
    ``NAME3``, ... (C3D: labels beyond 255 continue in LABELS2, ...); () when
    absent.  A numeric parameter of that name is a TrialError."""
    out: list[str] = []
    for key in _continued(params.get(group, {}), name):
        p = params[group][key]
        if p.kind != -1:
            raise TrialError(f"{path}: parameter {group}:{key}", "expected characters, found numbers")
        out += list(p.values)
    return tuple(out)


def param_numbers(params, group: str, name: str, *, path: str = "") -> np.ndarray:
    """A numeric parameter (then NAME2, NAME3, ...) flattened in storage
    order, as floats; empty when absent.  Characters are a TrialError."""
    parts = []
    for key in _continued(params.get(group, {}), name):
        p = params[group][key]
        if p.kind == -1:
            raise TrialError(f"{path}: parameter {group}:{key}", "expected numbers, found characters")
        parts.append(np.asarray(p.values, float).ravel(order="F"))
    return np.concatenate(parts) if parts else np.zeros(0)


def _continued(group: dict, name: str) -> list[str]:
    keys = [name] if name in group else []
    k = 2
    while keys and f"{name}{k}" in group:
        keys.append(f"{name}{k}")
        k += 1
    return keys


# ---------------------------------------------------------------- numbers in three processor formats

def _ints(buf: bytes, processor: str, dtype: str) -> np.ndarray:
    """Integers of ``dtype`` ('i2', 'u2', 'i1', ...) in the processor's byte order."""
    order = ">" if processor == "MIPS" else "<"
    return np.frombuffer(buf, dtype=np.dtype(order + dtype) if dtype[-1] != "1" else dtype).astype(np.int64)


def _floats(buf: bytes, processor: str) -> np.ndarray:
    """32-bit floats as float64: IEEE little-endian (Intel), big-endian (MIPS),
    or VAX F floats (DEC: the two 16-bit halves swapped and the exponent
    biased by 2 more than IEEE's, i.e. the IEEE reading divided by 4)."""
    with np.errstate(over="ignore", invalid="ignore"):      # a signalling NaN in the file stays a NaN
        if processor in ("MIPS", "Intel"):
            return np.frombuffer(buf, dtype=">f4" if processor == "MIPS" else "<f4").astype(float)
        b = np.frombuffer(buf, dtype=np.uint8).reshape(-1, 4)
        swapped = np.ascontiguousarray(b[:, [2, 3, 0, 1]])
        return swapped.view("<f4").ravel().astype(float) / 4.0


def _signed(byte: int) -> int:
    """A byte as a signed 8-bit integer."""
    return byte - 256 if byte > 127 else byte


def _text(raw: bytes) -> str:
    s = raw.rstrip(b"\x00 ").decode("utf-8", errors="strict") if _is_utf8(raw) else raw.decode("latin-1")
    return s.rstrip("\x00 ").strip()


def _is_utf8(raw: bytes) -> bool:
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


# ---------------------------------------------------------------- header and parameters

def _header(path: str, data: bytes) -> C3DHeader:
    if len(data) < BLOCK:
        raise TrialError(path, f"not a readable C3D file: {len(data)} bytes, shorter than its 512-byte header")
    if data[1] != 0x50:
        raise TrialError(path, f"not a readable C3D file: header byte 2 is {data[1]}, expected 80 (0x50)")
    pstart = (data[0] - 1) * BLOCK
    if data[0] < 2 or pstart + 4 > len(data):
        raise TrialError(path, f"not a readable C3D file: header word 1 puts the parameters at block {data[0]}")
    proc = data[pstart + 3]
    if proc not in PROCESSORS:
        raise TrialError(f"{path}: parameter section byte 4",
                         f"processor type {proc}, expected 84 (Intel), 85 (DEC) or 86 (MIPS)")
    p = PROCESSORS[proc]
    w = _ints(data[:20], p, "u2")
    f = _floats(data[12:16] + data[20:24], p)
    return C3DHeader(p, int(w[1]), int(w[2]), int(w[3]), int(w[4]), float(f[0]), int(w[8]), int(w[9]), float(f[1]))


def _parameters(path: str, data: bytes, processor: str) -> dict[str, dict[str, Param]]:
    """The parameter section: group id -> name, then each parameter under its group."""
    start = (data[0] - 1) * BLOCK
    end = min(len(data), start + max(int(data[start + 2]), 1) * BLOCK)
    pos = start + 4
    groups: dict[int, str] = {}
    found: list[tuple[int, str, Param]] = []
    while pos + 2 <= end:
        nlen, gid = _signed(data[pos]), _signed(data[pos + 1])
        if nlen == 0 or gid == 0:
            break
        name_end = pos + 2 + abs(nlen)
        if name_end + 2 > end:
            raise TrialError(f"{path}: parameter section byte {pos - start}", "entry runs past the section")
        name = "".join(ch if ch.isprintable() else "?" for ch in data[pos + 2:name_end].decode("latin-1")).strip().upper()
        step = int(_ints(data[name_end:name_end + 2], processor, "i2")[0])
        if gid < 0:
            groups[-gid] = name
        else:
            found.append((gid, name, _param(path, data, name_end + 2, end, processor, name)))
        if step <= 0:
            break
        pos = name_end + step
    out: dict[str, dict[str, Param]] = {g: {} for g in groups.values()}
    for gid, name, prm in found:
        out.setdefault(groups.get(gid, f"GROUP{gid}"), {})[name] = prm
    return out


def _param(path: str, data: bytes, pos: int, end: int, processor: str, name: str) -> Param:
    if pos + 2 > end:
        raise TrialError(f"{path}: parameter {name}", "truncated")
    kind, ndim = _signed(data[pos]), int(data[pos + 1])
    if kind not in (-1, 1, 2, 4):
        raise TrialError(f"{path}: parameter {name}", f"data type {kind}, expected -1, 1, 2 or 4")
    dims = tuple(int(x) for x in data[pos + 2:pos + 2 + ndim])
    if ndim > 7:                    # C3D parameters have at most 7 dimensions
        raise TrialError(f"{path}: parameter {name}", f"{ndim} dimensions, at most 7 expected")
    size = abs(kind) * math.prod(dims)
    raw = data[pos + 2 + ndim:pos + 2 + ndim + size]
    if len(raw) < size:
        raise TrialError(f"{path}: parameter {name}", f"holds {len(raw)} bytes, its dimensions {dims} need {size}")
    if kind == -1:
        if not dims:
            return Param(kind, dims, (_text(raw),))
        n = dims[0]
        return Param(kind, dims, tuple(_text(raw[i:i + n]) for i in range(0, len(raw), n)) if n else ())
    if kind == 4:
        vals = _floats(raw, processor)
    else:
        vals = _ints(raw, processor, "i2" if kind == 2 else "i1")
    return Param(kind, dims, vals.reshape(dims, order="F") if dims else vals.reshape(()))


# ---------------------------------------------------------------- frames

def _first(params, group: str, name: str) -> float | None:
    """The first value of a numeric parameter (16-bit integers read unsigned:
    C3D counts), or None when absent, empty or characters."""
    p = params.get(group, {}).get(name)
    if p is None or p.kind == -1 or not np.size(p.values):
        return None
    v = float(np.ravel(p.values)[0])
    return v % 65536 if p.kind == 2 else v


def _frame_count(path: str, h: C3DHeader, params, warnings: list[str]) -> int:
    """Frames to read: POINT:FRAMES when present (trusted over the header,
    whose 16-bit words cannot count beyond 65535 and which some writers do
    not update; POINT:LONG_FRAMES when POINT:FRAMES is saturated), else the
    header's last - first + 1."""
    n_head = h.last_frame - h.first_frame + 1 if h.last_frame >= h.first_frame else 0
    v = _first(params, "POINT", "FRAMES")
    if v is not None and (v >= SATURATED or n_head >= SATURATED):
        v = _first(params, "POINT", "LONG_FRAMES") or v
    if v is None:
        return n_head
    n = int(round(v))
    if n != n_head and h.last_frame < SATURATED:
        warnings.append(f"{path}: the header's frames {h.first_frame} to {h.last_frame} make {n_head} frames, "
                        f"POINT:FRAMES says {n}: {n} read (POINT:FRAMES)")
    return n


def _point_scale(params, h: C3DHeader) -> float:
    """POINT:SCALE (the header's copy when the parameter is absent)."""
    p = params.get("POINT", {}).get("SCALE")
    return float(np.ravel(p.values)[0]) if p is not None and p.kind in (2, 4) and np.size(p.values) else h.scale


def _storage(path: str, h: C3DHeader, params) -> tuple[bool, int]:
    """(float storage?, word size in bytes): POINT:SCALE < 0 means floats."""
    scale = _point_scale(params, h)
    if (scale < 0) != (h.scale < 0) and h.scale != 0:
        raise TrialError(f"{path}: parameter POINT:SCALE",
                         f"{scale:g} and the header's {h.scale:g} disagree on integer or float storage")
    return scale < 0, 4 if scale < 0 else 2


def _counts(path: str, h: C3DHeader, params, warnings: list[str]) -> tuple[int, int, int]:
    """(points, analog channels, analog samples per frame) as the data are laid
    out (the header's words 2, 3 and 10), checked against POINT:USED and
    ANALOG:USED."""
    spf = h.samples_per_frame
    if h.analog_words and (spf <= 0 or h.analog_words % spf):
        raise TrialError(f"{path}: header words 3 and 10", f"{h.analog_words} analog samples per frame is not a "
                         f"whole number of channels at {spf} samples per channel")
    n_an = h.analog_words // spf if spf > 0 else 0
    for group, n in (("POINT", h.n_points), ("ANALOG", n_an)):
        u = _first(params, group, "USED")
        if u is not None and int(u) != n:
            warnings.append(f"{path}: {group}:USED says {int(u)}, the data hold {n} per frame (header): {n} read")
    return h.n_points, n_an, spf if n_an else 0


def read_c3d_file(path) -> C3DData:
    """Read a C3D file: header, parameters and every frame (see :class:`C3DData`).

    Raises TrialError for a file that is not C3D, is truncated (fewer frames
    than announced) or whose layout contradicts itself.
    """
    p = Path(path)
    where = str(path)
    if not p.is_file():
        raise TrialError(where, "no such file")
    data = p.read_bytes()
    h = _header(where, data)
    params = _parameters(where, data, h.processor)
    warnings: list[str] = []
    is_float, word = _storage(where, h, params)
    n_pts, n_an, spf = _counts(where, h, params, warnings)
    n = _frame_count(where, h, params, warnings)
    frame_bytes = word * (4 * n_pts + n_an * spf)
    offset = (h.data_start - 1) * BLOCK
    if h.data_start < 2 or (n and frame_bytes and offset >= len(data)):
        raise TrialError(f"{where}: header word 9", f"the data start at block {h.data_start}, past the file's end")
    held = (len(data) - offset) // frame_bytes if frame_bytes else n
    if held < n:
        raise TrialError(where, f"truncated or inconsistent: its header announces {n} frames, the file holds {held}")
    body = data[offset:offset + n * frame_bytes]
    points, analogs = _frames(body, h, params, (n, n_pts, n_an, spf), is_float)
    rate, analog_rate = _rates(where, h, params, spf, warnings)
    return C3DData(where, h, params, points, analogs, rate, analog_rate, tuple(warnings))


def _frames(body: bytes, h: C3DHeader, params, shape, is_float: bool):
    """(points (n, P, 4), scaled analogs (n * spf, A)) from the data section;
    integer coordinates are multiplied by |POINT:SCALE|, residual words kept."""
    n, n_pts, n_an, spf = shape
    width = 4 * n_pts + n_an * spf
    if is_float:
        words = _floats(body, h.processor).reshape(n, width)
    else:
        words = _ints(body, h.processor, "i2").reshape(n, width).astype(float)
    pts = words[:, :4 * n_pts].reshape(n, n_pts, 4).copy()
    an = words[:, 4 * n_pts:].reshape(n * spf, n_an) if n_an else np.zeros((n * spf, 0))
    unsigned = not is_float and _is_unsigned(params)
    if not is_float:
        pts[..., :3] *= abs(_point_scale(params, h))
        if unsigned:
            an = an % 65536                        # ANALOG:FORMAT "UNSIGNED": 0 to 65535
    return pts, _scale_analogs(an, params, unsigned=unsigned)


def _is_unsigned(params) -> bool:
    return any(s.upper() == "UNSIGNED" for s in param_strings(params, "ANALOG", "FORMAT"))


def _scale_analogs(an: np.ndarray, params, *, unsigned: bool) -> np.ndarray:
    """(raw - OFFSET) * SCALE * GEN_SCALE per channel; channels beyond the
    SCALE / OFFSET arrays are taken with SCALE 1 and OFFSET 0 (said by the
    lab reader when such a channel is used)."""
    k = an.shape[1]
    scale = np.ones(k)
    offset = np.zeros(k)
    s, o = param_numbers(params, "ANALOG", "SCALE"), param_numbers(params, "ANALOG", "OFFSET")
    scale[:min(k, s.size)] = s[:k]
    if unsigned:
        o = o % 65536            # 16-bit offsets of unsigned channels
    offset[:min(k, o.size)] = o[:k]
    gen = param_numbers(params, "ANALOG", "GEN_SCALE")
    g = float(gen[0]) if gen.size else 1.0
    return (an - offset) * (scale * g)


def _rates(path: str, h: C3DHeader, params, spf: int, warnings: list[str]) -> tuple[float, float]:
    """(POINT:RATE, analog rate): the analog rate is POINT:RATE times the
    samples per frame the data hold; ANALOG:RATE is checked against it."""
    pr = param_numbers(params, "POINT", "RATE")
    rate = float(pr[0]) if pr.size else h.rate
    if not (rate > 0 and math.isfinite(rate)):
        raise TrialError(f"{path}: parameter POINT:RATE", f"must be a rate > 0 Hz, got {rate:g}")
    if pr.size and h.rate > 0 and abs(h.rate - rate) > 1e-3 * rate:
        warnings.append(f"{path}: POINT:RATE {rate:g} Hz, the header says {h.rate:g} Hz: {rate:g} Hz used")
    a_rate = rate * spf
    ar = param_numbers(params, "ANALOG", "RATE")
    if spf and ar.size and abs(float(ar[0]) - a_rate) > 1e-6 * a_rate:
        warnings.append(f"{path}: ANALOG:RATE says {float(ar[0]):g} Hz, the data hold {spf} samples per frame at "
                        f"{rate:g} Hz: read at {a_rate:g} Hz")
    return rate, a_rate
