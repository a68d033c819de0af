"""Byte-level variants of a real (Intel) C3D file for the reader's tests,
written apart from seatforce's reader (c3d.org's layout, walked here on its
own): where each parameter's values lie, patching them in place, and the
same file in the DEC and MIPS processor formats."""
from __future__ import annotations

import struct

import numpy as np

BLOCK = 512


def parameters(data: bytes) -> dict:
    """(GROUP, NAME) -> (kind, dims, offset of the values) of an Intel file."""
    start = (data[0] - 1) * BLOCK
    pos, groups, found = start + 4, {}, []
    while True:
        nlen, gid = struct.unpack_from("<bb", data, pos)
        if nlen == 0 or gid == 0:
            break
        name = data[pos + 2:pos + 2 + abs(nlen)].decode("latin-1").upper()
        p = pos + 2 + abs(nlen)
        step = struct.unpack_from("<h", data, p)[0]
        if gid < 0:
            groups[-gid] = name
        else:
            kind, nd = struct.unpack_from("<bB", data, p + 2)
            dims = tuple(data[p + 4:p + 4 + nd])
            found.append((gid, name, kind, dims, p + 4 + nd))
        if step <= 0:
            break
        pos = p + step
    return {(groups[g], n): (k, d, o) for g, n, k, d, o in found}


def patch(data: bytes, group: str, name: str, index: int, value) -> bytes:
    """A copy with value ``index`` (flat, storage order) of GROUP:NAME
    replaced: a str (padded to the string length), an int or a float."""
    kind, dims, off = parameters(data)[(group, name)]
    b = bytearray(data)
    if kind == -1:
        n = dims[0]
        b[off + index * n:off + (index + 1) * n] = value.encode("latin-1").ljust(n)[:n]
    else:
        fmt = {1: "<b", 2: "<h", 4: "<f"}[kind]
        struct.pack_into(fmt, b, off + index * abs(kind), value)
    return bytes(b)


def words_format(data: bytes) -> tuple[int, int, int, int, float]:
    """(points, analog words per frame, frames, data offset, POINT:SCALE)."""
    n_pts, n_an, first, last = struct.unpack_from("<HHHH", data, 2)
    kind, _, off = parameters(data)[("POINT", "SCALE")]
    scale = struct.unpack_from("<f", data, off)[0]
    return n_pts, n_an, last - first + 1, (struct.unpack_from("<H", data, 16)[0] - 1) * BLOCK, scale


def set_analog(data: bytes, frame: int, sub: int, channel: int, value: float) -> bytes:
    """A float file with one analog sample (3D frame, sub-sample, channel) set."""
    n_pts, n_an, _, off, scale = words_format(data)
    assert scale < 0, "float files only"
    spf = struct.unpack_from("<H", data, 18)[0]
    n_ch = n_an // spf
    pos = off + frame * 4 * (4 * n_pts + n_an) + 4 * (4 * n_pts + sub * n_ch + channel)
    b = bytearray(data)
    struct.pack_into("<f", b, pos, value)
    return bytes(b)


def _floats_to(buf: bytes, proc: str) -> bytes:
    v = np.frombuffer(buf, "<f4")
    if proc == "MIPS":
        return v.astype(">f4").tobytes()
    b = np.frombuffer((v * 4).astype("<f4").tobytes(), np.uint8).reshape(-1, 4)   # DEC: IEEE x 4, halves swapped
    return np.ascontiguousarray(b[:, [2, 3, 0, 1]]).tobytes()


def _ints_to(buf: bytes, proc: str) -> bytes:
    return np.frombuffer(buf, "<i2").astype(">i2").tobytes() if proc == "MIPS" else buf


def to_processor(data: bytes, proc: str) -> bytes:
    """The same Intel file written for a DEC or MIPS (SGI) processor."""
    b = bytearray(data)
    for pos in list(range(2, 12, 2)) + [16, 18] + list(range(294, 304, 2)):      # header integer words
        b[pos:pos + 2] = _ints_to(bytes(data[pos:pos + 2]), proc)
    for pos in [12, 20] + list(range(304, 376, 4)):                            # scale, rate, event times
        b[pos:pos + 4] = _floats_to(bytes(data[pos:pos + 4]), proc)
    start = (data[0] - 1) * BLOCK
    b[start + 3] = {"DEC": 85, "MIPS": 86}[proc]
    pos = start + 4
    params = {o: (k, d) for k, d, o in parameters(data).values()}
    while True:
        nlen, gid = struct.unpack_from("<bb", data, pos)
        if nlen == 0 or gid == 0:
            break
        p = pos + 2 + abs(nlen)
        step = struct.unpack_from("<h", data, p)[0]
        b[p:p + 2] = _ints_to(bytes(data[p:p + 2]), proc)
        if gid > 0:
            nd = data[p + 3]
            kind, dims = params[p + 4 + nd]
            o, size = p + 4 + nd, abs(kind) * int(np.prod(dims))
            if kind == 2:
                b[o:o + size] = _ints_to(bytes(data[o:o + size]), proc)
            elif kind == 4:
                b[o:o + size] = _floats_to(bytes(data[o:o + size]), proc)
        if step <= 0:
            break
        pos = p + step
    n_pts, n_an, n, off, scale = words_format(data)
    size = n * (4 if scale < 0 else 2) * (4 * n_pts + n_an)
    conv = _floats_to if scale < 0 else _ints_to
    b[off:off + size] = conv(bytes(data[off:off + size]), proc)
    return bytes(b)


def drop_last_point(data: bytes) -> bytes:
    """A float file whose data hold one point fewer per frame (header word 2
    and POINT:USED lowered, the labels kept): more labels than points."""
    n_pts, n_an, n, off, scale = words_format(data)
    assert scale < 0, "float files only"
    frame = 4 * (4 * n_pts + n_an)
    body = b"".join(data[off + i * frame:off + i * frame + 16 * (n_pts - 1)]
                    + data[off + i * frame + 16 * n_pts:off + (i + 1) * frame] for i in range(n))
    b = bytearray(data[:off] + body)
    struct.pack_into("<H", b, 2, n_pts - 1)
    return patch(bytes(b), "POINT", "USED", 0, n_pts - 1)
