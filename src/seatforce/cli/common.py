"""What every command shares: the parser that fails in one line, option
types checked where they enter, the operator's line on stderr, and the checks
of trial inputs and output folders."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import TrialError


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for a bad file
        self.exit(2, f"seatforce: error: {message}\n")


def say(msg: str) -> None:
    print(f"seatforce: {msg}", file=sys.stderr)


def say_plain(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def number(text: str) -> float:
    """A float written plainly (no '1_3', no hex): argparse type helper."""
    from ..readers.csv import parse_number

    try:
        v = parse_number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def integer(text: str) -> int:
    """A whole number written plainly: ASCII digits with an optional sign (no
    '1_0', '1e3', '1.0' or '١٢'): argparse type helper."""
    import re
    s = str(text).strip()
    if not re.fullmatch(r"[+-]?[0-9]{1,30}", s):
        try:
            number(s)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}")
    return int(s)


def ranged(kind, *, lo=None, hi=None, lo_open=False, what=""):
    """An argparse type: a number of ``kind`` (int or float, each parsed
    strictly: :func:`integer`, :func:`number`) within [lo, hi] (``lo_open``: > lo)."""
    def parse(text: str):
        v = integer(text) if kind is int else number(text)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"must be {'>' if lo_open else '>='} {lo:g}{what}, got {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"must be at most {hi:g}{what}, got {text!r}")
        return v
    parse.__name__ = "integer" if kind is int else "number"
    return parse


MAX_WORKERS = 1024
"""--workers above this is refused outright; below it, more than the machine
takes is capped (:func:`seatforce.cluster.worker_cap`) and said."""

workers_option = ranged(int, lo=1, hi=MAX_WORKERS)
"""--workers N: a count of local Dask worker processes, 1 to MAX_WORKERS."""


def capped_workers(n: int | None) -> int | None:
    """--workers as the local cluster will have it: at most what the machine
    takes (:func:`seatforce.cluster.worker_cap`), said on stderr when capped."""
    from ..cluster import worker_cap

    if n is None:
        return None
    cap = worker_cap()
    if n > cap:
        say(f"warning: --workers {n}: this machine takes {cap} worker processes (one per core available, "
            f"at least 2); using {cap}")
        return cap
    return n


def led_roi(text: str) -> str:
    """--led-roi: four whole numbers x, y, width, height (brackets and commas optional)."""
    import re
    parts = [p for p in re.split(r"[\s,]+", text.strip().strip("[]").strip()) if p]
    if len(parts) != 4 or not all(re.fullmatch(r"[0-9]+", p) for p in parts):
        raise argparse.ArgumentTypeError(f"expected four whole pixel numbers x, y, width, height, got {text!r}")
    x, y, w, h = (int(p) for p in parts)
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"width and height must be > 0, got {text!r}")
    return f"[{x}, {y}, {w}, {h}]"


def scheduler_address(text: str) -> str:
    """--scheduler: a Dask address protocol://host:port (port 1 to 65535;
    an IPv6 host in brackets)."""
    import re
    s = str(text).strip()
    m = re.fullmatch(r"(tcp|tls|ucx|ws|wss)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):([0-9]{1,5})/?", s)
    if not m or not 1 <= int(m[3]) <= 65535:
        raise argparse.ArgumentTypeError(f"expected a Dask scheduler address like tcp://host:8786, got {text!r}")
    return s.rstrip("/")


def config_inputs(directory, config) -> list[Path]:
    """Every file a seated trial with this trial.toml may read: trial.toml,
    the files [data] names (lab files too), the video names looked for, the
    DBC (an output must be none of them)."""
    from ..readers.trial import VIDEO_NAMES

    d = Path(directory)
    files = [d / "trial.toml", *(d / v for v in config.files.values() if isinstance(v, str) and v),
             *(d / nm for nm in VIDEO_NAMES)]
    fp = config.forceplate
    if fp is not None and fp.dbc:
        files.append(d / fp.dbc)
    return files


def window_option(args, *, progress: bool):
    """identify's --window-frames, --scheduler and --workers as :class:`seatforce.Windows` (None: automatic)."""
    from ..options import Windows
    if args.window_frames is not None and args.window_frames < 0:
        raise TrialError("--window-frames", f"must be 0 (one solve) or a number of frames, not {args.window_frames}")
    try:
        return Windows(frames=args.window_frames, scheduler=args.scheduler, workers=capped_workers(args.workers),
                       progress=progress)
    except ValueError as exc:
        raise TrialError("--workers" if args.workers is not None else "--window-frames", str(exc)) from None


def open_bus(interface, channel):
    import can
    try:
        return can.Bus(interface=interface, channel=channel)
    except Exception as exc:   # python-can raises many kinds on a bad interface or channel
        raise TrialError(f"--can-interface {interface} --can-channel {channel}", f"cannot open the bus: {exc}") from None


def serve_address(text: str):
    """--serve HOST:PORT (an IPv6 literal in brackets, [::1]:8765) -> (host, port)."""
    import ipaddress
    import re
    s = str(text).strip()
    m = re.fullmatch(r"\[([0-9A-Fa-f:.]+)\]:([0-9]{1,5})", s) or re.fullmatch(r"([A-Za-z0-9_.\-]+):([0-9]{1,5})", s)
    if m and ":" in m[1]:
        try:
            ipaddress.IPv6Address(m[1])
        except ValueError:
            m = None
    if not m or int(m[2]) > 65535:
        hint = " (an IPv6 address in brackets: [::1]:8765)" if s.count(":") > 1 and "[" not in s else ""
        raise TrialError("--serve", f"expected HOST:PORT (e.g. 127.0.0.1:8765){hint}, got {text!r}")
    return m[1], int(m[2])


def is_loopback(host: str) -> bool:
    """Whether a --serve host keeps the page on this machine."""
    import ipaddress
    if host.lower().rstrip(".") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def fresh_folder(name, own_files, signature) -> Path:
    """A folder a simulation may write whole: new, empty, or an earlier output of
    the same command (only ``own_files``, including all of ``signature``), which
    is then replaced whole.  Checked before anything runs."""
    from ..writers.atomic import check_outputs

    if str(name).strip() == "":
        raise TrialError("output", "empty folder name")
    d = Path(name)
    if d.exists():
        if not d.is_dir():
            raise TrialError(d, "exists and is not a directory")
        names = {p.name for p in d.iterdir()}
        if names and not (set(signature) <= names <= set(own_files)):
            raise TrialError(d, "exists and is not empty (and not an earlier output of this command, which is "
                             "replaced whole): choose a new folder")
    check_outputs({"output": d / "trial.toml"}, make_dirs=True)
    return d


def session_folder(name) -> None:
    """An export's output folder: a directory (new or existing) one can write in."""
    from ..writers.atomic import check_outputs

    d = Path(name)
    if str(name).strip() == "":
        raise TrialError("-o", "empty folder name")
    if d.exists() and not d.is_dir():
        raise TrialError(f"-o {name}", "exists and is not a directory")
    check_outputs({f"-o {name}": d / "session"}, make_dirs=True)


def session_outputs(folder, trial_name: str, inputs) -> None:
    """Refuse, before anything runs, an OpenSim export whose files (every one
    :func:`seatforce.writers.opensim.session_files` names, the later
    InverseDynamicsTool output too) would replace an input (the trial's
    files, ``--forces``; also through links), or that lands in a folder
    holding another session's setup."""
    from ..writers.atomic import check_outputs
    from ..writers.opensim import check_folder, session_files, session_name

    name = session_name(trial_name)
    check_folder(Path(folder), f"{name}_id_setup.xml")
    files = session_files(folder, name, loads=True)
    check_outputs([("-o", Path(folder) / p.name) for p in files.values()], inputs, make_dirs=True)


def sts_inputs(trial) -> list[Path]:
    """Every file a sit-to-stand run reads (an output must be none of them)."""
    files = [trial.path, trial.angles.path]
    if trial.lab is not None:
        files += [trial.lab.path, *(p.path for p in (trial.lab.feet, trial.lab.seat) if p is not None)]
    return [Path(p) for p in files]
