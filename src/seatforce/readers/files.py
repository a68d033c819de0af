"""What kind of file system object a path is, for inputs that must be regular files."""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import TrialError


def _kind(path) -> str:
    """What is at ``path``: "missing", "file", "directory", "FIFO", "device", "other",
    or "error: <why>" when the path itself cannot be followed."""
    import stat
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return "missing"
    except NotADirectoryError:
        return "error: a part of the path is a file, not a directory"
    except OSError as exc:
        return f"error: {exc.strerror or exc}"
    for test, name in ((stat.S_ISREG, "file"), (stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "FIFO"),
                       (stat.S_ISCHR, "device"), (stat.S_ISBLK, "device")):
        if test(mode):
            return name
    return "other"


def _describe(p: Path) -> str | None:
    """Why an existing path cannot be replaced by an output file (None: it can)."""
    k = _kind(p)
    if k in ("missing", "file"):
        return None
    if k.startswith("error: "):
        return f"cannot write here: {k[7:]}"
    if k == "directory":
        return "is a directory, expected a file name"
    return "exists and is not a regular file (a device, FIFO or socket)"


def input_kind(path) -> str | None:
    """None if ``path`` is a readable regular file, else why not (one phrase)."""
    k = _kind(path)
    if k == "file":
        return None if os.access(path, os.R_OK) else "cannot read: permission denied"
    if k == "missing":
        return "no such file"
    if k.startswith("error: "):
        return f"no such file ({k[7:]})"
    if k == "other":
        return "is not a regular file"
    return f"is a {k}, expected a {'' if k == 'directory' else 'regular '}file"


def require_file(path) -> None:
    """Raise TrialError unless ``path`` is a readable regular file."""
    why = input_kind(path)
    if why is not None:
        raise TrialError(path, why)


def _same(a: Path, b: Path) -> bool:
    try:
        if a.resolve() == b.resolve():
            return True
    except (OSError, RuntimeError):
        pass
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
