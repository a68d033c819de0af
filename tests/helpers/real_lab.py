"""The vendored real recordings (tests/data/real-lab), decompressed on demand
into one temporary folder per test session."""
from __future__ import annotations

import lzma
import zipfile
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "data" / "real-lab"


def real_file(name: str, into: Path) -> Path:
    """``name`` ("opensim-core/walking2.c3d", "kineticstoolkit/walk.c3d") as a
    plain file under ``into`` (decompressed once)."""
    out = into / name
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    xz = DATA / f"{name}.xz"
    if xz.exists():
        out.write_bytes(lzma.decompress(xz.read_bytes()))
        return out
    with zipfile.ZipFile(DATA / f"{name}.zip") as z:
        out.write_bytes(z.read(Path(name).name))
    return out
