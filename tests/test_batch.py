"""Batches on Dask: a real local cluster (worker processes), and the same work
sent to a `dask scheduler` with two `dask worker` processes on loopback."""
import csv
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from seatforce.batch.run import run_batch, run_sensitivity, parse_vary
from seatforce.cli.main import main
from seatforce.errors import TrialError

from seatforce.sim import SimOptions, simulate, write_trial

pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch") / "trials"
    for i, kind in enumerate(("thrust", "push", "rocking", "liftoff")):
        write_trial(simulate(SimOptions(kind=kind, seed=30 + i)), d / f"t{i}_{kind}")
    (d / "broken").mkdir()
    (d / "broken" / "trial.toml").write_text('format = "seatforce-trial/1"\n[chair]\nD1_m = 0.3\n')
    return d


def _rows(path):
    with open(path, newline="") as fh:
        return {r["trial"]: r for r in csv.DictReader(fh)}


def _single(trial, tmp_path):
    out = tmp_path / f"{trial.name}.csv"
    assert main(["identify", str(trial), "-o", str(out)]) == 0
    return np.genfromtxt(out, delimiter=",", names=True)


def _check(folder, out, tmp_path):
    rows = _rows(out / "summary.csv")
    assert rows["broken"]["status"] == "failed" and "missing" in rows["broken"]["error"]
    for t in sorted(folder.iterdir()):
        if t.name == "broken":
            continue
        assert rows[t.name]["status"] == "ok", rows[t.name]
        a = np.genfromtxt(out / t.name / "forces.csv", delimiter=",", names=True)
        b = _single(t, tmp_path)
        for k in a.dtype.names:
            np.testing.assert_allclose(a[k], b[k], rtol=1e-6, atol=1e-9, equal_nan=True)
        assert (out / t.name / "forces.png").is_file()
        assert int(rows[t.name]["frames"]) == a.size


def test_local_cluster_batch_equals_identify_and_skips_done(folder, tmp_path):
    out = tmp_path / "out"
    rows, skipped = run_batch(folder, out, workers=2, progress=False)
    assert skipped == 0 and len(rows) == 5
    _check(folder, out, tmp_path)
    rows, skipped = run_batch(folder, out, workers=2, progress=False)
    assert skipped == 4                          # done trials are not redone; the broken one is retried
    rows, skipped = run_batch(folder, out, workers=2, progress=False, redo=True)
    assert skipped == 0


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_same_result_on_a_dask_scheduler_with_two_workers(folder, tmp_path):
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(2.0)
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr,
                                           "--nthreads", "1", "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        out = tmp_path / "remote"
        assert main(["batch", str(folder), "-o", str(out), "--scheduler", addr]) == 0
        _check(folder, out, tmp_path)
        del dask
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_unreachable_scheduler_is_one_clear_line(folder, tmp_path, capsys):
    rc = main(["batch", str(folder), "-o", str(tmp_path / "x"), "--scheduler", f"tcp://127.0.0.1:{_free_port()}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "scheduler" in err[0]


def test_sensitivity_grid(folder, tmp_path):
    varies = [parse_vary("mu_C=0.2:0.4:3"), parse_vary("chair.footrest_deg=15:45:2")]
    keys, rows = run_sensitivity(folder / "t0_thrust", varies, tmp_path / "s", workers=2, progress=False)
    assert keys == ["mu_C", "chair.footrest_deg"] and len(rows) == 6
    assert all(r["status"] == "ok" for r in rows)
    by = {(r["mu_C"], r["chair.footrest_deg"]): r for r in rows}
    # a steeper footrest takes the tangential foot force down (the paper's Fig. 12)
    assert by[(0.3, 45.0)]["peak_F_aT"] < by[(0.3, 15.0)]["peak_F_aT"]
    assert main(["sensitivity", str(folder / "t0_thrust"), "--vary", "mu_C=0.25:0.35:2", "-o",
                 str(tmp_path / "s2"), "--workers", "2"]) == 0
    assert (tmp_path / "s2" / "sensitivity.png").stat().st_size > 10_000
    with pytest.raises(TrialError):
        parse_vary("mu_C=0.2")
    assert main(["sensitivity", str(folder / "t0_thrust"), "--vary", "nosuchkey=1:2:2", "-o", str(tmp_path / "s3")]) == 2
