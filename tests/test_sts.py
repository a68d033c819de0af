"""Sit-to-stand: the corrected equations against an independent Newton-Euler
derivation and the kinetic energy, forward simulation round trips, torques
with bands on the public sample, Q-learning against the exact optimum of its
own discrete problem, the optimal-control reference, the support term, and
the planar machinery on the ISB running data."""
import json

import numpy as np
import pytest

from seatforce.cli.main import main
from seatforce.control.qlearning import QLearningOptions, dynamic_programming, learn
from seatforce.control.run import measured_motion
from seatforce.readers.sts import load_sts_trial

from seatforce.model.body import Segment
from seatforce.model.planar import leg_moments, newton_euler_chain
from seatforce.model.sts import (StsBody, inverse_dynamics, mass_matrix, min_torque_support, simulate,
                                 support_jacobian)

from conftest import SHARED, read_truth, sample

BODY = StsBody(Segment(6.2, 0.43, 0.24, 0.09), Segment(17.5, 0.40, 0.22, 0.27), Segment(38.9, 0.50, 0.29, 1.70))


def _u(a):
    return np.stack([np.cos(a), np.sin(a)], -1)


def _up(a):
    return np.stack([-np.sin(a), np.cos(a)], -1)


def test_equations_equal_newton_euler():
    rng = np.random.default_rng(0)
    n = 20
    phi = rng.uniform(0.3, 2.8, (n, 3)); dphi = rng.normal(size=(n, 3)); ddphi = rng.normal(size=(n, 3))
    T = inverse_dynamics(phi, dphi, ddphi, BODY)
    l, d = BODY.l, BODY.d
    K = l[0] * _u(phi[:, 0]); H = K + l[1] * _u(phi[:, 1])

    def acc(base, i, r):
        return base + r * (ddphi[:, i, None] * _up(phi[:, i]) - dphi[:, i, None] ** 2 * _u(phi[:, i]))
    aK = acc(np.zeros((n, 2)), 0, l[0]); aH = acc(aK, 1, l[1])
    G = [d[0] * _u(phi[:, 0]), K + d[1] * _u(phi[:, 1]), H + d[2] * _u(phi[:, 2])]
    aG = [acc(np.zeros((n, 2)), 0, d[0]), acc(aK, 1, d[1]), acc(aH, 2, d[2])]
    _, M = newton_euler_chain([H, K, np.zeros((n, 2))], G[::-1], list(BODY.m[::-1]), list(BODY.J[::-1]),
                              list(ddphi.T[::-1]), aG[::-1])
    np.testing.assert_allclose(T, np.stack([M[2], M[1], M[0]], 1), atol=1e-9)


def test_mass_matrix_is_the_kinetic_energy_hessian_with_the_corrected_a4():
    phi = np.array([1.2, 2.1, 1.4])

    def ke(w):
        l, d, m, J = BODY.l, BODY.d, BODY.m, BODY.J
        v1 = d[0] * w[0] * _up(phi[0])
        vK = l[0] * w[0] * _up(phi[0])
        v2 = vK + d[1] * w[1] * _up(phi[1])
        v3 = vK + l[1] * w[1] * _up(phi[1]) + d[2] * w[2] * _up(phi[2])
        return 0.5 * (m[0] * v1 @ v1 + m[1] * v2 @ v2 + m[2] * v3 @ v3 + J @ (w**2))
    h = 1e-4
    Hn = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            e = np.zeros(3); f = np.zeros(3); e[i] = h; f[j] = h
            Hn[i, j] = (ke(e + f) - ke(e - f) - ke(-e + f) + ke(-e - f)) / (4 * h * h)
    np.testing.assert_allclose(mass_matrix(phi, BODY)[0], Hn, rtol=1e-6)
    a, _ = BODY.coefficients()
    m1, m2, m3 = BODY.m
    assert a[3] == pytest.approx((m2 * BODY.d[1] + m3 * BODY.l[1]) * BODY.l[0])
    assert a[3] != pytest.approx((m2 + m3) * BODY.l[0] * BODY.l[1])     # the paper's printed a4 is wrong


def test_forward_simulation_conserves_energy_and_inverts():
    from seatforce.model.sts import forward_dynamics
    from seatforce.model.dynamics import G as g
    t = np.linspace(0, 1.0, 401)
    phi, dphi = simulate(np.array([1.3, 2.6, 1.5]), np.array([0.5, -0.3, 0.2]), lambda *a: np.zeros(3), t, BODY)
    # no torques: kinetic plus potential energy stays what it was (an independent check of eqs. (5)-(8))
    M = mass_matrix(phi, BODY)
    ke = 0.5 * np.einsum("ni,nij,nj->n", dphi, M, dphi)
    _, b = BODY.coefficients()
    pe = (b * np.sin(phi)).sum(1)
    E = ke + pe
    assert np.ptp(E) < 1e-6 * (np.abs(E).max() + 1) and np.ptp(ke) > 1.0
    # forward then inverse dynamics give back the torques
    rng = np.random.default_rng(4)
    T = rng.normal(0, 50, (20, 3))
    dd = forward_dynamics(phi[:20], dphi[:20], T, BODY)
    np.testing.assert_allclose(inverse_dynamics(phi[:20], dphi[:20], dd, BODY), T, atol=1e-9)
    del g


def test_support_jacobian_and_minimum_torque_pull():
    sup = (0.6, 1.0)
    rng = np.random.default_rng(2)
    phi = rng.uniform(0.8, 2.5, (6, 3))
    l = BODY.l
    r_of = lambda p: np.hypot((l * np.cos(p)).sum(1) - sup[0], (l * np.sin(p)).sum(1) - sup[1])  # noqa: E731
    h = 1e-6
    num = np.stack([(r_of(phi + h * np.eye(3)[i]) - r_of(phi - h * np.eye(3)[i])) / (2 * h) for i in range(3)], 1)
    np.testing.assert_allclose(support_jacobian(phi, BODY, sup), num, atol=1e-7)
    z = np.zeros_like(phi)
    f, T = min_torque_support(phi, z, z, BODY, sup, (1, 1, 1))
    T0 = inverse_dynamics(phi, z, z, BODY)
    assert np.all(f >= 0)
    assert np.all(np.sum(T**2, 1) <= np.sum(T0**2, 1) + 1e-9)


@pytest.fixture(scope="module")
def sts(sts_trial_dir):
    return load_sts_trial(sts_trial_dir)


@pytest.fixture(scope="module")
def motion(sts):
    """The measured motion of the sample, smoothed once for the module."""
    return measured_motion(sts)


@pytest.fixture(scope="module")
def learned(sts, motion):
    """One full Q-learning run (seed 3) with its discrete problem."""
    _, _, phi0, target, t_f = motion
    return learn(phi0, target, t_f, sts.body, sts.r, opts=QLearningOptions(seed=3))


def _torque_errors(d):
    tq, meas, _, _, _ = measured_motion(load_sts_trial(d))
    tr = read_truth(d / "truth.csv")
    T = np.stack([tr[f"T{k}"] for k in (1, 2, 3)], 1)
    return np.mean(np.sqrt(np.mean((tq.T - T) ** 2, 0)) / np.ptp(T, 0)), (T >= tq.lo) & (T <= tq.hi)


def test_torques_with_bands_on_the_sample():
    """On the public sample (an independent implementation)."""
    nrmse, inside = _torque_errors(sample("sample_sts"))
    assert nrmse < 0.05
    assert 0.9 <= inside.mean() <= 0.99


def test_torques_with_bands_on_simulated_trials(tmp_path):
    """On four of the project's simulated sit-to-stands (30 fps, 0.5 deg): each within 5 % of the torques'
    range, the bands' coverage pooled over them nominal (one trial alone ranges 0.88 to 0.97)."""
    from seatforce.sim.lab import StsLabOptions
    from seatforce.sim.sts import write_sts_trial
    inside = []
    for seed in range(4):
        write_sts_trial(tmp_path / str(seed), StsLabOptions(fps=30.0, seed=seed))
        nrmse, ok = _torque_errors(tmp_path / str(seed))
        assert nrmse < 0.05
        inside.append(ok)
    assert 0.9 <= np.mean(inside) <= 0.99


def test_qlearning_is_seeded(sts, motion):
    """The same seed gives the same learning (a short run shows it as well as a full one)."""
    _, _, phi0, target, t_f = motion
    opts = QLearningOptions(seed=3, episodes=2000)
    _, rep1, (Q1, *_) = learn(phi0, target, t_f, sts.body, sts.r, opts=opts)
    _, rep2, (Q2, *_) = learn(phi0, target, t_f, sts.body, sts.r, opts=opts)
    assert rep1["greedy_postures_rad"] == rep2["greedy_postures_rad"]
    np.testing.assert_array_equal(Q1, Q2)
    _, rep3, (Q3, *_) = learn(phi0, target, t_f, sts.body, sts.r, opts=QLearningOptions(seed=4, episodes=2000))
    assert not np.array_equal(Q1, Q3)


def test_qlearning_reaches_the_optimum_of_its_discrete_problem(motion, learned):
    _, meas, phi0, target, t_f = motion
    m1, rep1, (Q, cost, nxt, final, grid, K) = learned
    V = dynamic_programming(cost, nxt, final, int(grid.flat(grid.target)), int(3 * K))
    best = V[int(grid.flat(grid.start))]
    assert best <= rep1["greedy_cost_discrete"] <= 1.05 * best
    assert rep1["reached_goal"]
    assert np.all(np.abs(np.degrees(m1.final - target)) < 5)


def test_optimal_and_learned_against_the_measured_motion(sts, motion, tmp_path, monkeypatch):
    import seatforce.control.run as run
    monkeypatch.setattr(run, "measured_motion", lambda trial: motion)    # the commands' own smoothing, once
    assert main(["sts", "optimal", str(sts.directory), "-o", str(tmp_path / "opt" / "result.json")]) == 0
    assert main(["sts", "learn", str(sts.directory), "-o", str(tmp_path / "ql" / "result.json")]) == 0
    opt = json.loads((tmp_path / "opt" / "result.json").read_text())
    ql = json.loads((tmp_path / "ql" / "result.json").read_text())
    for res in (opt, ql):
        assert {"trajectory", "cost_J", "mean_abs_torque_Nm", "final_angles_rad", "target_angles_rad",
                "measured"} <= set(res)
    assert opt["cost_J"] <= opt["measured"]["cost_J"]
    assert max(abs(v) for v in opt["final_error_deg"]) < 3
    assert max(abs(v) for v in ql["final_error_deg"]) < 5
    assert ql["cost_J"] <= 3 * opt["cost_J"]
    # re-scored independently: the trajectory's own torques give its J
    traj = np.genfromtxt(tmp_path / "opt" / opt["trajectory"], delimiter=",", names=True)
    T = np.stack([traj[f"T{k}"] for k in (1, 2, 3)], 1)
    phi = np.stack([traj[f"phi{k}"] for k in (1, 2, 3)], 1)
    J = 0.5 * np.sum((phi[-1] - np.array(opt["target_angles_rad"])) ** 2) + 0.5 * np.trapezoid(
        np.sum(np.array(sts.r) * T**2, 1), traj["time"])
    assert J == pytest.approx(opt["cost_J"], rel=1e-6)


def test_sts_commands_refuse_malformed_trials(tmp_path, capsys):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "trial.toml").write_text('format = "seatforce-sts/1"\n[segments]\nshank = { mass_kg = 6.2, length_m = 0.43, '
                                  'com_m = 0.24, inertia_kgm2 = 0.09 }\n[sts]\nr = [1e-5, 1e-5, 1e-5]\n')
    (d / "angles.csv").write_text("time,phi1,phi2,phi3\n0,1,2,1\n")
    assert main(["sts", "torques", str(d), "-o", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "thigh" in err[0]


def test_planar_core_on_the_isb_running_data():
    """Downsampled to 200 Hz with 1 mm marker noise, smoothed by the Kalman
    smoother and solved by the planar Newton-Euler chain: moments against the
    data set's truth.  Their sign is the counter-clockwise moment of the
    proximal segment on the distal one (x forward, y up): mapped 1:1."""
    from seatforce.readers.isb import COM_FROM_PROXIMAL, INERTIA, MASS, load_isb_running

    from seatforce.kinematics.kalman import smooth_chain
    from seatforce.kinematics.measurement import DirectMeasurement
    d = SHARED / "data" / "isb-running"
    if not d.is_dir():
        pytest.skip("ISB data not found")
    D = load_isb_running(d)
    idx = np.arange(0, D.t.size, 50)
    t = D.t[idx]
    names = ("hip", "knee", "ankle", "toe")
    Y = np.concatenate([D.markers[m][idx] for m in names], 1) + np.random.default_rng(0).normal(0, 0.001, (idx.size, 8))
    est = smooth_chain(t, Y, DirectMeasurement(tuple(f"{m}_{a}" for m in names for a in "xy"), angles=False),
                       meas_sd=0.001)
    sel = lambda a: {m: a[:, 2 * i:2 * i + 2] for i, m in enumerate(names)}  # noqa: E731
    M = leg_moments(sel(est.q), sel(est.dq), sel(est.ddq), D.grf[idx], np.stack([D.cop_x[idx], 0 * t], 1),
                    masses=MASS, inertias=INERTIA, com_fraction=COM_FROM_PROXIMAL)
    st = t >= 0.3
    rmse = np.sqrt(np.mean((M[st] - D.moments[idx][st]) ** 2, 0))
    assert rmse[1] < 10 and rmse[2] < 7      # knee, ankle (N m); ranges 126 and 165 N m
    assert rmse[0] < 35                      # hip: the impact's accelerations reach it worst
