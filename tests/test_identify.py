"""identify end to end: the contract's columns, the paper's method on simulated
trials against the truth, G1 validation, and the figure."""
import csv

import numpy as np
import pytest

from seatforce import KINEMATICS, QUANTITIES
from seatforce.cli.main import main
from seatforce import load_trial

from seatforce import identify
from seatforce.sim import SimOptions, simulate, write_trial

from conftest import read_truth, sample


def _run(trial, out, *extra):
    return main(["identify", str(trial), "-o", str(out), "--method", "exact", "--smoother", "poly4", *extra])


def test_columns_follow_the_contract(tmp_path, capsys):
    d = sample("sample_thrust")
    out = tmp_path / "forces.csv"
    png = tmp_path / "forces.png"
    assert _run(d, out, "--plot", str(png)) == 0
    with out.open() as fh:
        header = next(csv.reader(fh))
    expect = ["time", *QUANTITIES, *[f"{q}_{s}" for q in QUANTITIES for s in ("lo", "hi")], *KINEMATICS]
    assert header == expect
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 210                       # every angle row from 0 to the end of the force
    assert rows[0]["F_aN_lo"] == ""               # the exact method gives no band: empty, not zeros
    assert png.stat().st_size > 20_000
    assert _run(d, tmp_path / "nb.csv", "--no-bands") == 0
    with (tmp_path / "nb.csv").open() as fh:
        assert "F_aN_lo" not in next(csv.reader(fh))


def test_g2_uses_the_measured_force_and_matches_truth_on_a_paper_like_push(tmp_path):
    sim = simulate(SimOptions(kind="push", seed=4))
    write_trial(sim, tmp_path / "t")
    ident = identify(load_trial(tmp_path / "t"), method="exact", smoother="poly4")
    np.testing.assert_allclose(ident.x[:, 0], ident.F_aN_measured)
    tr = sim.truth
    for k, q in enumerate(QUANTITIES):
        rng = np.ptp(tr[q]) or 1.0
        if q in ("F_aN",):
            continue
        err = np.sqrt(np.mean((ident.x[:, k] - tr[q]) ** 2)) / max(rng, 20.0)
        assert err < 0.35, (q, err)


def test_g1_estimates_the_footrest_force_with_the_seat_contact_off(tmp_path):
    d = sample("sample_liftoff")
    ident = identify(load_trial(d), method="exact", smoother="poly4")
    assert ident.report.solve == "G1"
    assert np.all(ident.x[:, 6] == 0) and np.all(ident.x[:, 7] == 0)
    assert not np.allclose(ident.x[:, 0], ident.F_aN_measured)
    tr = read_truth(d / "truth.csv")
    # the paper's fixed friction direction and poly4 are off on this hold-and-return
    # motion; the estimate still has the measured force's level
    assert abs(np.mean(ident.x[:, 0]) - np.mean(tr["F_aN"])) < 0.25 * np.mean(tr["F_aN"])


def test_one_angle_and_the_chain_give_the_other_two(tmp_path):
    sim = simulate(SimOptions(kind="push", seed=2, one_angle=True, angle_sd_deg=0.05))
    write_trial(sim, tmp_path / "t")
    ident = identify(load_trial(tmp_path / "t"), method="exact", smoother="poly4")
    for k in range(3):
        assert np.sqrt(np.mean((ident.state.theta[:, k] - sim.truth[f"theta{k + 1}"]) ** 2)) < np.radians(0.5)


def test_markers_give_the_angles(tmp_path):
    sim = simulate(SimOptions(kind="push", seed=3, markers=True, marker_sd_m=0.0005))
    write_trial(sim, tmp_path / "t")
    ident = identify(load_trial(tmp_path / "t"), method="exact", smoother="poly4")
    assert ident.report.kinematics.source == "markers"
    for k in range(3):
        assert np.sqrt(np.mean((ident.state.theta[:, k] - sim.truth[f"theta{k + 1}"]) ** 2)) < np.radians(0.5)


def test_missing_force_samples_are_counted_not_filled(tmp_path, capsys):
    sim = simulate(SimOptions(kind="push", seed=5))
    write_trial(sim, tmp_path / "t")
    lines = (tmp_path / "t" / "footrest.csv").read_text().splitlines()
    for i in range(100, 140):
        lines[i] = lines[i].split(",")[0] + ","
    (tmp_path / "t" / "footrest.csv").write_text("\n".join(lines) + "\n")
    assert _run(tmp_path / "t", tmp_path / "f.csv") == 0
    err = capsys.readouterr().err
    assert "F_aN: 40 of 1200 samples missing" in err
    ident = identify(load_trial(tmp_path / "t"), method="exact", smoother="poly4")
    assert ident.report.force("F_aN").missing == 40
    assert ident.report.force("F_aN").frames_without >= 1
    assert np.isnan(ident.x).any(axis=1).sum() == ident.report.force("F_aN").frames_without


def test_force_at_the_frames():
    from seatforce.estimation.measurements import frame_means, interpolate_at
    tf = np.arange(0, 1.0, 0.001)
    f = 100 + 50 * tf
    f_gap = f.copy(); f_gap[500:520] = np.nan
    t = np.array([0.0, 0.0166667, 0.25, 0.505, 0.51, 0.999, 1.5])
    got = interpolate_at(t, tf, f_gap)
    np.testing.assert_allclose(got[[0, 1, 2, 5]], 100 + 50 * t[[0, 1, 2, 5]], rtol=1e-12)
    assert np.isnan(got[3]) and np.isnan(got[4]) and np.isnan(got[6])      # gaps and beyond: not bridged
    m, n, _ = frame_means(np.array([0.25, 0.505]), tf, f_gap)
    assert n[0] > 0 and m[0] == pytest.approx(100 + 50 * 0.25, abs=1e-9)
    window = (tf >= 0.3775 - 1e-12) & (tf < 0.6325 - 1e-12)
    assert n[1] == np.isfinite(f_gap[window]).sum()            # missing samples left out, never filled
    assert m[1] == pytest.approx(np.nanmean(f_gap[window]))


@pytest.mark.parametrize("how", ["all empty", "all invalid", "no overlap"])
def test_no_force_to_estimate_from_is_refused_not_invented(tmp_path, capsys, how):
    """Every footrest sample missing, or a recording that does not overlap the
    frames: the constrained estimate refuses (exit 2, one line, no output);
    the paper's method gives empty rows."""
    sim = simulate(SimOptions(kind="push", seed=6))
    write_trial(sim, tmp_path / "t")
    path = tmp_path / "t" / "footrest.csv"
    lines = path.read_text().splitlines()
    if how == "all empty":
        lines = [lines[0]] + [ln.split(",")[0] + "," for ln in lines[1:]]
    elif how == "all invalid":
        lines = [lines[0]] + [ln.split(",")[0] + ",nan" for ln in lines[1:]]
    else:   # the force recording ends before the first frame... of a later session
        lines = [lines[0]] + [f"{-10 + 0.001 * i:.3f},{ln.split(',')[1]}" for i, ln in enumerate(lines[1:])]
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "f.csv"
    assert main(["identify", str(tmp_path / "t"), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("nothing to estimate the forces from" in err[0] or "only 0 kinematic" in err[0]), err
    assert not out.exists()
    if how != "no overlap":
        ident = identify(load_trial(tmp_path / "t"), method="exact", smoother="poly4")
        assert np.isnan(ident.x).all()
