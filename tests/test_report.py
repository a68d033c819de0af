"""The --report JSON against its documented keys (docs/report.md), and the
typed solver report: explicit status mapping, the fallback path, the active
bounds of the seat edge in seat-off frames."""
import json
import re
from pathlib import Path

import numpy as np
import pytest

from seatforce.cli.main import main
from seatforce.estimation.results import BOUND_NAMES, SEAT_BOUNDS, SolverStatus

ROOT = Path(__file__).resolve().parents[1]


def _documented():
    keys = set()
    for line in (ROOT / "docs" / "report.md").read_text().splitlines():
        m = re.match(r"^\| `([^`]+)`(?:, `([^`]+)`)? \|", line)
        if m:
            keys.update(k for k in m.groups() if k)
    return keys


def _flatten(obj, prefix=""):
    out = set()
    for k, v in obj.items():
        key = prefix + k
        if prefix in ("contacts.B.", "contacts.C.", "contacts.active.", "band_share.", "timings_s."):
            key = prefix + "<x>"      # documented as a pattern: one key per state, bound, source, stage
        out.add(key)
        if isinstance(v, dict):
            out |= _flatten(v, key + ".")
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            out |= _flatten(v[0], key + "[].")
    return out


def _normalise(keys):
    return {re.sub(r"<[^>]+>", "<x>", k) for k in keys}


def test_report_json_has_exactly_the_documented_keys(tmp_path):
    out = tmp_path / "f.csv"
    rep = tmp_path / "r.json"
    assert main(["identify", str(ROOT / "examples" / "thrust"), "-o", str(out), "--report", str(rep)]) == 0
    d = json.loads(rep.read_text())
    got = _normalise(_flatten(d))
    doc = _normalise(_documented())
    # parents of documented children are keys too
    doc |= {k.rsplit(".", 1)[0] for k in doc if "." in k and not k.rsplit(".", 1)[0].endswith("[]")}
    doc |= {k.split("[]")[0] for k in doc if "[]" in k}
    doc |= {re.sub(r"\.<x>$", "", k) for k in doc}
    assert got - doc == set(), f"undocumented keys: {sorted(got - doc)}"
    assert {k for k in doc if not k.endswith("<x>")} - got == set()
    assert d["solver"]["status"] == "solved" and d["solver"]["fallback"] is False
    assert d["friction"]["source"] == "prior" and d["friction"]["mu_B"] == pytest.approx(0.3)
    assert d["forces"][0]["quantity"] == "F_aN" and d["forces"][0]["sd_source"] == "trial.toml"
    assert d["frames"] == len(out.read_text().splitlines()) - 1


def test_every_clarabel_status_maps_to_its_own():
    clarabel = pytest.importorskip("clarabel")
    names = [s for s in dir(clarabel.SolverStatus) if not s.startswith("_")]
    mapped = {SolverStatus.from_clarabel(getattr(clarabel.SolverStatus, s)) for s in names}
    assert len(mapped) == len(names)          # no two Clarabel statuses collapse into one
    assert SolverStatus.from_clarabel(clarabel.SolverStatus.Solved).usable
    assert not SolverStatus.from_clarabel(clarabel.SolverStatus.InsufficientProgress).usable


def test_seat_off_frames_hide_only_the_seat_edge_bounds():
    assert [BOUND_NAMES[i] for i in SEAT_BOUNDS] == ["F_BN>=0", "F_BT<=muF_BN", "-F_BT<=muF_BN"]
    from seatforce.estimation.qp import ForceQP, hessian_blocks
    from test_qp import _problem
    T, seat_on = _problem(seat_off_from=25)
    D, B, g = hessian_blocks(T)
    qp = ForceQP(seat_on)
    # push the seat back's normal force against its bound: F_CN >= 0 must be reported where it holds
    g = g.copy(); g[:, 8] += 1e7
    sol = qp.solve(D, B, g, mu_B_max=0.5, mu_C_max=0.5)
    assert sol.report.status.usable
    off = ~seat_on
    assert sol.active[off][:, 2].any(), "F_CN>=0 active in seat-off frames must not be masked"
    assert not sol.active[off][:, list(SEAT_BOUNDS)].any()


def test_a_failed_first_solve_falls_back_and_says_so():
    from seatforce.estimation.qp import ForceQP, hessian_blocks
    from test_qp import _problem
    T, seat_on = _problem()
    D, B, g = hessian_blocks(T)
    qp = ForceQP(seat_on, max_iter=2)           # the first solve cannot finish in two iterations
    sol = qp.solve(D, B, g, mu_B_max=0.5, mu_C_max=0.5)
    rep = sol.report
    assert rep.first_status is SolverStatus.MAX_ITERATIONS
    assert rep.fallback and rep.tolerance == qp.fallback_tol and rep.status.usable
    assert "fallback" in rep.describe() and qp.fallbacks == 1
    good = ForceQP(seat_on).solve(D, B, g, mu_B_max=0.5, mu_C_max=0.5)
    assert good.report.status.usable and good.report.first_status is not SolverStatus.MAX_ITERATIONS
    np.testing.assert_allclose(sol.x, good.x, atol=0.5)


def test_frames_missing_from_a_truncated_video_are_counted(tmp_path, raw_trial_dir):
    """A video cut short (its header declares more frames than can be read):
    identify says so on stderr and in the report, never silently short."""
    import shutil
    import subprocess
    import sys
    pytest.importorskip("cv2")
    d = tmp_path / "t"
    shutil.copytree(raw_trial_dir, d)
    for p in d.iterdir():
        p.chmod(0o644)
    video = d / "video.avi"
    data = video.read_bytes()
    video.write_bytes(data[: len(data) * 2 // 3])
    rep = tmp_path / "r.json"
    r = subprocess.run([sys.executable, "-m", "seatforce", "identify", str(d), "-o", str(tmp_path / "f.csv"),
                        "--report", str(rep)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    missing = json.loads(rep.read_text())["kinematics"]["video_frames_missing"]
    assert missing and missing > 0
    assert f"({missing} video frames unreadable)" in r.stderr


def test_sts_torques_report(tmp_path, sts_trial_dir):
    out, rep = tmp_path / "t.csv", tmp_path / "r.json"
    assert main(["sts", "torques", str(sts_trial_dir), "-o", str(out), "--report", str(rep)]) == 0
    d = json.loads(rep.read_text())
    keys = {"trial", "frames", "phase_frames", "whole_trial", "seat_off_s", "seat_off_from", "kinematics", "cost_J",
            "mean_abs_torque_Nm", "feet_plate_residual", "plates", "band_share", "warnings", "version"}
    assert set(d) == keys
    rows = len(out.read_text().splitlines()) - 1
    assert d["frames"] == rows and 0 < d["phase_frames"] <= rows
    assert d["seat_off_from"] in ("seat plate", "kinematics", "none") and d["cost_J"] > 0
    for k in keys:
        assert f"`{k}`" in (ROOT / "docs" / "report.md").read_text()
