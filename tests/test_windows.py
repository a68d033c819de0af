"""Long recordings in overlapping windows: the plan tiles the trial, the seams
are invisible against the whole-trial solve (same noise levels: equal within
1e-3 of each quantity's range; noise tuned on the first window: inside the
whole solve's bands), the report describes the whole run, and windows on
real Dask worker processes give what one process gives."""
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from seatforce.cli.main import main
from seatforce.estimation.results import SolverReport, SolverStatus
from seatforce.estimation.windows import merge_solver_reports, plan_windows, stitch, take
from seatforce import load_trial

from seatforce import identify
from seatforce.sim import SimOptions, simulate, write_trial
import seatforce
from seatforce import Windows


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 5000), frames=st.integers(1, 2000), margin=st.integers(0, 500))
def test_plan_tiles_the_rows_and_reaches_beyond_each_core(n, frames, margin):
    plan = plan_windows(n, frames, margin)
    assert plan[0].core_start == 0 and plan[-1].core_stop == n
    for a, b in zip(plan[:-1], plan[1:]):
        assert a.core_stop == b.core_start                      # no row twice, none left out
    for w in plan:
        assert w.start == max(0, w.core_start - margin) and w.stop == min(n, w.core_stop + margin)
        assert w.core_stop - w.core_start <= frames + margin
        assert w.core.stop - w.core.start == w.core_stop - w.core_start
    if len(plan) > 1:
        assert plan[-1].core_stop - plan[-1].core_start >= min(margin, frames)


def test_plan_refuses_nonsense():
    with pytest.raises(ValueError):
        plan_windows(10, 0, 3)
    with pytest.raises(ValueError):
        plan_windows(0, 10, 3)


def test_take_and_stitch_are_inverse():
    from seatforce.model.chain import ChainState
    rng = np.random.default_rng(0)
    cs = ChainState(*(rng.normal(size=(50, 3)) for _ in ChainState._fields))
    obj = {"a": rng.normal(size=(50, 2)), "state": cs, "none": None}
    parts = [take(obj, slice(a, b)) for a, b in ((0, 7), (7, 30), (30, 50))]
    back = stitch(parts)
    np.testing.assert_array_equal(back["a"], obj["a"])
    assert type(back["state"]) is ChainState
    np.testing.assert_array_equal(back["state"].hip, cs.hip)
    assert back["none"] is None


def test_merged_solver_report_is_the_worst():
    ok = SolverReport(SolverStatus.SOLVED, 10, 0.5, 1e-9, False, SolverStatus.SOLVED, 1.0)
    almost = SolverReport(SolverStatus.ALMOST_SOLVED, 30, 0.7, 1e-7, True, SolverStatus.MAX_ITERATIONS, 2.0)
    m = merge_solver_reports([ok, almost, ok])
    assert m.status is SolverStatus.ALMOST_SOLVED and m.first_status is SolverStatus.MAX_ITERATIONS
    assert m.iterations == 50 and m.fallback and m.tolerance == 1e-7
    assert m.solve_time_s == pytest.approx(1.7)
    assert merge_solver_reports([None, None]) is None


def test_when_to_window():
    assert Windows().resolved(20_000) is None
    assert Windows().resolved(20_001).frames == 5000 and Windows().resolved(20_001).scheduler is None
    assert Windows(frames=0).resolved(10**6) is None
    assert Windows(frames=200).resolved(200) is None
    assert Windows(frames=200).resolved(201).frames == 200


@pytest.fixture(scope="module")
def long_trial(tmp_path_factory):
    """12 s at 50 Hz (600 frames) with gaps and glitches: 3 windows of 200 frames."""
    d = tmp_path_factory.mktemp("long") / "trial"
    write_trial(simulate(SimOptions(kind="long", duration=12.0, fps=50.0, seed=11, gaps=2, outliers=2)), d)
    trial = load_trial(d)
    return trial, identify(trial)


def _rel(a, b, ref):
    rng = np.maximum(np.ptp(ref, 0), 1.0)
    return np.nanmax(np.abs(a - b) / rng, 0)


def test_seams_are_invisible_with_the_same_noise_levels(long_trial):
    trial, whole = long_trial
    win = identify(trial, window=Windows(frames=200, margin=80, workers=1))
    assert win.report.windows["count"] == 3
    np.testing.assert_array_equal(win.time, whole.time)
    assert _rel(win.x, whole.x, whole.x).max() < 1e-3
    assert _rel(win.lo, whole.lo, whole.x).max() < 1e-3 and _rel(win.hi, whole.hi, whole.x).max() < 1e-3
    np.testing.assert_allclose(win.state.theta, whole.state.theta, atol=1e-6)
    # the report describes the whole run: counts summed over the cores only
    rw, r1 = win.report, whole.report
    assert rw.frames == r1.frames == whole.time.size
    assert rw.kinematics.missing == r1.kinematics.missing > 0
    assert rw.kinematics.rejected == r1.kinematics.rejected > 0
    assert rw.contacts == r1.contacts
    assert rw.forces == r1.forces
    assert rw.band_share == pytest.approx(r1.band_share, abs=1e-6)
    assert rw.solver.status is SolverStatus.SOLVED and rw.solver.iterations > r1.solver.iterations


def test_default_windows_tune_once_on_the_whole_recording_and_equal_the_whole_solve(long_trial):
    """The default: the smoother's noise tuned once on the whole recording, then fixed in every
    window, so the windowed result equals the whole-trial solve within 1e-3 of each range."""
    trial, whole = long_trial
    win = identify(trial, window=Windows(frames=200, margin=80, workers=1))
    assert win.report.windows["count"] == 3
    assert _rel(win.x, whole.x, whole.x).max() < 1e-3
    assert _rel(win.lo, whole.lo, whole.x).max() < 1e-3 and _rel(win.hi, whole.hi, whole.x).max() < 1e-3
    inside = (win.x >= whole.lo - 1e-9) & (win.x <= whole.hi + 1e-9)
    assert inside.all()
    assert [c.sd for c in win.report.kinematics.channels] == [c.sd for c in whole.report.kinematics.channels]


def test_seat_contact_decided_window_by_window(tmp_path):
    d = tmp_path / "lift"
    write_trial(simulate(SimOptions(kind="liftoff", seed=7, seat_mode="auto")), d)
    trial = load_trial(d)
    assert trial.config.seat_contact == "auto"
    whole = identify(trial)
    win = identify(trial, window=Windows(frames=50, margin=60, workers=1))
    assert win.report.windows["count"] >= 3
    assert np.mean(win.seat_on == whole.seat_on) > 0.97
    assert (~win.seat_on).any() and win.report.seat.startswith("seat contact auto:")
    if (win.seat_on == whole.seat_on).all():
        assert _rel(win.x, whole.x, whole.x).max() < 1e-3


def test_windows_on_dask_workers_equal_in_process(long_trial, tmp_path):
    trial, _ = long_trial
    here = identify(trial, window=Windows(frames=200, margin=80, workers=1))
    there = identify(trial, window=Windows(frames=200, margin=80, workers=2))
    assert there.report.windows["executor"] == "dask" and here.report.windows["executor"] == "in-process"
    np.testing.assert_array_equal(there.x, here.x)
    np.testing.assert_array_equal(there.hi, here.hi)


def test_cli_windows_and_refuses_a_negative_size(long_trial, tmp_path, capsys):
    trial, whole = long_trial
    out, rep = tmp_path / "forces.csv", tmp_path / "report.json"
    assert main(["identify", str(trial.directory), "-o", str(out), "--window-frames", "200", "--workers", "1",
                 "--report", str(rep)]) == 0
    cols = np.genfromtxt(out, delimiter=",", names=True)
    assert cols.size == whole.time.size and "F_CT_hi" in cols.dtype.names
    r = json.loads(rep.read_text())
    assert r["windows"] == {"count": 3, "frames": 200, "margin": 300, "executor": "in-process"}
    assert r["frames"] == whole.time.size
    capsys.readouterr()
    assert main(["identify", str(trial.directory), "-o", str(tmp_path / "x.csv"), "--window-frames", "-5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--window-frames" in err[0]
    assert not (tmp_path / "x.csv").exists()


@pytest.fixture(scope="module")
def friction_trial():
    """20 s with F_aT measured and true coefficients off the prior: friction is estimated."""
    return seatforce.simulate(kind="long", duration=20.0, seed=3, measure=("F_aT",), mu_from_prior=5)


@pytest.mark.parametrize("rebuild", [False, True])
def test_windowed_friction_equals_the_whole_trials(friction_trial, monkeypatch, rebuild):
    """Friction is estimated once per recording, from the windows' summed profile derivatives: the
    same coefficients and sd as the whole-trial solve (issue 21: mu within 0.002, sd within 10 %),
    whether the windows' problems are kept (in this process) or rebuilt where they run (Dask, long)."""
    import seatforce.offline as offline
    whole = identify(friction_trial)
    if rebuild:
        monkeypatch.setattr(offline._InProcess, "local", False)
    win = identify(friction_trial, window=Windows(frames=300, margin=150))
    fw, fv = whole.report.friction, win.report.friction
    assert fw.source == "estimated" and win.report.windows["count"] == 4
    assert abs(fv.mu_B - fw.mu_B) < 0.002 and abs(fv.mu_C - fw.mu_C) < 0.002
    assert fv.sd_B == pytest.approx(fw.sd_B, rel=0.1) and fv.sd_C == pytest.approx(fw.sd_C, rel=0.1)
    assert _rel(win.x, whole.x, whole.x).max() < 1e-3
