"""Robustness round 3 (issue 23): nothing lost, nothing invented from data
that do not fit, nothing hangs.

The discipline of tests/test_failures.py: each refused case exits 2 with one
line on stderr, leaves every input byte-for-byte untouched and no output or
temporary file behind; a case that could hang is run as a subprocess that
must end within 30 s.
"""
import http.server
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from test_failures import Ctx, _assert_refused, _run, _snapshot, _start, good, good_markers, raw_src, sts_src  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 30


@pytest.fixture
def ctx(tmp_path, good, good_markers, raw_src, sts_src):  # noqa: F811
    return Ctx(tmp_path, good, good_markers, raw_src, sts_src)


def _cli(argv, *, cwd, timeout=HANG_S, env=None):
    """Run ``seatforce argv`` as a process that must end within ``timeout`` s:
    (status, stderr)."""
    full = dict(os.environ, PYTHONPATH=str(ROOT / "src"), **(env or {}))
    p = subprocess.run([sys.executable, "-m", "seatforce", *map(str, argv)], cwd=cwd, env=full,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=timeout)
    return p.returncode, p.stderr


def _one_line(rc, err, *needles):
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# --- options: one strict parser for every number ---------------------------------------------------

OPTION_CASES = {
    "identify --window-frames 1_0": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--window-frames", "1_0"],
                                     ("--window-frames", "not a number")),
    "identify --window-frames -1": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--window-frames", "-1"],
                                    ("--window-frames",)),
    "identify --workers 0": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--workers", "0"], ("--workers",)),
    "identify --workers -1": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--workers", "-1"], ("--workers",)),
    "identify --workers 1_0": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--workers", "1_0"],
                               ("--workers", "not a number")),
    "identify --workers 2.0": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--workers", "2.0"],
                               ("--workers", "whole number")),
    "batch --workers 1_0": (lambda c: ["batch", c.tmp, "-o", c.tmp / "b", "--workers", "1_0"], ("--workers",)),
    "batch --workers -1": (lambda c: ["batch", c.tmp, "-o", c.tmp / "b", "--workers", "-1"], ("--workers",)),
    "identify --scheduler malformed": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--scheduler", "nonsense"],
                                       ("--scheduler", "tcp://host:8786")),
    "identify --scheduler port 99999": (lambda c: ["identify", c.t, "-o", c.tmp / "f.csv", "--scheduler",
                                                   "tcp://127.0.0.1:99999"], ("--scheduler",)),
    "smooth --sd 1_0": (lambda c: ["smooth", c.t / "angles.csv", "-o", c.tmp / "s.csv", "--sd", "theta1=1_0"],
                        ("--sd", "not a number")),
    "smooth --sd 0": (lambda c: ["smooth", c.t / "angles.csv", "-o", c.tmp / "s.csv", "--sd", "theta1=0"],
                      ("--sd", "positive")),
    "smooth --sd -1": (lambda c: ["smooth", c.t / "angles.csv", "-o", c.tmp / "s.csv", "--sd", "theta1=-1"],
                       ("--sd", "positive")),
    "simulate --mu-from-prior 1_0": (lambda c: ["simulate", c.tmp / "s", "--mu-from-prior", "1_0"],
                                     ("--mu-from-prior",)),
    "simulate --mu-from-prior -1": (lambda c: ["simulate", c.tmp / "s", "--mu-from-prior", "-1"],
                                    ("--mu-from-prior",)),
    "simulate --seed 1_0": (lambda c: ["simulate", c.tmp / "s", "--seed", "1_0"], ("--seed",)),
    "sensitivity --vary COUNT 1_0": (lambda c: ["sensitivity", c.t, "--vary", "mu_C=0.2:0.4:1_0", "-o", c.tmp / "s"],
                                     ("--vary", "COUNT")),
    "sensitivity --vary COUNT 0": (lambda c: ["sensitivity", c.t, "--vary", "mu_C=0.2:0.4:0", "-o", c.tmp / "s"],
                                   ("--vary", "COUNT")),
    "sensitivity --vary START 1_0": (lambda c: ["sensitivity", c.t, "--vary", "mu_C=1_0:0.4:2", "-o", c.tmp / "s"],
                                     ("--vary",)),
    "calibrate --led-roi arabic digits": (lambda c: ["calibrate-camera", c.tmp / "p.csv", "--led-roi",
                                                     "\u0661, 2, 3, 4"], ("--led-roi",)),
}


@pytest.mark.parametrize("case", list(OPTION_CASES))
def test_option_refused(case, ctx):
    setup, needles = OPTION_CASES[case]
    _assert_refused(setup(ctx), [ctx.tmp], *needles)


def test_workers_beyond_the_machine_are_capped_and_said(monkeypatch):
    from seatforce.cli import common
    import seatforce.cluster as cluster

    monkeypatch.setattr(cluster.os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    assert cluster.worker_cap() == 3
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert common.capped_workers(1000) == 3
        assert common.capped_workers(2) == 2
    assert err.getvalue().count("\n") == 1 and "--workers 1000" in err.getvalue() and "using 3" in err.getvalue()


def test_the_whole_numbers_parser_takes_big_seeds_exactly():
    from seatforce.cli.common import ranged

    assert ranged(int, lo=0, hi=2**63 - 1)(str(2**63 - 1)) == 2**63 - 1


# --- no hangs: Dask addresses that are no scheduler ----------------------------------------------

class _Silent:
    """A TCP port that accepts connections and never says a word."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.held = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                self.held.append(self.sock.accept()[0])
            except OSError:
                return

    def close(self):
        for c in self.held:
            c.close()
        self.sock.close()


@pytest.fixture(params=["silent", "http"])
def not_a_scheduler(request):
    if request.param == "silent":
        srv = _Silent()
        yield f"tcp://127.0.0.1:{srv.port}"
        srv.close()
    else:
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        yield f"tcp://127.0.0.1:{httpd.server_address[1]}"
        httpd.shutdown()
        httpd.server_close()


def test_probe_refuses_a_port_that_is_no_scheduler(not_a_scheduler):
    from seatforce.cluster import probe_scheduler
    from seatforce.errors import TrialError

    with pytest.raises(TrialError, match="is not a Dask scheduler"):
        probe_scheduler(not_a_scheduler, handshake_s=1.0)


def test_batch_on_a_port_that_is_no_scheduler_is_refused_within_seconds(ctx, not_a_scheduler):
    pytest.importorskip("distributed")
    before = _snapshot(ctx.tmp)
    rc, err = _cli(["batch", ctx.tmp, "-o", ctx.tmp / "out", "--scheduler", not_a_scheduler], cwd=ctx.tmp)
    _one_line(rc, err, "--scheduler", "not a Dask scheduler")
    assert _snapshot(ctx.tmp) == before


def test_identify_windowed_on_a_silent_port_is_refused(ctx, monkeypatch):
    pytest.importorskip("distributed")
    import seatforce.cluster as cluster

    monkeypatch.setattr(cluster, "HANDSHAKE_TIMEOUT_S", 0.5)
    srv = _Silent()
    try:
        _assert_refused(["identify", ctx.t, "-o", ctx.tmp / "f.csv", "--window-frames", "50", "--scheduler",
                         f"tcp://127.0.0.1:{srv.port}"], [ctx.tmp], "not a Dask scheduler", "said nothing")
    finally:
        srv.close()


def test_batch_on_a_closed_port_leaves_no_empty_out_folder(ctx):
    pytest.importorskip("distributed")
    _assert_refused(["batch", ctx.tmp, "-o", ctx.tmp / "out", "--scheduler", "tcp://127.0.0.1:1"], [ctx.tmp],
                    "--scheduler", "cannot reach")


# --- forces never written from data that do not fit the chair ------------------------------------

def _edit(path, old, new):
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, 1))


def _markers_csv(d, change):
    """Rewrite markers.csv: change(header fields, rows of fields) in place."""
    p = d / "markers.csv"
    lines = p.read_text().splitlines()
    head, rows = lines[0].split(","), [r.split(",") for r in lines[1:]]
    change(head, rows)
    p.write_text("\n".join([",".join(head)] + [",".join(r) for r in rows]) + "\n")


def _swap_knee_hip(head, rows):
    for ax in "xy":
        i, j = head.index(f"knee_{ax}"), head.index(f"hip_{ax}")
        head[i], head[j] = head[j], head[i]


def _shift(axis, dv):
    def change(head, rows):
        for r in rows:
            for c in (f"{m}_{axis}" for m in ("knee", "hip", "shoulder")):
                j = head.index(c)
                r[j] = repr(float(r[j]) + dv) if r[j] else ""
    return change


def _negate_angles(d):
    p = d / "angles.csv"
    lines = p.read_text().splitlines()
    rows = [r.split(",") for r in lines[1:]]
    p.write_text("\n".join([lines[0]] + [",".join([r[0]] + [repr(-float(v)) if v else "" for v in r[1:]])
                                          for r in rows]) + "\n")


@pytest.fixture(scope="module")
def lab_src(tmp_path_factory):
    """A TRC + MOT lab trial (no extra needed)."""
    d = tmp_path_factory.mktemp("lab") / "lab"
    rc, err, _ = _run(["simulate-lab", d, "--format", "trc"])
    assert rc == 0, err
    return d


def _lab(c, lab_src, old, new):
    d = c.tmp / "lab"
    shutil.copytree(lab_src, d)
    _edit(d / "trial.toml", old, new)
    return d


FIT_CASES = {
    "origin_m 10 cm off": (lambda c, s: _lab(c, s, "origin_m = [0.25, 1.1, 0.48]", "origin_m = [0.25, 1.1, 0.58]"),
                           ("do not fit the chair", "B 0.099 m from the thigh's line", "origin_m")),
    "origin_m 10 cm off forward": (lambda c, s: _lab(c, s, "origin_m = [0.25, 1.1, 0.48]",
                                                     "origin_m = [0.25, 1.2, 0.48]"), ("do not fit", "origin_m")),
    "knee, hip, shoulder one marker": (lambda c, s: _lab(c, s, 'knee = "RKNE", hip = "RGTR", shoulder = "RSHO"',
                                                         'knee = "RKNE", hip = "RKNE", shoulder = "RKNE"'),
                                       ("knee-hip distance 0.00 m, thigh 0.40 m", "mapped to one marker")),
    "forward reversed": (lambda c, s: _lab(c, s, 'forward = "+y"', 'forward = "-y"'), ("forward reversed",)),
    "lateral axis for forward": (lambda c, s: _lab(c, s, 'forward = "+y"', 'forward = "+x"'),
                                 ("is forward a lateral axis",)),
    "knee and hip columns swapped": (lambda c, s: (d := c.markers_trial(), _markers_csv(d, _swap_knee_hip))[0],
                                     ("ankle pin A-knee distance", "knee and hip swapped")),
    "markers shifted 10 cm": (lambda c, s: (d := c.markers_trial(), _markers_csv(d, _shift("x", 0.1)))[0],
                              ("do not fit the chair", "chair frame")),
    "markers shifted 3 cm": (lambda c, s: (d := c.markers_trial(), _markers_csv(d, _shift("y", 0.03)))[0],
                             ("do not fit the chair",)),
    "angles negated": (lambda c, s: (_negate_angles(c.t), c.t)[1], ("fit negated", "clockwise")),
    "angles of another chair": (lambda c, s: (_edit(c.t / "trial.toml", "D1_m = 0.34", "D1_m = 0.24"), c.t)[1],
                                ("do not fit the chair",)),
}


@pytest.mark.parametrize("case", list(FIT_CASES))
def test_no_forces_from_data_that_do_not_fit(case, ctx, lab_src):
    make, needles = FIT_CASES[case]
    d = make(ctx, lab_src)
    _assert_refused(["identify", d, "-o", ctx.tmp / "out" / "forces.csv"], [ctx.tmp], *needles)


def test_export_without_forces_refuses_data_that_do_not_fit(ctx, lab_src):
    d = FIT_CASES["origin_m 10 cm off"][0](ctx, lab_src)
    _assert_refused(["export-opensim", d, "-o", ctx.tmp / "session"], [ctx.tmp], "do not fit the chair")


# --- nothing lost: outputs against every input, paired inputs against the trial ------------------

def _forces_of(c, d=None, *extra):
    out = c.tmp / f"forces{len(list(c.tmp.glob('forces*.csv')))}.csv"
    rc, err, _ = _run(["identify", d or c.t, "-o", out, "--no-bands", *extra])
    assert rc == 0, err
    return out


def _plate_named_like_the_session(c, lab_src):
    d = c.tmp / "labtrial"
    shutil.copytree(lab_src, d)
    (d / "plate.mot").rename(d / "sim_thrust_loads.mot")
    _edit(d / "trial.toml", 'mot = "plate.mot"', 'mot = "sim_thrust_loads.mot"')
    return d


def _other_chair(c, key, old, new):
    d = c.tmp / f"other_{key}"
    shutil.copytree(c.t, d)
    _edit(d / "trial.toml", old, new)
    return d


EXPORT_CASES = {
    "export -o TRIAL over its plate file": (lambda c, s: (d := _plate_named_like_the_session(c, s),
                                                          ["export-opensim", d, "-o", d])[1],
                                            ("sim_thrust_loads.mot", "input file")),
    "export --forces named as an output": (lambda c, s: (f := _forces_of(c), (c.tmp / "s").mkdir(),
                                                         shutil.copy(f, c.tmp / "s" / "sim_thrust_motion.mot"),
                                                         ["export-opensim", c.t, "-o", c.tmp / "s", "--forces",
                                                          c.tmp / "s" / "sim_thrust_motion.mot"])[3],
                                           ("sim_thrust_motion.mot", "input file")),
    "export output linked to an input": (lambda c, s: ((c.tmp / "s").mkdir(),
                                                       os.symlink(c.t / "angles.csv", c.tmp / "s" / "sim_thrust.osim"),
                                                       ["export-opensim", c.t, "-o", c.tmp / "s"])[2],
                                         ("sim_thrust.osim", "input file")),
    "export output is a directory": (lambda c, s: ((c.tmp / "s" / "sim_thrust_loads.xml").mkdir(parents=True),
                                                   ["export-opensim", c.t, "-o", c.tmp / "s"])[1],
                                     ("sim_thrust_loads.xml", "directory")),
    "export output is a FIFO": (lambda c, s: ((c.tmp / "s").mkdir(), os.mkfifo(c.tmp / "s" / "sim_thrust.osim"),
                                              ["export-opensim", c.t, "-o", c.tmp / "s"])[2],
                                ("sim_thrust.osim", "not a regular file")),
    "export --forces of another trial": (lambda c, s: (f := _forces_of(c, c.markers_trial(), "--window-frames",
                                                                       "0", "--method", "exact", "--smoother",
                                                                       "poly4"),
                                                       (lines := f.read_text().splitlines()),
                                                       f.write_text("\n".join(lines[:-10]) + "\n"),
                                                       ["export-opensim", c.t, "-o", c.tmp / "s", "--forces", f])[3],
                                         ("--forces", "this trial's kinematics give 120 rows")),
    "export --forces of another chair": (lambda c, s: (f := _forces_of(c, _other_chair(c, "d1", "D1_m = 0.34",
                                                                                       "D1_m = 0.32")),
                                                       ["export-opensim", c.t, "-o", c.tmp / "s", "--forces", f])[1],
                                         ("--forces", "do not close this trial's chain")),
    "export --forces of another footrest": (lambda c, s: (f := _forces_of(c, _other_chair(
        c, "fr", "footrest_deg = 20.0", "footrest_deg = 30.0")), ["export-opensim", c.t, "-o", c.tmp / "s",
                                                                  "--forces", f])[1],
                                            ("--forces", "equations of motion")),
    "export --forces of another body": (lambda c, s: (f := _forces_of(c, _other_chair(
        c, "m", "mass_kg = 17.5", "mass_kg = 14.0")), ["export-opensim", c.t, "-o", c.tmp / "s", "--forces", f])[1],
                                        ("--forces", "equations of motion")),
    "export --forces of another motion": (lambda c, s: (p := c.tmp / "push", _run(["simulate", p, "--kind", "push",
                                                                                   "--duration", "2", "--seed", "1"]),
                                                        f := _forces_of(c, p),
                                                        ["export-opensim", c.t, "-o", c.tmp / "s", "--forces", f])[3],
                                          ("--forces", "differ from this trial's measured ones")),
    "sts export -o TRIAL over its angles": (lambda c, s: (_edit(c.sts / "trial.toml", 'angles = "angles.csv"',
                                                                'angles = "sim_sts_motion.mot"'),
                                                          (c.sts / "angles.csv").rename(
                                                              c.sts / "sim_sts_motion.mot"),
                                                          ["sts", "export-opensim", c.sts, "-o", c.sts])[2],
                                            ("sim_sts_motion.mot", "input file")),
}


@pytest.mark.parametrize("case", list(EXPORT_CASES))
def test_export_refused_cleanly(case, ctx, lab_src):
    make, needles = EXPORT_CASES[case]
    argv = make(ctx, lab_src)
    _assert_refused(argv, [ctx.tmp], *needles)


def test_export_of_the_trial_s_own_forces_is_accepted(ctx):
    for extra in ((), ("--method", "exact", "--smoother", "poly4")):
        f = _forces_of(ctx, None, *extra)
        out = ctx.tmp / f"s{len(extra)}"
        rc, err, _ = _run(["export-opensim", ctx.t, "-o", out, "--forces", f])
        assert rc == 0, err
        assert len(list(out.iterdir())) == 5


def test_a_fifo_in_the_export_folder_is_never_opened(ctx):
    out = ctx.tmp / "s"
    out.mkdir()
    os.mkfifo(out / "other.xml")
    f = _forces_of(ctx)
    rc, err = _cli(["export-opensim", ctx.t, "-o", out, "--forces", f], cwd=ctx.tmp)
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted(["other.xml", "sim_thrust.osim", "sim_thrust_motion.mot",
                                                            "sim_thrust_id_setup.xml", "sim_thrust_loads.xml",
                                                            "sim_thrust_loads.mot"])


# --- every output kind written as one set ---------------------------------------------------------

KILL_CASES = {
    "export-opensim": lambda c: ["export-opensim", c.t, "-o", c.tmp / "new" / "session", "--forces", _forces_of(c)],
    "sts export-opensim": lambda c: ["sts", "export-opensim", c.sts, "-o", c.tmp / "stssession"],
    "simulate": lambda c: ["simulate", c.tmp / "new" / "sim", "--duration", "1"],
    "simulate over an earlier output": lambda c: (_run(["simulate", c.tmp / "sim", "--duration", "1"]),
                                                  ["simulate", c.tmp / "sim", "--duration", "1.5", "--markers"])[1],
    "simulate-lab trc with --truth": lambda c: ["simulate-lab", c.tmp / "lab", "--format", "trc", "--truth",
                                                c.tmp / "truth" / "t.csv"],
    "identify into new folders": lambda c: ["identify", c.t, "-o", c.tmp / "a" / "b" / "f.csv", "--report",
                                            c.tmp / "a" / "r.json", "--method", "exact", "--smoother", "poly4"],
}


@pytest.mark.parametrize("case, sig", [(c, signal.SIGKILL) for c in KILL_CASES]
                         + [("export-opensim", signal.SIGTERM), ("simulate over an earlier output", signal.SIGTERM)])
def test_a_kill_at_the_commit_leaves_nothing(case, sig, ctx):
    from seatforce.writers.atomic import unnamed_staging

    if sig == signal.SIGKILL and not unnamed_staging(ctx.tmp):
        pytest.skip("no O_TMPFILE here: a SIGKILL can leave the hidden temporaries the docs name")
    argv = KILL_CASES[case](ctx)
    ctx.sts   # the sit-to-stand copy made before the snapshot
    before = _snapshot(ctx.tmp)
    p = _start(argv, "staged", ctx.tmp)
    p.send_signal(sig)
    _, rest = p.communicate(timeout=HANG_S)
    assert p.returncode == (143 if sig == signal.SIGTERM else -signal.SIGKILL), rest
    assert _snapshot(ctx.tmp) == before


def test_an_export_appears_whole(ctx):
    f = _forces_of(ctx)
    out = ctx.tmp / "new" / "session"
    rc, err, _ = _run(["export-opensim", ctx.t, "-o", out, "--forces", f])
    assert rc == 0, err
    assert sorted(p.suffix for p in out.iterdir()) == [".mot", ".mot", ".osim", ".xml", ".xml"]
    assert not [p for p in ctx.tmp.rglob(".*")]


def test_batch_into_the_trials_folder_refuses_to_overwrite_a_trial_file(ctx):
    root = ctx.tmp / "trials"
    d = root / "t"
    shutil.copytree(ctx.t, d)
    (d / "footrest.csv").rename(d / "forces.csv")
    _edit(d / "trial.toml", "[noise]", '[data]\nfootrest = "forces.csv"\n\n[noise]')
    _assert_refused(["batch", root, "-o", root], [ctx.tmp], "forces.csv", "input file")


def test_live_report_into_the_recording_folder_is_refused(ctx):
    rec = ctx.tmp / "rec"
    rec.mkdir()
    _assert_refused(["live", "--config", ctx.raw / "trial.toml", "--camera", ctx.raw / "video.avi", "--can-interface",
                     "virtual", "--can-channel", "x", "-o", ctx.tmp / "l.csv", "--record", rec, "--report",
                     rec / "r.json"], [ctx.tmp], "--record", "overwrite")


# --- internal errors turned into refusals: all angles negated, every smoother ------------------------

@pytest.mark.parametrize("extra", [(), ("--smoother", "poly4"), ("--method", "exact", "--smoother", "poly4"),
                                   ("--window-frames", "50")])
def test_negated_angles_are_one_line_with_every_smoother(ctx, extra):
    _negate_angles(ctx.t)
    line = _assert_refused(["identify", ctx.t, "-o", ctx.tmp / "f.csv", *extra], [ctx.tmp])
    assert "internal error" not in line and "LinAlgError" not in line


def test_one_negated_angle_with_the_papers_fits_is_never_an_internal_error(ctx):
    """theta2 alone negated, the constrained estimate on the paper's polynomials: the slip speed at
    the fits' ends is many sds from zero, which once made the stick probability 0/0 (NaN into the
    banded Cholesky, an internal error).  Now refused in one line, nothing written."""
    p = ctx.t / "angles.csv"
    lines = p.read_text().splitlines()
    k = lines[0].split(",").index("theta2")
    rows = [r.split(",") for r in lines[1:]]
    for r in rows:
        r[k] = repr(-float(r[k])) if r[k] else ""
    p.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    before = _snapshot(ctx.tmp)
    rc, err, _ = _run(["identify", ctx.t, "-o", ctx.tmp / "f.csv", "--smoother", "poly4"])
    assert "internal error" not in err and "Traceback" not in err, err
    if rc != 0:
        assert rc in (1, 2) and len(err.strip().splitlines()) == 1, err
        assert set(_snapshot(ctx.tmp)) == set(before)


# --- one absurd sample, and no library warning on stderr -----------------------------------------

def _absurd(c, value="1e300"):
    lines = (c.t / "angles.csv").read_text().splitlines()
    f = lines[30].split(",")
    f[2] = value
    lines[30] = ",".join(f)
    p = c.tmp / "absurd.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_one_absurd_sample_does_not_drive_smooth(ctx):
    from seatforce.readers.csv import read_table

    rc, err, _ = _run(["smooth", ctx.t / "angles.csv", "-o", ctx.tmp / "clean.csv"])
    assert rc == 0, err
    rc, err, _ = _run(["smooth", _absurd(ctx), "-o", ctx.tmp / "s.csv"])     # warnings are errors in here
    assert rc == 0, err
    line = next(ln for ln in err.splitlines() if ln.startswith("seatforce: theta2:"))
    assert "1 rejected" in line
    sd = float(line.split("noise sd ")[1].split()[0])
    assert 0.004 < sd < 0.02, line
    got = read_table(ctx.tmp / "s.csv", allowed=lambda h: True).columns
    ref = read_table(ctx.tmp / "clean.csv", allowed=lambda h: True).columns
    assert np.max(np.abs(got["theta2"] - ref["theta2"])) < 0.01          # not flat, not ruined
    assert np.max(got["theta2_hi"] - got["theta2_lo"]) < 0.1             # bands of the noise, not of 1e300


def test_gross_outliers_leave_fast_honest_motion_alone():
    from seatforce.kinematics.kalman import channel_noise_sd, gross_outliers

    t = np.arange(600) / 100.0
    y = np.column_stack([np.sin(2 * np.pi * 3 * t), np.round(np.sin(t) * 50) / 50, np.zeros_like(t)])
    assert not gross_outliers(y).any()
    y2 = y.copy()
    y2[100, 0], y2[200, 1], y2[50, 2] = 1e300, -1e308, 5.0
    assert gross_outliers(y2).sum() == 3 and gross_outliers(y2)[[100, 200, 50], [0, 1, 2]].all()
    noisy = y + np.random.default_rng(0).normal(0, 0.01, y.shape)
    bad = noisy.copy()
    bad[300, 0] = 1e300
    np.testing.assert_allclose(channel_noise_sd(bad, t)[0][0], channel_noise_sd(noisy, t)[0][0], rtol=0.05)


def test_no_library_warning_on_stderr_from_the_command(ctx):
    rc, err = _cli(["smooth", _absurd(ctx), "-o", ctx.tmp / "s.csv"], cwd=ctx.tmp)
    assert rc == 0, err
    assert all(line.startswith("seatforce: ") for line in err.strip().splitlines()), err


# --- replay: time jumps -------------------------------------------------------------------------

def test_replay_refuses_a_time_jump_before_the_bus_opens(ctx):
    pytest.importorskip("can")
    import re

    log = ctx.raw / "forceplate.log"
    lines = log.read_text().splitlines()
    for i in range(100, len(lines)):
        m = re.match(r"\((\d+\.\d+)\)(.*)", lines[i])
        lines[i] = f"({float(m[1]) + 1e6:.6f}){m[2]}"
    log.write_text("\n".join(lines) + "\n")
    _assert_refused(["replay", ctx.raw, "--can-interface", "virtual", "--can-channel", "jump"], [ctx.tmp],
                    "frame 101", "at most 60 s")


# --- the page: Host allow-list, beyond loopback, IPv6 --------------------------------------------

@pytest.mark.parametrize("text, want", [("127.0.0.1:8765", ("127.0.0.1", 8765)), ("[::1]:8765", ("::1", 8765)),
                                        ("localhost:0", ("localhost", 0)), ("0.0.0.0:80", ("0.0.0.0", 80))])
def test_serve_addresses(text, want):
    from seatforce.cli.common import serve_address

    assert serve_address(text) == want


@pytest.mark.parametrize("text", ["::1:8765", "[::g]:80", "host:\u0661\u0662", "host:70000", "[::1]", "8765"])
def test_serve_address_refused(text):
    from seatforce.cli.common import serve_address
    from seatforce.errors import TrialError

    with pytest.raises(TrialError, match="--serve"):
        serve_address(text)


def test_host_allow_list():
    from seatforce.live.page import host_allowed

    assert host_allowed("127.0.0.1:8765", "127.0.0.1", 8765) and host_allowed("localhost:8765", "127.0.0.1", 8765)
    assert host_allowed("[::1]:8765", "::1", 8765) and host_allowed(None, "127.0.0.1", 8765)
    assert host_allowed("192.168.1.5:8765", "0.0.0.0", 8765)                     # an IP literal cannot be rebound
    assert not host_allowed("evil.example:8765", "127.0.0.1", 8765)
    assert not host_allowed("evil.example", "127.0.0.1", 8765)
    assert not host_allowed("localhost:9999", "127.0.0.1", 8765)


def test_page_refuses_a_foreign_host_and_serves_over_ipv6(capfd):
    import http.client
    from seatforce.live.page import PageServer

    for host in ("127.0.0.1", "::1"):
        try:
            srv = PageServer((host, 0))
        except Exception as exc:   # noqa: BLE001  no IPv6 on this machine
            if host == "::1":
                pytest.skip(f"no IPv6 loopback here: {exc}")
            raise
        try:
            assert srv.url.startswith("http://[::1]:" if host == "::1" else "http://127.0.0.1:")
            for name, want in ((f"evil.example:{srv.port}", 421), (f"localhost:{srv.port}", 200)):
                c = http.client.HTTPConnection(host, srv.port, timeout=10)
                c.request("GET", "/data", headers={"Host": name})
                assert c.getresponse().status == want, (host, name)
                c.close()
        finally:
            srv.close()
    err = capfd.readouterr().err
    assert err.count("refused a request for host 'evil.example") == 2


def test_serving_beyond_loopback_is_said(ctx, monkeypatch):
    import seatforce.cli.live as live
    from seatforce.errors import TrialError

    def no_bus(*a):
        raise TrialError("bus", "not opened in this test")
    monkeypatch.setattr(live, "open_bus", no_bus)
    rc, err, _ = _run(["live", "--config", ctx.raw / "trial.toml", "--camera", ctx.raw / "video.avi",
                       "--can-interface", "virtual", "--can-channel", "x", "-o", ctx.tmp / "l.csv",
                       "--serve", "0.0.0.0:0"])
    assert rc == 2 and "warning: --serve 0.0.0.0:0" in err and "open to every machine" in err, err
    rc, err, _ = _run(["live", "--config", ctx.raw / "trial.toml", "--camera", ctx.raw / "video.avi",
                       "--can-interface", "virtual", "--can-channel", "x", "-o", ctx.tmp / "l.csv",
                       "--serve", "[::1]:0"])
    assert rc == 2 and "warning" not in err and len(err.strip().splitlines()) == 1, err
