"""One failure discipline for every command (issue 15).

Each refused case must exit 2 with exactly one line on stderr (no traceback),
leave every input byte-for-byte untouched (size, mtime, content) and leave no
output and no temporary file anywhere under the watched folders.
"""
import contextlib
import hashlib
import io
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import sample
from seatforce.cli.main import build_parser, main
from seatforce.sim import SimOptions, simulate, write_trial

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good") / "trial"
    write_trial(simulate(SimOptions(kind="thrust", duration=2.0, seed=1)), d)
    return d


@pytest.fixture(scope="module")
def good_markers(tmp_path_factory):
    d = tmp_path_factory.mktemp("goodm") / "trial"
    write_trial(simulate(SimOptions(kind="thrust", duration=2.0, seed=1, markers=True)), d)
    return d


@pytest.fixture(scope="module")
def raw_src(raw_trial_dir):
    return raw_trial_dir


@pytest.fixture(scope="module")
def sts_src(sts_trial_dir):
    return sts_trial_dir


def _snapshot(*roots):
    """Every file (hidden ones too) under the roots: size, mtime and a digest."""
    snap = {}
    for r in roots:
        for dirpath, dirnames, filenames in os.walk(r):
            for d in dirnames:
                snap[os.path.join(dirpath, d)] = "dir"
            for f in filenames:
                p = os.path.join(dirpath, f)
                st = os.lstat(p)
                if not os.path.isfile(p):
                    snap[p] = ("special", st.st_mode)
                    continue
                with open(p, "rb") as fh:
                    snap[p] = (st.st_size, st.st_mtime_ns, hashlib.sha1(fh.read()).hexdigest())
    return snap


def _run(argv):
    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as e:   # argparse
            rc = e.code
    return rc, err.getvalue(), out.getvalue()


def _assert_refused(argv, roots, *needles, status=2):
    before = _snapshot(*roots)
    rc, err, out = _run(argv)
    lines = err.strip().splitlines()
    assert rc == status, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    after = _snapshot(*roots)
    added = sorted(set(after) - set(before))
    assert not added, f"left behind: {added}"
    changed = sorted(p for p in before if after.get(p) != before[p])
    assert not changed, f"inputs changed or removed: {changed}"
    return lines[0]


class Ctx:
    """Per-test copies: a seated trial, a raw (video + CAN log) trial, a sit-to-stand trial."""

    def __init__(self, tmp, good, good_markers, raw_src, sts_src):
        self.tmp = tmp
        self.good_markers = good_markers
        self.t = tmp / "trial"
        shutil.copytree(good, self.t)
        self._src = {"raw": raw_src, "sts": sts_src}

    def _copy(self, name):
        """A writable copy of a (read-only) shared sample, made on first use."""
        d = self.tmp / name
        if not d.exists():
            shutil.copytree(self._src[name], d)
            for p in d.iterdir():
                p.chmod(0o644)
        return d

    @property
    def raw(self):
        return self._copy("raw")

    @property
    def sts(self):
        return self._copy("sts")

    def markers_trial(self):
        d = self.tmp / "mtrial"
        shutil.copytree(self.good_markers, d)
        return d


@pytest.fixture
def ctx(tmp_path, good, good_markers, raw_src, sts_src):
    return Ctx(tmp_path, good, good_markers, raw_src, sts_src)


def _edit(path, old, new):
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, 1))


def _identify(d, out, *extra):
    return ["identify", d, "-o", out, "--method", "exact", "--smoother", "poly4", *extra]


def _fp(c, log, out, cfg=None):
    return ["forceplate", log, "--config", cfg or c.raw / "trial.toml", "-o", out]


def _track(c, out, *extra, video=None, cfg=None):
    return ["track", video or c.raw / "video.avi", "--config", cfg or c.raw / "trial.toml", "-o", out, *extra]


def _live(c, out, *extra, camera=None):
    return ["live", "--config", c.raw / "trial.toml", "--camera", camera or c.raw / "video.avi",
            "--can-interface", "virtual", "--can-channel", "nobody", "-o", out, *extra]


def _replay(c, *extra):
    return ["replay", c.raw, "--can-interface", "virtual", "--can-channel", "nobody", *extra]


def _fifo(c):
    p = c.tmp / "fifo"
    os.mkfifo(p)
    return p


def _garbage_line(c):
    lines = (c.raw / "forceplate.log").read_text().splitlines()
    lines[6] = "garbage line"
    (c.raw / "forceplate.log").write_text("\n".join(lines) + "\n")


def _big_field(c):
    s = (c.t / "angles.csv").read_text().splitlines()
    s[3] = "9" * 140_000 + s[3][s[3].index(","):]
    (c.t / "angles.csv").write_text("\n".join(s) + "\n")


def _underscore(c):
    s = (c.t / "angles.csv").read_text().splitlines()
    f = s[3].split(",")
    f[1] = "1_3"
    s[3] = ",".join(f)
    (c.t / "angles.csv").write_text("\n".join(s) + "\n")


def _scale_column(path, cols, factor, *, value=None):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    idx = [head.index(c) for c in cols]
    for i in range(1, len(lines)):
        f = lines[i].split(",")
        for j in idx:
            if f[j]:
                f[j] = repr(float(f[j]) * factor) if value is None else value
        lines[i] = ",".join(f)
        if value is not None:
            value = None if i >= 3 else value   # one absurd sample is enough
    path.write_text("\n".join(lines) + "\n")


def _sts_angles(c, value):
    lines = (c.sts / "angles.csv").read_text().splitlines()
    head = lines[0]
    rows = [r.split(",") for r in lines[1:]]
    for r in rows:
        r[1:] = [value(x) for x in r[1:]]
    (c.sts / "angles.csv").write_text("\n".join([head] + [",".join(r) for r in rows]) + "\n")


def _dbc_without(c, signal_name):
    from seatforce.readers.forceplate import default_dbc

    lines = default_dbc().read_text().splitlines()
    keep = [ln for ln in lines if f"SG_ {signal_name} " not in ln]
    assert len(keep) < len(lines)
    (c.raw / "plate.dbc").write_text("\n".join(keep) + "\n")
    _edit(c.raw / "trial.toml", "offset_counts = 1200", 'offset_counts = 1200\ndbc = "plate.dbc"')


def _patch_avi_rate(path, rate):
    """Corrupt the video stream's dwRate (its scale is 1): OpenCV then reports ``rate`` fps."""
    import struct
    data = bytearray(path.read_bytes())
    j = data.find(b"strh")
    assert data[j + 8:j + 12] == b"vids"
    data[j + 32:j + 36] = struct.pack("<I", rate)
    path.write_bytes(bytes(data))


# name -> (setup(ctx) -> argv, needles, roots(ctx) -> extra folders to watch)
CASES = {
    # an output that is an input
    "identify -o angles.csv": (lambda c: _identify(c.t, c.t / "angles.csv"), ("-o", "input")),
    "identify -o trial.toml": (lambda c: _identify(c.t, c.t / "trial.toml"), ("input",)),
    "identify --diagnostics = -o": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--diagnostics",
                                               c.tmp / "f.csv"], ("also given as -o",)),
    "identify --report = trial.toml": (lambda c: _identify(c.t, c.tmp / "f.csv", "--report", c.t / "trial.toml"),
                                       ("--report", "input")),
    "identify --report a directory": (lambda c: _identify(c.t, c.tmp / "f.csv", "--report", c.tmp),
                                      ("--report", "directory")),
    "identify --plot = -o": (lambda c: _identify(c.t, c.tmp / "f.png", "--plot", c.tmp / "f.png"), ("also",)),
    "identify -o through a symlink": (lambda c: (os.symlink(c.t / "footrest.csv", c.tmp / "link.csv"),
                                                 _identify(c.t, c.tmp / "link.csv"))[1], ("input",)),
    "forceplate -o log": (lambda c: _fp(c, c.raw / "forceplate.log", c.raw / "forceplate.log"), ("input",)),
    "forceplate -o config": (lambda c: _fp(c, c.raw / "forceplate.log", c.raw / "trial.toml"), ("input",)),
    "track -o video": (lambda c: _track(c, c.raw / "video.avi"), ("input",)),
    "track --overlay = config": (lambda c: _track(c, c.tmp / "m.csv", "--overlay", c.raw / "trial.toml"),
                                 ("figure format",)),
    "sts torques -o angles.csv": (lambda c: ["sts", "torques", c.sts, "-o", c.sts / "angles.csv"], ("input",)),
    "sts learn -o trial.toml": (lambda c: ["sts", "learn", c.sts, "-o", c.sts / "trial.toml"], ("input",)),
    "live -o video": (lambda c: _live(c, c.raw / "video.avi"), ("input",)),
    "live -o config": (lambda c: _live(c, c.raw / "trial.toml"), ("input",)),
    # output paths the OS refuses
    "identify -o /proc": (lambda c: _identify(c.t, "/proc/f.csv"), ("/proc",)),
    "identify -o a directory": (lambda c: _identify(c.t, c.tmp), ("directory",)),
    "identify -o empty": (lambda c: _identify(c.t, ""), ("empty file name",)),
    "identify -o under a file": (lambda c: _identify(c.t, c.t / "trial.toml" / "f.csv"), ("not a directory",)),
    "identify -o a FIFO": (lambda c: _identify(c.t, _fifo(c)), ("not a regular file",)),
    "identify --plot f.xyz": (lambda c: _identify(c.t, c.tmp / "f.csv", "--plot", c.tmp / "f.xyz"), (".xyz",)),
    "identify --plot /proc": (lambda c: _identify(c.t, c.tmp / "f.csv", "--plot", "/proc/f.png"), ("/proc",)),
    "identify --diagnostics dir": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--diagnostics", c.t],
                                   ("directory",)),
    "forceplate -o /proc": (lambda c: _fp(c, c.raw / "forceplate.log", "/proc/f.csv"), ("/proc",)),
    "track -o /proc": (lambda c: _track(c, "/proc/m.csv"), ("/proc",)),
    "track --overlay f.xyz": (lambda c: _track(c, c.tmp / "m.csv", "--overlay", c.tmp / "o.xyz"), (".xyz",)),
    "sts torques -o /proc": (lambda c: ["sts", "torques", c.sts, "-o", "/proc/t.csv"], ("/proc",)),
    "simulate /proc": (lambda c: ["simulate", "/proc/sim"], ("/proc",)),
    "simulate ''": (lambda c: ["simulate", ""], ("empty",)),
    "batch -o a file": (lambda c: ["batch", c.tmp, "-o", c.t / "trial.toml"], ("not a directory",)),
    "live -o nodir/live.csv": (lambda c: _live(c, c.tmp / "nodir" / "l.csv"), ("no such directory",)),
    "live --record into the config's folder": (lambda c: _live(c, c.tmp / "l.csv", "--record", c.raw),
                                               ("--record", "overwrite")),
    "live --record a file": (lambda c: _live(c, c.tmp / "l.csv", "--record", c.raw / "trial.toml"),
                             ("not a directory",)),
    "live: a mapped signal the DBC lacks": (lambda c: (_edit(c.raw / "trial.toml", "offset_counts = 1200",
                                                             'offset_counts = 1200\nsignals = { F_aT = "Shear" }'),
                                                       _live(c, c.tmp / "l.csv", "--record", c.tmp / "rec"))[-1],
                                            ("signals.F_aT", "'Shear'", "forceplate.dbc")),
    "live --record an earlier recording": (lambda c: ((c.tmp / "rec0").mkdir(exist_ok=True),
                                                      (c.tmp / "rec0" / "video.avi").write_bytes(b"kept"),
                                                      _live(c, c.tmp / "l.csv", "--record", c.tmp / "rec0"))[-1],
                                           ("--record", "already holds video.avi")),
    "live --camera a directory": (lambda c: _live(c, c.tmp / "l.csv", camera=c.tmp), ("directory",)),
    "live --plot f.xyz": (lambda c: _live(c, c.tmp / "l.csv", "--plot", c.tmp / "l.xyz"), (".xyz",)),
    # inputs that exist but are not files
    "angles.csv is a directory": (lambda c: ((c.t / "angles.csv").unlink(), (c.t / "angles.csv").mkdir(),
                                             _identify(c.t, c.tmp / "f.csv"))[2], ("angles.csv", "is a directory")),
    "trial.toml is a directory": (lambda c: ((c.t / "trial.toml").unlink(), (c.t / "trial.toml").mkdir(),
                                             _identify(c.t, c.tmp / "f.csv"))[2], ("trial.toml", "directory")),
    "trial.toml is a FIFO": (lambda c: ((c.t / "trial.toml").unlink(), os.mkfifo(c.t / "trial.toml"),
                                        _identify(c.t, c.tmp / "f.csv"))[2], ("trial.toml", "FIFO")),
    "forceplate /dev/zero": (lambda c: _fp(c, "/dev/zero", c.tmp / "f.csv"), ("/dev/zero", "device")),
    "forceplate FIFO": (lambda c: _fp(c, _fifo(c), c.tmp / "f.csv"), ("FIFO",)),
    "forceplate a directory": (lambda c: _fp(c, c.tmp, c.tmp / "f.csv"), ("directory",)),
    "track a directory": (lambda c: _track(c, c.tmp / "m.csv", video=c.tmp), ("directory",)),
    "track /dev/zero": (lambda c: _track(c, c.tmp / "m.csv", video="/dev/zero"), ("device",)),
    "calibrate-camera a directory": (lambda c: ["calibrate-camera", c.tmp], ("directory",)),
    # absurd numbers, refused where they enter
    "mu_B 1e308": (lambda c: (_edit(c.t / "trial.toml", "mu_B = 0.3", "mu_B = 1e308"),
                              _identify(c.t, c.tmp / "f.csv"))[1], ("mu_B", "implausible")),
    "angle_sd_deg 1e300": (lambda c: (_edit(c.t / "trial.toml", "angle_sd_deg = 0.5", "angle_sd_deg = 1e300"),
                                      _identify(c.t, c.tmp / "f.csv"))[1], ("angle_sd_deg", "implausible")),
    "segment mass 1e308": (lambda c: (_edit(c.t / "trial.toml", "mass_kg = 17.5", "mass_kg = 1e308"),
                                      _identify(c.t, c.tmp / "f.csv"))[1], ("mass_kg", "implausible")),
    "gain 1e308": (lambda c: (_edit(c.raw / "trial.toml", "gain_N_per_count = 0.05", "gain_N_per_count = 1e308"),
                              _fp(c, c.raw / "forceplate.log", c.tmp / "f.csv"))[1], ("gain", "implausible")),
    "footrest sample 1e308": (lambda c: (_scale_column(c.t / "footrest.csv", ["F_aN"], 1, value="1e308"),
                                         _identify(c.t, c.tmp / "f.csv"))[1], ("footrest.csv", "row 2", "force")),
    "angles in degrees": (lambda c: (_scale_column(c.t / "angles.csv", ["theta1", "theta2", "theta3"],
                                                   180 / np.pi), _identify(c.t, c.tmp / "f.csv"))[1],
                          ("angles.csv", "look like degrees", "radians")),
    "markers in millimetres": (lambda c: (d := c.markers_trial(),
                                          _scale_column(d / "markers.csv", ["knee_x", "knee_y", "hip_x", "hip_y",
                                                                            "shoulder_x", "shoulder_y"], 1000),
                                          _identify(d, c.tmp / "f.csv"))[2],
                               ("markers.csv", "millimetres")),
    "100000 nested arrays": (lambda c: ((c.t / "trial.toml").write_text(
        (c.t / "trial.toml").read_text() + "\n[extra]\nx = " + "[" * 100_000 + "]" * 100_000 + "\n"),
        _identify(c.t, c.tmp / "f.csv"))[1], ("trial.toml", "nested")),
    "binary trial.toml": (lambda c: ((c.t / "trial.toml").write_bytes(os.urandom(300) + b"\0"),
                                     _identify(c.t, c.tmp / "f.csv"))[1], ("trial.toml",)),
    "CSV field over 131072": (lambda c: (_big_field(c), _identify(c.t, c.tmp / "f.csv"))[1],
                              ("angles.csv", "row 4")),
    "time 1e308": (lambda c: (_scale_column(c.t / "angles.csv", ["time"], 1, value="1e308"),
                              _identify(c.t, c.tmp / "f.csv"))[1], ("angles.csv", "time", "implausible")),
    "1_3 in CSV": (lambda c: (_underscore(c), _identify(c.t, c.tmp / "f.csv"))[1], ("row 4", "'1_3'")),
    "sts [data] angles = 5": (lambda c: (_edit(c.sts / "trial.toml", 'angles = "angles.csv"', "angles = 5"),
                                         ["sts", "torques", c.sts, "-o", c.tmp / "t.csv"])[1], ("[data] angles",)),
    "sts all-empty angles": (lambda c: (_sts_angles(c, lambda x: ""), ["sts", "torques", c.sts, "-o",
                                                                        c.tmp / "t.csv"])[1], ("no angle values",)),
    "sts 1e308 angles": (lambda c: (_sts_angles(c, lambda x: "1e308"), ["sts", "torques", c.sts, "-o",
                                                                         c.tmp / "t.csv"])[1], ("implausible",)),
    # options checked where they enter
    "simulate --duration -5": (lambda c: ["simulate", c.tmp / "s", "--duration", "-5"], ("--duration",)),
    "simulate --duration nan": (lambda c: ["simulate", c.tmp / "s", "--duration", "nan"], ("--duration",)),
    "simulate --duration inf": (lambda c: ["simulate", c.tmp / "s", "--duration", "inf"], ("--duration",)),
    "simulate --duration 0": (lambda c: ["simulate", c.tmp / "s", "--duration", "0"], ("--duration",)),
    "simulate --duration 1_3": (lambda c: ["simulate", c.tmp / "s", "--duration", "1_3"], ("not a number",)),
    "simulate --fps -60": (lambda c: ["simulate", c.tmp / "s", "--fps", "-60"], ("--fps",)),
    "simulate --fps nan": (lambda c: ["simulate", c.tmp / "s", "--fps", "nan"], ("--fps",)),
    "simulate --fps 0": (lambda c: ["simulate", c.tmp / "s", "--fps", "0"], ("--fps",)),
    "simulate --seed -1": (lambda c: ["simulate", c.tmp / "s", "--seed", "-1"], ("--seed",)),
    "simulate --gaps -1": (lambda c: ["simulate", c.tmp / "s", "--gaps", "-1"], ("--gaps",)),
    "simulate --outliers 1000000": (lambda c: ["simulate", c.tmp / "s", "--outliers", "1000000"], ("outliers",)),
    "simulate into a non-empty folder": (lambda c: ["simulate", c.raw], ("not empty",)),
    "simulate-lab into a non-empty folder": (lambda c: ["simulate-lab", c.t], ("not empty",)),
    "simulate-lab --fps 0": (lambda c: ["simulate-lab", c.tmp / "lab", "--fps", "0"], ("--fps",)),
    "simulate-lab --truth inside": (lambda c: ["simulate-lab", c.tmp / "lab", "--truth", c.tmp / "lab" / "t.csv"],
                                    ("--truth", "outside")),
    "export-opensim -o a file": (lambda c: ["export-opensim", c.t, "-o", c.t / "trial.toml"], ("not a directory",)),
    "export-opensim -o /proc": (lambda c: ["export-opensim", c.t, "-o", "/proc/session"], ("/proc",)),
    "export-opensim --forces a directory": (lambda c: ["export-opensim", c.t, "-o", c.tmp / "s", "--forces", c.tmp],
                                            ("directory",)),
    "sts export-opensim -o a file": (lambda c: ["sts", "export-opensim", c.sts, "-o", c.sts / "angles.csv"],
                                     ("not a directory",)),
    "sts learn --episodes -5": (lambda c: ["sts", "learn", c.sts, "-o", c.tmp / "r.json", "--episodes", "-5"],
                                ("--episodes",)),
    "replay --speed 0": (lambda c: _replay(c, "--speed", "0"), ("--speed",)),
    "replay --speed -1": (lambda c: _replay(c, "--speed", "-1"), ("--speed",)),
    "replay --speed nan": (lambda c: _replay(c, "--speed", "nan"), ("--speed",)),
    "replay --delay nan": (lambda c: _replay(c, "--delay", "nan"), ("--delay",)),
    "replay --delay -1": (lambda c: _replay(c, "--delay", "-1"), ("--delay",)),
    "live --lag -1": (lambda c: _live(c, c.tmp / "l.csv", "--lag", "-1"), ("--lag",)),
    "batch --workers 0": (lambda c: ["batch", c.tmp, "-o", c.tmp / "b", "--workers", "0"], ("--workers",)),
    "batch --workers -2": (lambda c: ["batch", c.tmp, "-o", c.tmp / "b", "--workers", "-2"], ("--workers",)),
    "batch --scheduler not a url": (lambda c: ["batch", c.tmp, "-o", c.tmp / "b", "--scheduler", "not a url"],
                                    ("--scheduler",)),
    "sensitivity --workers 0": (lambda c: ["sensitivity", c.t, "--vary", "mu_C=0.2:0.4:2", "-o", c.tmp / "s",
                                           "--workers", "0"], ("--workers",)),
    "track --overlay-frame -1": (lambda c: _track(c, c.tmp / "m.csv", "--overlay", c.tmp / "o.png",
                                                  "--overlay-frame", "-1"), ("--overlay-frame",)),
    "track --overlay-frame 99999": (lambda c: _track(c, c.tmp / "m.csv", "--overlay", c.tmp / "o.png",
                                                     "--overlay-frame", "99999"), ("99999", "81 frames")),
    "calibrate --led-roi injection": (lambda c: ["calibrate-camera", c.tmp / "p.csv", "--led-roi", "abc; rm -rf"],
                                      ("--led-roi",)),
    # camera geometry
    "led_roi outside the image": (lambda c: (_edit(c.raw / "trial.toml", "led_roi = [8, 8, 24, 24]",
                                                   "led_roi = [630, 470, 24, 24]"),
                                             _track(c, c.tmp / "m.csv"))[1], ("led_roi", "outside")),
    "singular homography": (lambda c: (_edit(c.raw / "trial.toml", "[0.0, 0.0, 1.0]]", "[0.0, 0.0, 0.0]]"),
                                       _track(c, c.tmp / "m.csv"))[1], ("homography", "singular")),
    "overflowing homography": (lambda c: (_edit(c.raw / "trial.toml", "[0.0, 0.0, 1.0]]", "[0.01, 0.0, -1.0]]"),
                                          _track(c, c.tmp / "m.csv"))[1], ("homography", "infinity")),
    "huge homography": (lambda c: (_edit(c.raw / "trial.toml", "[[0.003, 0.0, -0.85]", "[[3e300, 0.0, -0.85]"),
                                   _track(c, c.tmp / "m.csv"))[1], ("homography",)),
    "AVI header with a changed frame rate": (lambda c: (_patch_avi_rate(c.raw / "video.avi", 25),
                                                        _track(c, c.tmp / "m.csv"))[1],
                                             ("two frame rates", "30", "25")),
    # CAN logs and DBCs
    "replay garbage line": (lambda c: (_garbage_line(c), _replay(c))[1], ("forceplate.log", "row 7")),
    "replay binary log": (lambda c: ((c.raw / "forceplate.log").write_bytes(os.urandom(2000)), _replay(c))[1],
                          ("forceplate.log",)),
    "forceplate .blf garbage": (lambda c: ((c.tmp / "x.blf").write_bytes(b"LOGG" + os.urandom(400)),
                                           _fp(c, c.tmp / "x.blf", c.tmp / "f.csv"))[1], ("x.blf",)),
    "forceplate .blf empty": (lambda c: ((c.tmp / "x.blf").write_bytes(b""),
                                         _fp(c, c.tmp / "x.blf", c.tmp / "f.csv"))[1], ("x.blf",)),
    "forceplate .mf4": (lambda c: ((c.tmp / "x.mf4").write_bytes(os.urandom(100)),
                                   _fp(c, c.tmp / "x.mf4", c.tmp / "f.csv"))[1], ("x.mf4",)),
    "forceplate unknown suffix": (lambda c: ((c.tmp / "x.weird").write_bytes(b"abc"),
                                             _fp(c, c.tmp / "x.weird", c.tmp / "f.csv"))[1], ("x.weird",)),
    "DBC without Counter": (lambda c: (_dbc_without(c, "Counter"), _fp(c, c.raw / "forceplate.log",
                                                                       c.tmp / "f.csv"))[1], ("Counter",)),
    "DBC without Status": (lambda c: (_dbc_without(c, "Status"), _fp(c, c.raw / "forceplate.log",
                                                                     c.tmp / "f.csv"))[1], ("Status",)),
    "extended-id frames only": (lambda c: ((c.tmp / "e.log").write_text(
        "".join(f"({1734000000 + i / 1000:.6f}) can0 00000120#{i:04X}C7CF00000000\n" for i in range(20))),
        _fp(c, c.tmp / "e.log", c.tmp / "f.csv"))[1], ("no FootrestForce frame",)),
    # sensitivity inputs
    "sensitivity malformed trial.toml": (lambda c: ((c.t / "trial.toml").write_text("format = \n"),
                                                    ["sensitivity", c.t, "--vary", "mu_C=0.2:0.4:2", "-o",
                                                     c.tmp / "s"])[1], ("trial.toml", "TOML")),
    "sensitivity binary trial.toml": (lambda c: ((c.t / "trial.toml").write_bytes(b"\xff\xfe\0\x01" * 50),
                                                 ["sensitivity", c.t, "--vary", "mu_C=0.2:0.4:2", "-o",
                                                  c.tmp / "s"])[1], ("trial.toml",)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_refused_cleanly(case, ctx):
    setup, needles = CASES[case]
    argv = setup(ctx)
    _assert_refused(argv, [ctx.tmp], *needles)


def test_every_grid_point_failing_is_exit_2_with_the_reasons(ctx):
    pytest.importorskip("distributed")
    _assert_refused(["sensitivity", ctx.t, "--vary", "D1_m=7:8:2", "-o", ctx.tmp / "s", "--workers", "1"],
                    [ctx.tmp], "every one of the 2 settings failed", "D1_m")


def test_overlay_frame_beyond_the_video_leaves_no_markers_csv(ctx):
    line = _assert_refused(_track(ctx, ctx.tmp / "out" / "m.csv", "--overlay", ctx.tmp / "out" / "o.png",
                                  "--overlay-frame", "81"), [ctx.tmp], "0 to 80")
    assert "nothing written" in line


def test_missing_extra_names_the_extra(ctx, monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)
    _assert_refused(_track(ctx, ctx.tmp / "m.csv"), [ctx.tmp], 'pip install "seatforce[camera]"')


def test_internal_error_is_one_line(ctx, monkeypatch):
    import seatforce.api as api

    def boom(*a, **k):
        raise RuntimeError("a bug\nover two lines")
    monkeypatch.setattr(api, "identify", boom)
    line = _assert_refused(_identify(ctx.t, ctx.tmp / "f.csv"), [ctx.tmp], "internal error", "RuntimeError",
                           status=1)
    assert "over two lines" in line


def test_interrupt_during_the_run_is_130_and_leaves_nothing(ctx, monkeypatch):
    import seatforce.plot as plot

    def interrupted(*a, **k):   # Ctrl-C after forces.csv is staged, while the figure is drawn
        raise KeyboardInterrupt
    monkeypatch.setattr(plot, "plot_forces", interrupted)
    _assert_refused(_identify(ctx.t, ctx.tmp / "o" / "f.csv", "--plot", ctx.tmp / "o" / "f.png",
                              "--diagnostics", ctx.tmp / "o" / "d.csv"), [ctx.tmp], "interrupted", status=130)


# --- cases that must succeed ------------------------------------------------------------------


def test_calibrate_camera_accepts_the_name_column_and_refuses_collinear_points(ctx):
    rows = ["name,x_m,y_m,u_px,v_px", "a,0,0,100,100", "b,0.3,0,200,100", "c,0.3,0.3,200,200", "d,0,0.3,100,200",
            "e,0.15,0.1,150,133"]
    (ctx.tmp / "p.csv").write_text("\n".join(rows) + "\n")
    rc, err, out = _run(["calibrate-camera", ctx.tmp / "p.csv", "--led-roi", "4, 5, 6, 7"])
    assert rc == 0, err
    assert "led_roi = [4, 5, 6, 7]" in out
    import tomllib
    H = np.array(tomllib.loads(out)["camera"]["homography"])
    assert np.isfinite(H).all()
    (ctx.tmp / "line.csv").write_text("x_m,y_m,u_px,v_px\n0,0,0,0\n1,1,10,10\n2,2,20,20\n3,3,30,30\n4,4,40,40\n")
    line = _assert_refused(["calibrate-camera", ctx.tmp / "line.csv"], [ctx.tmp], "collinear")
    assert "nan" not in line.lower()


def test_simulate_replaces_its_own_earlier_output_whole(tmp_path):
    d = tmp_path / "sim"
    assert _run(["simulate", d, "--duration", "1"])[0] == 0
    rc, err, _ = _run(["simulate", d, "--duration", "1.5", "--markers"])
    assert rc == 0, err      # angles.csv of the first run is gone with it
    assert sorted(p.name for p in d.iterdir()) == ["footrest.csv", "markers.csv", "trial.toml", "truth.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    (d / "forces.csv").write_text("time\n0\n")       # a user's file inside: no longer only simulate's
    _assert_refused(["simulate", d], [tmp_path], "not empty")


def test_replay_needs_only_trial_toml_and_the_log(ctx, tmp_path):
    pytest.importorskip("can")
    d = tmp_path / "plate_only"
    d.mkdir()
    for nm in ("trial.toml", "forceplate.log"):
        shutil.copy(ctx.raw / nm, d / nm)
    head = (d / "forceplate.log").read_text().splitlines()[:50]
    (d / "forceplate.log").write_text("\n".join(head) + "\n")
    rc, err, _ = _run(["replay", d, "--can-interface", "virtual", "--can-channel", "replay-only", "--speed", "100"])
    assert rc == 0, err
    assert "replayed 50 frames" in err


def test_truncated_video_reports_the_missing_frames(ctx):
    v = ctx.raw / "video.avi"
    data = v.read_bytes()
    v.write_bytes(data[: len(data) // 2])
    rc, err, _ = _run(_track(ctx, ctx.tmp / "m.csv"))
    assert rc == 0, err
    assert "declares 81 frames" in err and "missing" in err
    n = len((ctx.tmp / "m.csv").read_text().splitlines()) - 1
    assert f"{81 - n} missing" in err


def test_sample_raw_through_track_and_identify(tmp_path):
    """The one recording not made by this project's renderer."""
    raw_src = sample("sample_raw")
    rc, err, _ = _run(["track", raw_src / "video.avi", "--config", raw_src / "trial.toml", "-o", tmp_path / "m.csv"])
    assert rc == 0, err
    assert "81 frames at 30 fps, sync LED first lit in frame 9" in err
    cols = np.genfromtxt(tmp_path / "m.csv", delimiter=",", names=True)
    truth = np.genfromtxt(raw_src / "truth_markers.csv", delimiter=",", names=True)
    np.testing.assert_allclose(cols["time"], truth["time"], atol=1e-9)
    for m in ("knee", "hip", "shoulder"):
        ok = np.isfinite(cols[f"{m}_x"]) & np.isfinite(truth[f"{m}_x"])
        assert ok.sum() >= 70
        e = np.hypot(cols[f"{m}_x"] - truth[f"{m}_x"], cols[f"{m}_y"] - truth[f"{m}_y"])[ok]
        assert np.sqrt(np.mean(e**2)) < 3e-3, m
    rc, err, _ = _run(["identify", raw_src, "-o", tmp_path / "f.csv"])
    assert rc == 0, err
    assert "4 of 2400" in err            # truth_forceplate.txt: 3 dropped, 1 bad
    f = np.genfromtxt(tmp_path / "f.csv", delimiter=",", names=True)
    tr = np.genfromtxt(raw_src / "truth.csv", delimiter=",", names=True)
    idx = np.searchsorted(tr["time"], f["time"] - 1e-9)
    for q in ("F_aN", "F_BN", "tau_k"):
        assert np.sqrt(np.nanmean((f[q] - tr[q][idx]) ** 2)) < 0.15 * np.ptp(tr[q]), q
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "m.csv"]


# --- every --help exits 0 ---------------------------------------------------------------------


def _commands():
    p = build_parser()
    out = [[]]
    for a in p._actions:
        if isinstance(a, type(p._subparsers._group_actions[0])):
            for name, sp in a.choices.items():
                out.append([name])
                for b in sp._actions:
                    if hasattr(b, "choices") and isinstance(b.choices, dict):
                        out += [[name, n] for n in b.choices]
    return out


@pytest.mark.parametrize("cmd", _commands(), ids=lambda c: " ".join(c) or "seatforce")
def test_every_help_exits_0(cmd):
    rc, err, out = _run([*cmd, "--help"])
    assert rc == 0, err
    assert "usage:" in out


# --- kills: SIGTERM / SIGKILL during the write, SIGINT during start-up --------------------------


def _start(argv, hook, tmp):
    env = dict(os.environ, SEATFORCE_TEST_HOOK=hook, PYTHONPATH=str(ROOT / "src"))
    p = subprocess.Popen([sys.executable, "-m", "seatforce", *map(str, argv)], stderr=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, text=True, env=env, cwd=tmp)
    line = p.stderr.readline()
    if line.strip() != f"seatforce-hook: {hook}":
        p.kill()
        _, rest = p.communicate()
        pytest.fail(line + rest)
    return p


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL, signal.SIGINT])
def test_a_kill_while_the_outputs_are_staged_leaves_nothing(ctx, sig):
    from seatforce.writers.atomic import unnamed_staging

    out = ctx.tmp / "out"
    out.mkdir()
    if sig == signal.SIGKILL and not unnamed_staging(out):
        pytest.skip("no O_TMPFILE on this file system: a SIGKILL can leave a hidden temporary")
    before = _snapshot(ctx.tmp)
    p = _start(["identify", ctx.t, "-o", out / "forces.csv", "--plot", out / "forces.png", "--diagnostics",
                out / "d.csv", "--report", out / "report.json"], "staged", ctx.tmp)
    # every output is written in full and waits to be named: the worst moment to die
    p.send_signal(sig)
    _, rest = p.communicate(timeout=60)
    rc = p.returncode
    assert rc == {signal.SIGTERM: 143, signal.SIGINT: 130}.get(sig, -signal.SIGKILL), rest
    if sig != signal.SIGKILL:
        assert len(rest.strip().splitlines()) == 1 and "Traceback" not in rest, rest
    assert _snapshot(ctx.tmp) == before


def test_interrupt_during_start_up(ctx):
    before = _snapshot(ctx.tmp)
    p = _start(_identify(ctx.t, ctx.tmp / "f.csv"), "startup", ctx.tmp)
    p.send_signal(signal.SIGINT)
    _, rest = p.communicate(timeout=60)
    assert p.returncode == 130
    assert rest.strip() == "seatforce: interrupted"
    assert _snapshot(ctx.tmp) == before


def test_outputs_appear_together_after_success(ctx):
    out = ctx.tmp / "o"
    rc, err, _ = _run(["identify", ctx.t, "-o", out / "forces.csv", "--plot", out / "forces.svg", "--diagnostics",
                       out / "d.csv", "--report", out / "r.json"])
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["d.csv", "forces.csv", "forces.svg", "r.json"]
    assert f"wrote {out / 'forces.csv'}, {out / 'd.csv'}, {out / 'forces.svg'}, {out / 'r.json'}" in err
    assert (out / "forces.svg").read_text().lstrip().startswith("<?xml")
    mode = (out / "forces.csv").stat().st_mode & 0o777
    um = os.umask(0)
    os.umask(um)
    assert mode == 0o666 & ~um


# --- Hypothesis properties: any input gives a result or one TrialError, never another exception ----------

from hypothesis import HealthCheck, assume, given, settings, strategies as st  # noqa: E402

from seatforce.readers.config import TrialConfig, load_config, parse_config  # noqa: E402
from seatforce.readers.csv import read_table
from seatforce.writers.csv import write_table  # noqa: E402
from seatforce.errors import TrialError  # noqa: E402

_TOML_VALUES = st.recursive(
    st.none().map(lambda _: "x") | st.booleans() | st.integers(-10**30, 10**30)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12)
_KEYS = st.sampled_from(["format", "name", "subject", "segments", "chair", "seat_contact", "noise", "forceplate",
                         "camera", "data", "markers", "mass_kg", "height_m", "sex", "shank", "thigh", "torso",
                         "mu_B", "D1_m", "mode", "homography", "led_roi", "hsv_lo", "hsv_hi", "knee", "dbc",
                         "angles", "rate_hz", "length_m", "com_m", "inertia_kgm2"])


def _sim_toml():
    from seatforce.sim.simulate import trial_toml
    return trial_toml(simulate(SimOptions(kind="push", duration=0.5, seed=0)))


_BASE = None


def _base_raw():
    global _BASE
    if _BASE is None:
        import tomllib
        _BASE = tomllib.loads(_sim_toml() + '\n[forceplate]\nrate_hz = 1000.0\ngain_N_per_count = 0.05\n'
                              'offset_counts = 1200\n\n[camera]\nhomography = [[0.003, 0.0, -0.85], '
                              '[0.0, -0.003, 0.8], [0.0, 0.0, 1.0]]\nled_roi = [8, 8, 24, 24]\n\n[markers]\n'
                              'knee = { hsv_lo = [50, 120, 100], hsv_hi = [70, 255, 255] }\n')
    return _BASE


def _set_path(d, path, value):
    import copy
    d = copy.deepcopy(d)
    t = d
    for k in path[:-1]:
        if not isinstance(t.get(k), dict):
            t[k] = {}
        t = t[k]
    t[path[-1]] = value
    return d


@settings(max_examples=300, deadline=None)
@given(path=st.lists(_KEYS, min_size=1, max_size=3), value=_TOML_VALUES)
def test_parse_config_gives_a_config_or_one_trial_error(path, value):
    raw = _set_path(_base_raw(), path, value)
    try:
        cfg = parse_config(raw, "t/trial.toml")
    except TrialError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("t/trial.toml")
    else:
        assert isinstance(cfg, TrialConfig)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.one_of(st.text(max_size=400), st.binary(max_size=400).map(lambda b: b.decode("latin-1"))),
       cut=st.integers(0, 2000), keep_head=st.booleans())
def test_any_trial_toml_text_gives_a_config_or_one_trial_error(tmp_path_factory, text, cut, keep_head):
    base = _sim_toml()
    body = (base[:cut] + text + base[cut:]) if keep_head else text
    p = tmp_path_factory.mktemp("toml") / "trial.toml"
    p.write_bytes(body.encode("utf-8", errors="surrogatepass"))
    try:
        load_config(p)
    except TrialError as exc:
        assert "\n" not in str(exc)


_FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.lists(st.tuples(_FINITE | st.just(float("nan")), _FINITE | st.just(float("nan"))), min_size=1,
                     max_size=30),
       t0=st.floats(-1e6, 1e6), dt=st.floats(1e-3, 10.0))
def test_write_then_read_table_gives_the_same_numbers(tmp_path_factory, data, t0, dt):
    a = np.array(data, float).reshape(-1, 2)
    t = t0 + dt * np.arange(a.shape[0])
    assume(np.all(np.diff(np.array([float(f"{v:.10g}") for v in t])) > 0))
    p = tmp_path_factory.mktemp("csv") / "x.csv"
    write_table(p, {"time": t, "a": a[:, 0], "b": a[:, 1]})
    tab = read_table(p, allowed=lambda h: h in ("a", "b"))
    for name, want in (("time", t), ("a", a[:, 0]), ("b", a[:, 1])):
        got = tab.columns[name]
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        ok = np.isfinite(want)
        np.testing.assert_allclose(got[ok], want[ok], rtol=6e-10, atol=0)
    assert [q.name for q in p.parent.iterdir()] == ["x.csv"]   # no temporary left


_CAN_LINE = st.builds(lambda ts, aid, data: f"({ts:.6f}) can0 {aid}#{data}",
                      st.floats(0, 2e9), st.sampled_from(["120", "121", "00000120", "7FF", "1FFFFFFF", "ZZ", ""]),
                      st.binary(max_size=9).map(bytes.hex))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=st.one_of(st.binary(max_size=600),
                         st.lists(st.one_of(_CAN_LINE, st.text(max_size=40)), max_size=20)
                         .map(lambda ls: "\n".join(ls).encode("utf-8", errors="surrogatepass"))),
       suffix=st.sampled_from([".log", ".asc", ".blf", ".csv", ".trc", ".mf4", ".bin"]))
def test_any_can_log_gives_frames_or_one_trial_error(tmp_path_factory, content, suffix):
    from seatforce.readers.config import ForcePlate

    from seatforce.readers.forceplate import decode_forceplate, read_messages

    p = tmp_path_factory.mktemp("can") / f"forceplate{suffix}"
    p.write_bytes(content)
    try:
        msgs = read_messages(p)
    except TrialError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)
    else:
        assert isinstance(msgs, list)
    try:
        s = decode_forceplate(p, ForcePlate(1000.0, 0.05, 1200.0))
    except TrialError as exc:
        assert "\n" not in str(exc)
    else:
        assert s.t.size == s.F_aN.size and s.lost + s.invalid <= s.t.size



def _all_options():
    """(command, option) of every option of every (sub)command."""
    p = build_parser()
    sub = p._subparsers._group_actions[0]
    out = []

    def walk(name, parser):
        for a in parser._actions:
            if isinstance(a, type(sub)):
                for n, sp in a.choices.items():
                    walk(f"{name} {n}".strip(), sp)
            if a.option_strings and "--help" not in a.option_strings:
                out.append((name, tuple(a.option_strings)))
    walk("", p)
    return out


def test_readme_documents_every_command_and_option():
    text = (ROOT / "README.md").read_text()
    cmds = {c for c, _ in _all_options()} | set(build_parser()._subparsers._group_actions[0].choices)
    missing = [c for c in sorted(cmds) if f"seatforce {c}" not in text]
    assert not missing, f"commands not in README.md: {missing}"
    undocumented = sorted({f"{c} {'/'.join(o)}" for c, o in _all_options()
                           if not any(f"{x} " in text or f"{x}`" in text or f"{x}]" in text for x in o)})
    assert not undocumented, f"options not in README.md: {undocumented}"


@settings(max_examples=150, deadline=None)
@given(value=st.one_of(st.text(max_size=12), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.integers(-10**20, 10**20).map(str)),
       option=st.sampled_from([("replay", "--speed", float, 0.0, True), ("replay", "--delay", float, 0.0, False),
                               ("simulate", "--fps", float, 1.0, False), ("simulate", "--seed", int, 0, False),
                               ("batch", "--workers", int, 1, False), ("simulate", "--duration", float, 0.0, True)]))
def test_any_option_value_is_taken_in_range_or_refused_in_one_line(value, option):
    cmd, opt, kind, lo, lo_open = option
    base = {"replay": ["replay", "t", "--can-interface", "virtual", "--can-channel", "x"],
            "simulate": ["simulate", "d"], "batch": ["batch", "d", "-o", "o"]}[cmd]
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            args = build_parser().parse_args([*base, f"{opt}={value}"])
        except SystemExit as e:
            assert e.code == 2
            lines = err.getvalue().strip().splitlines()
            assert len(lines) == 1 and opt in lines[0], err.getvalue()
            return
    got = getattr(args, opt.lstrip("-"))
    assert isinstance(got, kind) and np.isfinite(got) and (got > lo if lo_open else got >= lo)
    assert "_" not in value
