"""``seatforce``: the command line (FORMATS.md, "Commands").

A user's mistake gets one line on stderr naming the file, row or key and the
problem, exit status 2, and no output file.  Every option is checked where it
enters (an argparse ``type``), every output path before anything runs
(:func:`~seatforce.writers.atomic.check_outputs`: not an input, a writable place, a
known figure format), and all the outputs of a run appear together at the end
or not at all (:class:`~seatforce.writers.atomic.OutputSet`), also on Ctrl-C and
SIGTERM.  Heavy imports happen inside the commands, so that Ctrl-C during
start-up is one line too.
"""
from __future__ import annotations

import sys

from ..errors import TrialError
from .common import Parser

EXTRAS = {"cv2": "camera", "can": "can", "cantools": "can", "msgpack": "can", "dask": "batch",
          "distributed": "batch", "cvxpy": "check", "filterpy": "check", "ezc3d": "lab", "opensim": "opensim",
          "mujoco": "sim"}
"""Optional imports -> the pyproject extra that installs them."""


GROUPS = ("identify", "events", "raw", "live", "batch", "sts", "export", "simulate")
"""The command modules (one per group), each with ``register(sub)``."""


def build_parser():
    """The ``seatforce`` parser: each command group registers its own commands."""
    import importlib
    p = Parser(prog="seatforce", description="Forces of a seated person's body on the chair.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in GROUPS:
        importlib.import_module(f"{__package__}.{name}").register(sub)
    return p


def _missing_extra(exc: ModuleNotFoundError) -> str:
    top = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra:
        return f'this needs the optional package {top!r}: pip install "seatforce[{extra}]"'
    return f"this needs the package {top!r}, which is not installed (pip install \"seatforce[all]\")"


def _os_error(exc: OSError) -> str:
    what = exc.strerror or " ".join(str(exc).split())
    name = exc.filename if exc.filename is not None else ""
    return f"{name}: {what}" if name != "" else what


def _failure(exc: Exception) -> tuple[int, str]:
    """The exit status and the one line for an exception that ended a command."""
    text = " ".join(str(exc).split())
    estimator = sys.modules.get("seatforce.estimation.estimator")
    if isinstance(exc, TrialError):
        return 2, f"error: {text}"
    if isinstance(exc, ModuleNotFoundError):
        return 2, f"error: {_missing_extra(exc)}"
    if isinstance(exc, OSError):
        return 2, f"error: {_os_error(exc)}"
    if isinstance(exc, RecursionError):
        return 2, "error: input nested too deeply"
    if isinstance(exc, MemoryError):
        return 2, "error: out of memory (an input far larger than a trial?)"
    if estimator is not None and isinstance(exc, estimator.EstimationError):
        return 1, f"error: {text}"
    return 1, f"internal error: {type(exc).__name__}: {text} (SEATFORCE_DEBUG=1 shows where)"


def main(argv=None) -> int:
    """Run one command; returns the exit status (0 ok, 2 a user's mistake, 1 an
    internal error, 130 Ctrl-C, 143 SIGTERM), always with at most one error line."""
    import os
    import signal
    from ..writers.atomic import Terminated, hook, terminate_as_interrupt

    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")        # OpenCV and ffmpeg do not talk beside our line
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import logging
    logging.getLogger("can").setLevel(logging.ERROR)
    previous = signal.getsignal(signal.SIGTERM)
    terminate_as_interrupt()
    try:
        hook("startup")
        parser = build_parser()
        args = parser.parse_args(argv)
        return args.func(args)
    except Exception as exc:      # noqa: BLE001  never a traceback: one line and a status
        status, line = _failure(exc)
        if status == 1 and os.environ.get("SEATFORCE_DEBUG"):
            raise
    except KeyboardInterrupt:
        status, line = 130, "interrupted"
    except Terminated:
        status, line = 143, "terminated"
    finally:
        try:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
        except ValueError:
            pass
    print(f"seatforce: {line}", file=sys.stderr)
    return status


def quiet_warnings() -> None:
    """At the process boundary: no library warning (numpy, scipy, dask ...)
    on the operator's stderr, in this process or the ones it starts (Dask
    workers, the page, the monitor), unless asked for (``python -W``,
    PYTHONWARNINGS, or SEATFORCE_DEBUG=1).  Tests call :func:`main`, where
    warnings stay errors."""
    import os
    import warnings
    if sys.warnoptions or os.environ.get("PYTHONWARNINGS") or os.environ.get("SEATFORCE_DEBUG"):
        return
    warnings.simplefilter("ignore")
    os.environ["PYTHONWARNINGS"] = "ignore"


def entry() -> None:  # pragma: no cover
    quiet_warnings()
    try:
        sys.exit(main())
    except KeyboardInterrupt:   # between the handlers (start-up, shutdown)
        print("seatforce: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":  # pragma: no cover
    entry()
