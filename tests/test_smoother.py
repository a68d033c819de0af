"""The Kalman smoother against independent references: filterpy's RTS
smoother, the dense batch least-squares solution of the same linear model,
analytic motions with known derivatives; and its behaviour on gaps, glitches,
one angle, markers and unknown noise."""
import math

import numpy as np
import pytest

from seatforce.kinematics.batch import batch_smooth
from seatforce.kinematics.kalman import smooth_chain
from seatforce.kinematics.measurement import AngleMeasurement, MarkerMeasurement
from seatforce.kinematics.rts import rts_smooth
from seatforce.kinematics.statespace import block_model, process_noise, transition
from seatforce.model import chain_state
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR, SimOptions, simulate


def _linear_problem(seed=0, n=120, p=3, gaps=True):
    rng = np.random.default_rng(seed)
    dt = 1 / 60
    t = np.arange(n) * dt
    F, Q = block_model(np.diff(t), p, [30.0])
    H = np.zeros((n, 1, p)); H[:, 0, 0] = 1.0
    y = (0.3 * np.sin(2 * t) + rng.normal(0, 0.01, n))[:, None]
    if gaps:
        y[40:52] = np.nan
    R = np.full((n, 1), 1e-4)
    m0 = np.array([0.0, 0.5, 0.0][:p]); P0 = np.diag([1.0, 4.0, 25.0][:p])
    return t, F, Q, H, R, y, m0, P0


def test_discretisation_is_the_integrated_wiener_process():
    # Q = int_0^dt e^{A s} L L^T e^{A^T s} ds, computed numerically
    dt, p = 0.03, 3
    A = np.diag(np.ones(p - 1), 1)
    s = np.linspace(0, dt, 20001)
    from scipy.linalg import expm
    vals = np.stack([expm(A * si)[:, -1] for si in s])
    Qn = np.trapezoid(vals[:, :, None] * vals[:, None, :], s, axis=0)
    np.testing.assert_allclose(process_noise(dt, p), Qn, rtol=1e-6, atol=1e-14)
    np.testing.assert_allclose(transition(dt, p), expm(A * dt))


def test_rts_equals_filterpy():
    filterpy = pytest.importorskip("filterpy.kalman")
    t, F, Q, H, R, y, m0, P0 = _linear_problem()
    ours = rts_smooth(F, Q, H, R, y, m0, P0)
    kf = filterpy.KalmanFilter(dim_x=3, dim_z=1)
    kf.x = m0.copy(); kf.P = P0.copy(); kf.F = F[0]; kf.Q = Q[0]; kf.H = H[0]; kf.R = np.array([[1e-4]])
    # filterpy predicts before each update; our x_0 prior applies at sample 0, so give it
    # the prior one step back
    kf.x = np.linalg.solve(F[0], m0); kf.P = np.linalg.solve(F[0], np.linalg.solve(F[0], (P0 - Q[0])).T).T
    zs = [None if np.isnan(v[0]) else v for v in y]
    mu, cov, _, _ = kf.batch_filter(zs)
    np.testing.assert_allclose(ours.filt_mean, mu, atol=1e-8)
    xs, Ps, _, _ = kf.rts_smoother(mu, cov)
    np.testing.assert_allclose(ours.mean, xs, atol=1e-8)
    np.testing.assert_allclose(ours.cov, Ps, atol=1e-10)


def test_rts_and_banded_equal_the_dense_batch_least_squares():
    t, F, Q, H, R, y, m0, P0 = _linear_problem(seed=1)
    n, s = len(t), 3
    # dense normal equations written out directly
    Lam = np.zeros((n * s, n * s)); eta = np.zeros(n * s)
    Lam[:s, :s] += np.linalg.inv(P0); eta[:s] += np.linalg.inv(P0) @ m0
    for k in range(n - 1):
        Qi = np.linalg.inv(Q[k])
        E = np.zeros((s, n * s)); E[:, (k + 1) * s:(k + 2) * s] = np.eye(s); E[:, k * s:(k + 1) * s] = -F[k]
        Lam += E.T @ Qi @ E
    for k in range(n):
        if np.isfinite(y[k, 0]):
            h = np.zeros(n * s); h[k * s] = 1.0
            Lam += np.outer(h, h) / R[k, 0]; eta += h * y[k, 0] / R[k, 0]
    x_dense = np.linalg.solve(Lam, eta).reshape(n, s)
    cov_dense = np.linalg.inv(Lam)
    ours = rts_smooth(F, Q, H, R, y, m0, P0)
    np.testing.assert_allclose(ours.mean, x_dense, atol=1e-7)
    for k in (0, 45, n - 1):
        np.testing.assert_allclose(ours.cov[k], cov_dense[k * s:(k + 1) * s, k * s:(k + 1) * s], rtol=1e-5, atol=1e-12)
    W = np.where(np.isfinite(y), 1 / R, 0.0)
    band = batch_smooth(F, Q, H, W, y, m0, P0)
    np.testing.assert_allclose(band.mean, x_dense, atol=1e-7)
    assert band.loglik == pytest.approx(ours.loglik, abs=1e-6)


def test_gap_is_bridged_with_growing_uncertainty():
    t, F, Q, H, R, y, m0, P0 = _linear_problem(seed=2)
    ours = rts_smooth(F, Q, H, R, y, m0, P0)
    var = ours.cov[:, 0, 0]
    assert var[46] > 3 * var[30]          # middle of the gap 40..51
    assert var[46] > var[41] and var[46] > var[50]


def _sim_angles(seed=0, **kw):
    sim = simulate(SimOptions(kind=kw.pop("kind", "thrust"), seed=seed, **kw))
    truth = np.stack([sim.truth[f"ddtheta{k}"] for k in (1, 2, 3)], 1)
    return sim, truth


def _acc_rmse(est, sim, seat_on=True):
    st = chain_state(est.q, est.dq, est.ddq, BODY, CHAIR, seat_on=seat_on)
    tr = np.stack([sim.truth[f"ddtheta{k}"] for k in (1, 2, 3)], 1)
    return float(np.sqrt(np.mean((st.ddtheta - tr) ** 2)))


def test_analytic_motion_rates_and_accelerations():
    t = np.arange(300) / 100.0
    q = 1.3 - 0.15 * np.sin(1.5 * t); dq = -0.225 * np.cos(1.5 * t); ddq = 0.3375 * np.sin(1.5 * t)
    st = chain_state(q[:, None], dq[:, None], ddq[:, None], BODY, CHAIR)
    rng = np.random.default_rng(0)
    y = st.theta + rng.normal(0, 1e-4, st.theta.shape)
    est = smooth_chain(t, y, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2)), meas_sd=1e-4)
    s = slice(10, -10)
    np.testing.assert_allclose(est.q[s, 0], q[s], atol=2e-4)
    np.testing.assert_allclose(est.dq[s, 0], dq[s], atol=3e-3)
    np.testing.assert_allclose(est.ddq[s, 0], ddq[s], atol=3e-2)


def test_fusing_three_angles_beats_one():
    sim, _ = _sim_angles(seed=3)
    three = smooth_chain(sim.t_frames, sim.angles, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2)), meas_sd=math.radians(0.5))
    one = smooth_chain(sim.t_frames, sim.angles[:, [1]], AngleMeasurement(BODY, CHAIR, columns=(1,)), meas_sd=math.radians(0.5))
    assert _acc_rmse(three, sim) < 0.8 * _acc_rmse(one, sim)


def test_glitches_are_rejected_and_do_not_smear_the_accelerations():
    clean, _ = _sim_angles(seed=4)
    dirty, _ = _sim_angles(seed=4, outliers=4)
    m = AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2))
    a = smooth_chain(clean.t_frames, clean.angles, m, meas_sd=math.radians(0.5))
    b = smooth_chain(dirty.t_frames, dirty.angles, m, meas_sd=math.radians(0.5))
    glitch = np.abs(dirty.angles - clean.angles) > 1e-9
    assert glitch.sum() >= 4
    assert b.rejected[glitch].mean() > 0.9
    assert b.rejected[~glitch].sum() <= 2
    assert _acc_rmse(b, dirty) < 1.15 * _acc_rmse(a, clean)


def test_noise_level_of_each_channel_is_estimated():
    sim, _ = _sim_angles(seed=5, angle_sd_deg=0.8)
    est = smooth_chain(sim.t_frames, sim.angles, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2)))
    assert not est.meas_sd_fixed
    assert est.meas_sd.shape == (3,)
    assert all(s.startswith("estimated") for s in est.meas_sd_source)
    np.testing.assert_allclose(np.degrees(est.meas_sd), 0.8, rtol=0.12)


def test_markers_as_measurements():
    sim = simulate(SimOptions(kind="thrust", seed=6, markers=True))
    y = np.concatenate([sim.markers[k] for k in ("knee", "hip", "shoulder")], 1)
    est = smooth_chain(sim.t_frames, y, MarkerMeasurement(BODY, CHAIR), meas_sd=0.002)
    assert _acc_rmse(est, sim) < 0.5
    np.testing.assert_allclose(est.q[:, 0], sim.truth["theta1"], atol=math.radians(0.5))


def test_seat_contact_off_has_two_degrees_of_freedom():
    sim = simulate(SimOptions(kind="liftoff", seed=7))
    est = smooth_chain(sim.t_frames, sim.angles, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2), seat_on=False),
                       meas_sd=math.radians(0.5))
    assert est.q.shape[1] == 2 and est.cov.shape[1:] == (6, 6)
    assert _acc_rmse(est, sim, seat_on=False) < 0.5


def test_bands_of_the_smoother_cover_the_truth():
    """The angle band is honest; the white-jerk model's rate and acceleration
    bands are conservative on motions smoother than a random-walk acceleration
    (they cover more than 95 %, never less)."""
    sim, _ = _sim_angles(seed=8, kind="long", duration=20.0)
    est = smooth_chain(sim.t_frames, sim.angles, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2)), meas_sd=math.radians(0.5))
    for j, name, hi in ((0, "theta1", 0.99), (1, "dtheta1", 1.0), (2, "ddtheta1", 1.0)):
        z = (np.stack([est.q, est.dq, est.ddq])[j][:, 0] - sim.truth[name]) / np.sqrt(est.cov[:, j, j])
        cover = np.mean(np.abs(z) < 1.96)
        assert 0.9 < cover <= hi, (name, cover)


def test_banded_covariances_equal_the_rts_smoother_on_the_chain():
    sim, _ = _sim_angles(seed=8)
    m = AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2))
    a = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=math.radians(0.5), covariance="banded")
    b = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=math.radians(0.5), covariance="rts")
    np.testing.assert_allclose(a.q, b.q, atol=1e-6)
    np.testing.assert_allclose(a.ddq, b.ddq, rtol=1e-4, atol=1e-3)
    for k in range(3):
        np.testing.assert_allclose(a.cov[:, k, k], b.cov[:, k, k], rtol=1e-4)


def test_given_noise_wins_per_channel_and_nan_is_estimated():
    sim, _ = _sim_angles(seed=9, angle_sd_deg=0.8)
    m = AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2))
    sd = np.array([math.radians(0.3), np.nan, np.nan])
    est = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=sd, fixed_label="trial.toml")
    assert est.meas_sd[0] == math.radians(0.3)
    assert est.meas_sd_source[0] == "trial.toml"
    assert all(s.startswith("estimated") for s in est.meas_sd_source[1:])
    np.testing.assert_allclose(np.degrees(est.meas_sd[1:]), 0.8, rtol=0.15)
    assert est.channels == ("theta1", "theta2", "theta3") and not est.meas_sd_fixed
    one = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=math.radians(0.5))
    assert one.meas_sd_fixed and one.meas_sd.shape == (3,)


def test_one_insensitive_angle_keeps_the_physical_branch_with_an_honest_band():
    from dataclasses import replace
    from seatforce.model.chain import physical_range
    body = replace(BODY, thigh=replace(BODY.thigh, length_m=0.42))
    sim = simulate(SimOptions(kind="thrust", seed=1, one_angle=True, body=body, rest_theta1_deg=88.0))
    m = AngleMeasurement(body, CHAIR, columns=(1,))
    est = smooth_chain(sim.t_frames, sim.angles[:, [1]], m, meas_sd=math.radians(0.5))
    lo, hi = physical_range(body, CHAIR, 1.4)
    assert np.all((est.q[:, 0] >= lo) & (est.q[:, 0] <= hi))
    err = est.q[:, 0] - sim.truth["theta1"]
    sd = np.sqrt(est.cov[:, 0, 0])
    assert np.mean(np.abs(err) <= 1.96 * sd) >= 0.85
    # near the extremum (thigh horizontal at rest) the band is wide; mid-extension it is narrow
    rest, moving = sim.truth["theta1"] > np.radians(87.0), sim.truth["theta1"] < np.radians(75.0)
    assert np.median(sd[rest]) > 4 * np.median(sd[moving])
