"""Sit-to-stand from a lab recording: markers and plates (C3D), [subject] only."""
import numpy as np
import pytest

from seatforce.cli.main import main
from seatforce.readers.sts import load_sts_trial

from seatforce.model.anthropometry import body_from_subject, feet_mass
from seatforce.model.body import Segment
from seatforce.model.planar import newton_euler_chain
from seatforce.model.sts import StsBody, ground_reaction, inverse_dynamics, segment_points
from seatforce.sim.lab import StsLabOptions, write_sts_lab_trial

from conftest import read_truth

# 130 frames (the smoother's tuning costs about 0.1 s of CPU per frame), optical markers' 1 mm noise
OPTS = StsLabOptions(fps=50.0, seat_off_s=0.6, rise_s=1.5, stand_s=0.5, marker_sd_m=0.001)


@pytest.fixture(scope="module")
def lab_trials(tmp_path_factory):
    d = tmp_path_factory.mktemp("stslab")
    write_sts_lab_trial(d / "plates", OPTS, truth_file=d / "truth.csv")
    write_sts_lab_trial(d / "noseat", OPTS, seat_plate=False)
    assert not list((d / "plates").glob("*.csv"))
    return d


@pytest.fixture(scope="module")
def torques_run(lab_trials, tmp_path_factory):
    """``sts torques`` on the C3D trial with plates, run once: (csv columns, stderr)."""
    import contextlib
    import io
    out = tmp_path_factory.mktemp("stsout") / "t.csv"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["sts", "torques", str(lab_trials / "plates"), "-o", str(out)]) == 0
    return read_truth(out), err.getvalue()


def test_ground_reaction_against_newton_euler():
    body = StsBody(Segment(6.2, 0.43, 0.24, 0.09), Segment(17.5, 0.4, 0.22, 0.27), Segment(38.9, 0.5, 0.29, 1.7))
    rng = np.random.default_rng(1)
    phi, dphi, ddphi = rng.uniform(1, 2, (20, 3)), rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    T = inverse_dynamics(phi, dphi, ddphi, body)
    grf, cop = ground_reaction(phi, dphi, ddphi, body, T[:, 0], feet_mass=1.9, floor_y=-0.08)
    j, com, acc = segment_points(phi, dphi, ddphi, body)
    r = slice(None, None, -1)    # Newton-Euler from the HAT down
    F, M = newton_euler_chain(list(j[:, 2::-1].transpose(1, 0, 2)), list(com[:, r].transpose(1, 0, 2)),
                              list(body.m[r]), list(body.J[r]), list(ddphi[:, r].T), list(acc[:, r].transpose(1, 0, 2)))
    np.testing.assert_allclose(np.stack(M[::-1], 1), T, atol=1e-9)        # the equations (5)-(7) agree
    np.testing.assert_allclose(grf, F[2] + [0.0, 1.9 * 9.81], atol=1e-9)  # feet at rest carry the ankle's force
    # the feet balance: the ground's moment about the ankle is the ankle torque
    np.testing.assert_allclose(cop * grf[:, 1] + 0.08 * grf[:, 0], T[:, 0], atol=1e-9)


def test_subject_only_gives_de_leva_segments(lab_trials):
    tr = load_sts_trial(lab_trials / "plates")
    b = body_from_subject(OPTS.mass_kg, OPTS.height_m, OPTS.sex)
    assert (tr.body.shank, tr.body.thigh, tr.body.hat) == (b.shank, b.thigh, b.torso)
    assert tr.feet_mass == pytest.approx(feet_mass(OPTS.mass_kg, OPTS.sex))
    assert tr.body_from == "subject"
    assert tr.lab.floor_y == pytest.approx(-OPTS.frame.origin_m[2], abs=1e-3)   # median ankle marker
    truth = read_truth(lab_trials / "truth.csv")
    for k in (1, 2, 3):   # angles from the markers (2 mm noise)
        err = tr.angles.columns[f"phi{k}"] - truth[f"phi{k}"]
        assert np.sqrt(np.mean(err ** 2)) < np.radians(1.0)


def test_sts_torques_on_a_c3d_trial(lab_trials, torques_run):
    f, err = torques_run
    assert "seat-off at" in err and "from the seat plate" in err
    assert "feet plate, implied - measured" in err
    so = float(err.split("seat-off at ")[1].split(" s")[0])
    assert abs(so - OPTS.seat_off_s) < 0.1
    truth = read_truth(lab_trials / "truth.csv")
    ph = f["standing"] == 1
    assert np.isfinite(f["T1"]).all() and np.isnan(f["GRF_y"][~ph]).all() and np.isfinite(f["GRF_y"][ph]).all()
    for k in (1, 2, 3):
        e = f[f"T{k}"][ph] - truth[f"T{k}"][ph]
        assert np.sqrt(np.mean(e ** 2)) < 0.05 * np.ptp(truth[f"T{k}"][ph])
    # implied against the truth and against the plate (5 N, 2 mm noise per sample)
    assert np.sqrt(np.mean((f["GRF_y"][ph] - truth["GRF_y"][ph]) ** 2)) < 10.0
    assert np.sqrt(np.mean((f["GRF_y"][ph] - f["GRF_y_measured"][ph]) ** 2)) < 10.0
    assert np.sqrt(np.mean((f["COP_x"][ph] - f["COP_x_measured"][ph]) ** 2)) < 0.015
    # while seated the model's ground reaction is not the plate's: the seat carries the rest
    assert np.nanmean(f["GRF_y_measured"][~ph]) < 0.8 * np.nanmean(f["GRF_y_measured"][ph])
    for c in ("phi1", "dphi2", "ddphi3", "GRF_x", "COP_x_measured", "T1_lo", "T3_hi"):
        assert c in f


def test_seat_off_from_kinematics_without_a_seat_plate_and_whole_trial(lab_trials, tmp_path, capsys):
    out = tmp_path / "t.csv"
    assert main(["sts", "torques", str(lab_trials / "noseat"), "-o", str(out), "--whole-trial"]) == 0
    err = capsys.readouterr().err
    assert "from the kinematics" in err and "over the whole trial" in err
    so = float(err.split("seat-off at ")[1].split(" s")[0])
    assert OPTS.seat_off_s - 0.05 < so < OPTS.seat_off_s + 0.2
    f = read_truth(out)
    assert np.isfinite(f["T1"]).all() and (f["standing"] == 1).all()


@pytest.mark.parametrize("old,new,msg", [
    ('ankle = "RANK", ', "", "missing key ankle in [lab] markers"),
    ('"Fz2"', '"Fq2"', "channel 'Fq2': not in the file"),
    ('sex = "male"', 'sex = "m"', "[subject] sex: must be"),
    ('cop = ["Cx1", "Cy1", "Cz1"]', 'cop = ["Fx1", "Cy1", "Cz1"]', "channel 'Fx1': unit 'N' is not a length"),
])
def test_sts_lab_errors(lab_trials, tmp_path, capsys, old, new, msg):
    import shutil
    d = tmp_path / "t"
    shutil.copytree(lab_trials / "plates", d)
    p = d / "trial.toml"
    s = p.read_text()
    assert old in s
    p.write_text(s.replace(old, new))
    assert main(["sts", "torques", str(d), "-o", str(tmp_path / "o.csv")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0], lines
    assert not (tmp_path / "o.csv").exists()


def test_plates_as_c3d_force_platforms_read_the_same(lab_trials, tmp_path):
    """The same trial with its plates written as real systems write FORCE_PLATFORM
    type-2 plates (the force on the body and its moment about the transducer,
    plate axes with z down) gives the plates of the channel version: sign,
    CoP right, and the seat empty (unloaded) where it carries less than 20 N."""
    from seatforce.readers.platforms import UNLOADED_N

    write_sts_lab_trial(tmp_path / "fp", OPTS, platforms=True)
    assert "feet = { plate = 1 }" in (tmp_path / "fp" / "trial.toml").read_text()
    a, b = load_sts_trial(lab_trials / "plates"), load_sts_trial(tmp_path / "fp")
    np.testing.assert_allclose(b.lab.feet.force, a.lab.feet.force, atol=1e-3)
    np.testing.assert_allclose(b.lab.feet.cop, a.lab.feet.cop, atol=1e-5)
    assert (b.lab.feet.force[:, 1] > 0).all()                   # the floor pushes the body up
    empty = b.lab.seat.unloaded
    np.testing.assert_array_equal(empty, a.lab.seat.force[:, 1] < UNLOADED_N)
    assert np.isnan(b.lab.seat.force[empty]).all() and 0 < empty.sum() < empty.size
    np.testing.assert_allclose(b.lab.seat.force[~empty], a.lab.seat.force[~empty], atol=1e-3)
    np.testing.assert_allclose(b.angles.columns["phi2"], a.angles.columns["phi2"])
