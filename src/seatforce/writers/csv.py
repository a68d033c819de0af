"""Writing seatforce's CSV files (FORMATS.md numbers), atomically."""
from __future__ import annotations

import numpy as np


def format_rows(columns: dict[str, np.ndarray]) -> list[str]:
    """The data lines of a CSV of these columns (FORMATS.md numbers: ``%.10g``,
    NaN and inf as empty fields), each ending in a newline.  The one number
    format of every seatforce CSV, written whole or row by row."""
    cols = [np.asarray(columns[k], float).tolist() for k in columns]
    # Python's own %-formatting per field: the same text as numpy's per-column string arrays, twice as fast
    return [",".join(map(_field, r)) + "\n" for r in zip(*cols)]


def _field(v: float) -> str:
    """One number as format_rows writes it (NaN and inf empty; %.17g where 10 digits would round to inf)."""
    if v - v != 0.0:       # NaN or inf
        return ""
    return "%.10g" % v if -1.7976931e308 <= v <= 1.7976931e308 else "%.17g" % v


def write_table(path, columns: dict[str, np.ndarray]) -> None:
    """Write a CSV atomically: to a staged file that takes its name only when
    complete (:class:`~seatforce.writers.atomic.OutputSet`), so a failure or a kill
    never leaves a partial output.  NaN becomes an empty field.  ``path`` may be
    a path an enclosing OutputSet handed out (then that set commits it)."""
    names = list(columns)
    write_atomic(path, [",".join(names) + "\n", *format_rows(columns)])


def write_atomic(path, chunks) -> None:
    """Write text (an iterable of strings) to ``path`` as one staged output
    (:class:`~seatforce.writers.atomic.OutputSet`): it takes its name only when
    complete, so a failure, an interrupt or a kill never leaves a partial file.
    ``path`` may be a path an enclosing OutputSet handed out (that set then
    names it, together with the run's other outputs)."""
    from .atomic import is_staged
    if is_staged(path):
        with open(path, "w", newline="") as fh:
            fh.writelines(chunks)
        return

    def write(tmp):
        with open(tmp, "w", newline="") as fh:
            fh.writelines(chunks)
    write_file_atomic(path, write, named=False)


def write_file_atomic(path, write, *, named: bool = True) -> None:
    """Atomic output by any writer: ``write(tmp)`` fills a staged file beside
    ``path`` that takes its name only when complete; a failure or an interrupt
    never leaves a partial output.  ``named``: the staged file has a real name
    with the output's extension (for writers that insist on one, such as ezc3d;
    it is removed on failure, but a SIGKILL can leave it), else it is unnamed
    until complete (nothing survives any kill)."""
    from .atomic import OutputSet, is_staged
    if is_staged(path):     # a path an enclosing OutputSet handed out: that set names it
        if named and str(path).startswith("/proc/self/fd/"):
            raise ValueError("this writer needs a named file: stage it with OutputSet.path(final, named=True)")
        write(str(path))
        return
    with OutputSet() as out:
        write(str(out.path(path, named=named)))   # a plain str: some writers (ezc3d) take nothing else
