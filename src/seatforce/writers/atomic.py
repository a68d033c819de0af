"""All the outputs of a run appear together or not at all.

:class:`OutputSet` hands out a staging path for each final output.  On Linux
the staged file is an unnamed ``O_TMPFILE`` inode in the output's directory,
reached through ``/proc/self/fd/N``: a process killed at any moment (even by
SIGKILL) leaves nothing behind, because the file has no name until the run
succeeds and :meth:`OutputSet.commit` links every output into place.  Where
``O_TMPFILE`` is not available the staged file is a uniquely named hidden
temporary beside the output, removed on any failure, Ctrl-C or SIGTERM
(:func:`terminate_as_interrupt` turns SIGTERM into the same clean-up path).

:func:`check_outputs` refuses, before anything runs, an output path that is
empty, has an unsupported extension, is a directory or some other non-file,
lies in a missing or unwritable directory, equals another output, or is the
same file as one of the inputs.
"""
from __future__ import annotations

import contextvars
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Iterable

from ..errors import TrialError
from ..readers.files import _describe, _same


HOOK_ENV = "SEATFORCE_TEST_HOOK"
"""Tests only: the name of a point (``staged``) at which the writing process
stops and waits for a signal, after printing ``seatforce-hook: <point>``."""

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


class Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so that every clean-up path runs."""


def terminate_as_interrupt() -> None:
    """Install a SIGTERM handler that raises :class:`Terminated`."""
    def handler(signum, frame):
        raise Terminated()
    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:   # not the main thread (a test calling main() from a thread)
        pass


def hook(point: str) -> None:
    """Stop at a named point when the test hook asks for it (see HOOK_ENV)."""
    if os.environ.get(HOOK_ENV) == point:
        print(f"seatforce-hook: {point}", file=sys.stderr, flush=True)
        signal.pause()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


class StagedPath(os.PathLike):
    """A path a writer opens by name (``open``, ``savefig``, ``write_table``)
    to fill one output; ``final`` is where it will appear."""

    def __init__(self, fspath: str, final: Path):
        self._fspath = fspath
        self.final = final
        self.suffix = final.suffix

    def __fspath__(self) -> str:
        return self._fspath

    def __str__(self) -> str:
        return self._fspath

    def __repr__(self) -> str:
        return f"StagedPath({self.final})"


def _probe_dir(d: Path, label: str) -> None:
    """The directory exists and a file can be created in it."""
    if not d.exists():
        raise TrialError(label, f"no such directory {d}")
    if not d.is_dir():
        raise TrialError(label, f"{d} is not a directory")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".seatforce-probe-", dir=d)
    except OSError as exc:
        raise TrialError(label, f"cannot write in {d}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(tmp)


def check_outputs(outputs, inputs: Iterable = (), *, make_dirs: bool = False,
                  plots: Iterable[str] = ()) -> None:
    """Refuse bad output paths before anything runs.

    Parameters
    ----------
    outputs : option label (``-o``, ``--plot`` ...) -> path, or (label, path)
        pairs (several outputs of one option); None paths are skipped.
    inputs : every file the run reads; an output equal to one of them is refused.
    make_dirs : the output's directory may be missing (it is created at the end);
        its nearest existing ancestor must then be writable.
    plots : labels of outputs that are figures (extension .png, .pdf or .svg).
    """
    plots = set(plots)
    ins = [Path(p) for p in inputs if p is not None and str(p) != ""]
    seen: list[tuple[str, Path]] = []
    for label, raw in (outputs.items() if isinstance(outputs, dict) else outputs):
        if raw is None:
            continue
        if str(raw).strip() == "":
            raise TrialError(label, "empty file name")
        p = Path(raw)
        where = f"{label} {raw}"
        if label in plots and p.suffix.lower() not in PLOT_SUFFIXES:
            raise TrialError(where, f"unsupported figure format {p.suffix or '(none)'!r}: use "
                             + ", ".join(PLOT_SUFFIXES))
        why = _describe(p)
        if why:
            raise TrialError(where, why)
        for q in ins:
            if _same(p, q):
                raise TrialError(where, f"is the input file {q} of this run: choose another output name")
        for lab2, q in seen:
            if _same(p, q):
                raise TrialError(where, f"is also given as {lab2}")
        seen.append((label, p))
        d = p.parent
        if make_dirs:
            while not d.exists() and d != d.parent:
                d = d.parent
        _probe_dir(d, where)


def unnamed_staging(directory) -> bool:
    """Whether outputs in ``directory`` are staged unnamed (O_TMPFILE: nothing
    survives even SIGKILL) rather than under a hidden temporary name."""
    try:
        fd = os.open(directory, os.O_TMPFILE | os.O_RDWR, 0o600)
    except (OSError, AttributeError):
        return False
    os.close(fd)
    return True


_DEPTH = contextvars.ContextVar("seatforce_output_sets", default=0)
"""How many OutputSets are open around the running code.  A writer that
stages its own file inside a folder an outer set stages is an inner set:
only the outermost set's commit is the run's (the test hook stops there)."""


def _existing(d: Path) -> Path:
    """``d`` or its nearest existing ancestor."""
    while not d.exists() and d != d.parent:
        d = d.parent
    return d


def _tmpfile(directory: Path, mode: int) -> int | None:
    """An unnamed O_TMPFILE file in ``directory`` reachable as /proc/self/fd/N
    (its fd), or None where the file system or the OS has none."""
    try:
        fd = os.open(directory, os.O_TMPFILE | os.O_RDWR, mode)
    except (OSError, AttributeError):
        return None
    if not os.path.exists(f"/proc/self/fd/{fd}"):
        os.close(fd)
        return None
    return fd


def is_staged(path) -> bool:
    """Whether ``path`` is a staged output already (an OutputSet's
    :class:`StagedPath`, or the /proc/self/fd/N of an unnamed one a writer
    turned into a plain path): written in place, never staged again."""
    return isinstance(path, StagedPath) or str(os.fspath(path)).startswith("/proc/self/fd/")


class OutputSet:
    """Stage outputs, then make them all appear together.

    Use as a context manager: ``with OutputSet() as out: write(out.path(final))``.
    Leaving the block normally commits (every staged file takes its final name);
    any exception, Ctrl-C or SIGTERM (:class:`Terminated`) discards them all.

    Files are staged unnamed (O_TMPFILE) in the nearest existing directory
    of their final place; missing directories are made only at the commit, so
    a SIGKILL before it leaves nothing.  A whole folder (:meth:`directory`)
    is written under a hidden name ``.NAME.tmp-*`` beside it, then, before the
    commit, turned into unnamed files too (:meth:`_seal`): a SIGKILL while it
    is written can leave that hidden folder, one at or after the commit nothing.
    """

    def __init__(self):
        self._files: list[tuple[int | None, str, Path]] = []   # (fd, staged path, final)
        self._dirs: list[tuple[Path, Path]] = []               # (staged dir, final dir)
        self._sealed: list[tuple[Path, list[Path], list[tuple[Path, int]]]] = []   # (final, subdirs, files)
        self._made: list[Path] = []                            # directories created for outputs
        self._token = None
        self.committed: list[Path] = []

    def __enter__(self) -> "OutputSet":
        self._token = _DEPTH.set(_DEPTH.get() + 1)
        return self

    def __exit__(self, et, ev, tb) -> bool:
        try:
            if et is None:
                self.commit()
            else:
                self.discard()
        finally:
            if self._token is not None:
                _DEPTH.reset(self._token)
                self._token = None
        return False

    def _mkdirs(self, d: Path) -> None:
        missing = []
        while not d.exists():
            missing.append(d)
            d = d.parent
        for m in reversed(missing):
            try:
                m.mkdir()
            except FileExistsError:
                continue
            self._made.append(m)

    def path(self, final, *, named: bool = False) -> StagedPath:
        """A staging path for the output ``final``.  ``named``: a real hidden
        file with the output's extension, for writers that need one (its
        directory is made now; removed on failure; only a SIGKILL can leave it)."""
        final = Path(final)
        mode = 0o666 & ~_umask()
        fd = None if named else _tmpfile(_existing(final.parent), mode)
        if fd is not None:
            staged = f"/proc/self/fd/{fd}"
        else:
            self._mkdirs(final.parent)
            h, staged = tempfile.mkstemp(prefix=f".{final.name}.tmp-", suffix=final.suffix, dir=final.parent)
            os.close(h)
            os.chmod(staged, mode)
        self._files.append((fd, staged, final))
        return StagedPath(staged, final)

    def directory(self, final) -> Path:
        """A staging directory for a whole output folder ``final`` (a trial):
        on commit it replaces ``final`` whole."""
        final = Path(final)
        base = _existing(final.parent)
        _remove_stale(base, final.name)
        staged = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-{os.getpid()}-", dir=base))
        os.chmod(staged, 0o777 & ~_umask())
        self._dirs.append((staged, final))
        return staged

    def _seal(self) -> None:
        """Turn each staged folder into unnamed files in its final parent (where
        O_TMPFILE exists) and remove it: from here on a kill leaves nothing."""
        keep = []
        for staged, final in self._dirs:
            base = _existing(final.parent)
            if not unnamed_staging(base):
                keep.append((staged, final))
                continue
            subdirs, files = [], []
            self._sealed.append((final, subdirs, files))
            for root, dirs, names in os.walk(staged):
                rel = Path(root).relative_to(staged)
                subdirs += [rel / d for d in sorted(dirs)]
                for nm in sorted(names):
                    src = Path(root) / nm
                    fd = _tmpfile(base, os.stat(src).st_mode & 0o777)
                    files.append((rel / nm, fd))
                    with open(src, "rb") as fi, open(f"/proc/self/fd/{fd}", "wb") as fo:
                        shutil.copyfileobj(fi, fo)
                    os.fsync(fd)
            shutil.rmtree(staged)
        self._dirs = keep

    def _prepare(self) -> list[tuple[str | None, Path, int | None]]:
        """Each staged file's (temporary name or None, final, fd): one that
        replaces an existing file is linked to a unique hidden name first."""
        named = []
        try:
            for fd, staged, final in self._files:
                if fd is None:
                    named.append((staged, final, None))
                    continue
                os.fsync(fd)
                if final.exists():
                    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}-{fd}")
                    _link(staged, tmp)
                    named.append((str(tmp), final, fd))
                else:
                    named.append((None, final, fd))
        except BaseException:
            for tmp, _, _ in named:
                if tmp is not None:
                    _unlink(tmp)
            raise
        return named

    def commit(self) -> None:
        """Give every staged output its final name.  A new output is linked
        straight to its name (atomic, nothing else ever appears); one that
        replaces an existing file is first linked to a unique hidden name, then
        renamed over it; a folder appears whole, replacing an earlier one."""
        try:
            self._seal()
            if _DEPTH.get() <= 1:
                hook("staged")
            named = self._prepare()
        except BaseException:
            self.discard()
            raise
        for tmp, final, fd in named:
            self._mkdirs(final.parent)
            if tmp is None:
                _link(f"/proc/self/fd/{fd}", final)
            else:
                os.replace(tmp, final)
            self.committed.append(final)
        for final, subdirs, files in self._sealed:
            self._mkdirs(final.parent)
            new = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
            os.chmod(new, 0o777 & ~_umask())
            for sd in subdirs:
                (new / sd).mkdir()
            for rel, fd in files:
                _link(f"/proc/self/fd/{fd}", new / rel)
            self._dirs.append((new, final))
        self._swap_dirs()
        self._close()
        self._files, self._dirs, self._sealed, self._made = [], [], [], []

    def _swap_dirs(self) -> None:
        """Each staged folder takes its final name, an earlier one there removed whole."""
        old_dirs = []
        for staged, final in self._dirs:
            self._mkdirs(final.parent)
            if final.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
                os.rename(final, old / "d")
                old_dirs.append(old)
            os.rename(staged, final)
            self.committed.append(final)
        for old in old_dirs:
            shutil.rmtree(old, ignore_errors=True)

    def _close(self) -> None:
        fds = [fd for fd, _, _ in self._files] + [fd for _, _, files in self._sealed for _, fd in files]
        for fd in fds:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass

    def discard(self) -> None:
        """Remove every staged output (and directories made for them)."""
        for fd, staged, _ in self._files:
            if fd is None:
                _unlink(staged)
        self._close()
        for staged, _ in self._dirs:
            shutil.rmtree(staged, ignore_errors=True)
        for d in reversed(self._made):
            try:
                d.rmdir()
            except OSError:
                pass
        self._files, self._dirs, self._sealed, self._made = [], [], [], []


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _remove_stale(directory: Path, name: str) -> None:
    """Remove the staging folders ``.NAME.tmp-PID-*`` that a process killed
    while writing them (SIGKILL) left in ``directory``."""
    import re
    pattern = re.compile(rf"\.{re.escape(name)}\.tmp-([0-9]+)-[^/]*")
    for p in directory.glob(f".{name}.tmp-*"):
        m = pattern.fullmatch(p.name)
        if m and p.is_dir() and not p.is_symlink() and not _alive(int(m[1])):
            shutil.rmtree(p, ignore_errors=True)


def _link(staged: str, name: Path) -> None:
    """Give the unnamed inode behind /proc/self/fd/N the name ``name``:
    linkat(AT_SYMLINK_FOLLOW), which CPython calls (rather than link) only when
    a dir_fd is passed."""
    dfd = os.open(name.parent, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.link(staged, name.name, dst_dir_fd=dfd, follow_symlinks=True)
    finally:
        os.close(dfd)


def _unlink(p) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass
