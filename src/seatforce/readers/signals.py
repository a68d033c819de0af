"""Named channels at one clock (C3D analogs, MOT columns), and the hint a
reader gives for a name it cannot find."""
from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import numpy as np

from ..errors import TrialError


def nearest(name: str, known, *, what: str, n: int = 5) -> str:
    """The hint after "not in the file": the ``n`` known names closest to
    ``name`` (difflib, ignoring case and a subject prefix), else a few of them."""
    known = list(dict.fromkeys(k for k in known if k))
    if not known:
        return f"it has no {what}s"
    folded = {}
    for k in known:
        folded.setdefault(k.lower(), k)
        folded.setdefault(k.rsplit(":", 1)[-1].lower(), k)
    close = [folded[c] for c in difflib.get_close_matches(name.lower(), list(folded), n=2 * n, cutoff=0.5)]
    close = list(dict.fromkeys(close))[:n]
    if close:
        return "nearest: " + ", ".join(close)
    return f"it has {len(known)} {what}s, e.g. " + ", ".join(known[:n])


@dataclass(frozen=True)
class Signals:
    """Channels sampled at one clock: ``t`` (n,) s, ``values[label]`` (n,) as
    the file stores them, ``units[label]`` as the file gives it ('' when it
    gives none).  ``unscaled``: C3D channels beyond ANALOG:SCALE / OFFSET
    (read with scale 1, offset 0); ``duplicates``: labels given to more than
    one channel (none of them is taken)."""

    path: str
    t: np.ndarray
    values: dict[str, np.ndarray]
    units: dict[str, str]
    unscaled: frozenset = field(default_factory=frozenset)
    duplicates: frozenset = field(default_factory=frozenset)

    def get(self, label: str, *, what: str = "channel") -> np.ndarray:
        """A channel by label; a leading '-' negates it."""
        sign, name = (-1.0, label[1:]) if label.startswith("-") else (1.0, label)
        if name in self.duplicates:
            raise TrialError(f"{self.path}: {what} {name!r}", "labels more than one channel: rename one in the file")
        if name not in self.values:
            raise TrialError(f"{self.path}: {what} {name!r}",
                             f"not in the file ({nearest(name, self.values, what=what)})")
        return sign * self.values[name]
