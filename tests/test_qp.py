"""The constrained estimator: Clarabel against cvxpy on the same QP with KKT
residuals checked, data updates against a fresh solver, the constraints, the
bands and the automatic seat contact."""
import math

import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.estimation.constrained import EstimationOptions, _terms
from seatforce.estimation.qp import ForceQP, hessian_blocks
from seatforce import load_trial

from seatforce.kinematics.kalman import smooth_chain
from seatforce.kinematics.measurement import AngleMeasurement
from seatforce import identify
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR, SimOptions, simulate, write_trial

IDX = {q: i for i, q in enumerate(QUANTITIES)}


def _problem(n=40, seat_off_from=None, seed=0, measured=("F_aN",)):
    sim = simulate(SimOptions(kind="thrust", seed=seed, duration=2.0))
    m = AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2))
    est = smooth_chain(sim.t_frames, sim.angles, m, meas_sd=math.radians(0.5))
    sl = slice(20, 20 + n)
    seat_on = np.ones(n, bool)
    if seat_off_from is not None:
        seat_on[seat_off_from:] = False
    t = sim.t_frames[sl]
    y = sim.truth["F_aN"][sl] + 1.0
    y_var = np.full(n, 2.0)
    if measured != ("F_aN",):   # every measured quantity a term with its own variance
        y = np.full((n, 12), np.nan); y_var = np.full((n, 12), np.inf)
        for k, q in enumerate(measured):
            y[:, IDX[q]] = sim.truth[q][sl] + 1.0 - k
            y_var[:, IDX[q]] = 2.0 + 3.0 * k
    T, *_ = _terms(est.q[sl], est.dq[sl], est.ddq[sl], est.cov[sl],
                  np.stack([sim.truth[q][sl] for q in QUANTITIES], 1), y, y_var, BODY, CHAIR,
                  seat_on, True, np.diff(t), EstimationOptions())
    return T, seat_on


def _friction_cost_plain(cp, X, T):
    """The friction terms written out from their definition: per contact the standardised
    residual z_k = (F_T - c F_N)_k / sqrt(v_k) is a first-order autoregression with lag-one
    correlations rho, started afresh after a frame without a term (v = inf)."""
    cost = 0
    for iN, iT, c, v, rho in ((6, 7, T.c_B, T.v_B, T.rho_B), (8, 9, T.c_C, T.v_C, T.rho_C)):
        z = [None if not np.isfinite(v[k]) else (X[k, iT] - c[k] * X[k, iN]) / np.sqrt(v[k]) for k in range(len(v))]
        for k, zk in enumerate(z):
            if zk is None:
                continue
            r = 0.0 if (k == 0 or z[k - 1] is None or rho is None) else rho[k - 1]
            cost += 0.5 * cp.square(zk - r * (z[k - 1] if r else 0)) / (1.0 - r**2)
    return cost


@pytest.mark.parametrize("off_from, measured", [(None, ("F_aN",)), (25, ("F_aN",)),
                                               (None, ("F_aN", "F_aT", "F_CN")), (25, ("F_aT", "F_BN", "F_CN"))])
def test_clarabel_equals_cvxpy_and_satisfies_kkt(off_from, measured):
    cp = pytest.importorskip("cvxpy")
    T, seat_on = _problem(seat_off_from=off_from, measured=measured)
    assert T.rho_C is not None and T.rho_C.max() > 0.5          # static friction persists: the coupled term
    D, B, g = hessian_blocks(T)
    qp = ForceQP(seat_on)
    muB, muC = CHAIR.mu_B + 0.2, CHAIR.mu_C + 0.2
    n = seat_on.size
    # start from the unconstrained minimiser (as the pipeline starts from the exact solve)
    from seatforce.linalg import solve as blocktri_solve
    Dp = D.copy(); Dp[~seat_on, 6, 6] += 1e12; Dp[~seat_on, 7, 7] += 1e12
    x0 = blocktri_solve(Dp, B, -g)
    sol = qp.solve(D, B, g, mu_B_max=muB, mu_C_max=muC, x0=x0)
    assert sol.ok
    # the same problem written plainly in cvxpy
    X = cp.Variable((n, 12))
    cost = 0
    for k in range(n):
        e = T.M[k] @ X[k] - T.rhs[k]
        L = np.linalg.cholesky(T.W[k])
        cost += 0.5 * cp.sum_squares(L.T @ e)
        for j in np.flatnonzero(np.isfinite(T.y[k]) & np.isfinite(T.y_var[k])):
            cost += 0.5 * (X[k, j] - T.y[k, j]) ** 2 / T.y_var[k, j]
    cost += _friction_cost_plain(cp, X, T)
    for k in range(n - 1):
        cost += 0.5 * cp.sum(cp.multiply(1.0 / T.rate_var[k], cp.square(X[k + 1] - X[k])))
    cons = [X[:, 0] >= 0, X[:, 8] >= 0, cp.abs(X[:, 9]) <= muC * X[:, 8]]
    on = np.flatnonzero(seat_on); off = np.flatnonzero(~seat_on)
    cons += [X[on, 6] >= 0, cp.abs(X[on, 7]) <= muB * X[on, 6]]
    if off.size:
        cons += [X[off, 6] == 0, X[off, 7] == 0]
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, max_iter=500)
    assert prob.status == "optimal"
    # the cost is flat along friction while sticking (sd ~ 50 N): compare costs tightly, forces to 0.5 N
    from seatforce.estimation.qp import hess_mult
    f = lambda x: 0.5 * np.sum(x * hess_mult(D, B, x)) + np.sum(g * x)  # noqa: E731
    assert f(sol.x) <= f(X.value) + 1e-5
    np.testing.assert_allclose(sol.x, X.value, atol=0.05)
    # KKT of Clarabel's own solution: stationarity, primal feasibility, complementarity
    P, q, A, b, m_eq = qp.matrices(D, B, g, mu_B_max=muB, mu_C_max=muC)
    Pf = P + P.T - np.diag(P.diagonal())
    s = qp._solver.solve()
    # the solver's variable is the step from x0: its data are q + P x0 and b - A x0
    x = np.asarray(s.x) + x0.ravel()
    z = np.asarray(s.z)
    grad = Pf @ x + q + A.T @ z
    assert np.abs(grad).max() < 1e-5 * max(1.0, np.abs(q).max())
    r = A @ x - b
    if m_eq:
        assert np.abs(r[:m_eq]).max() < 1e-6
    assert r[m_eq:].max() < 1e-6
    assert (z[m_eq:] >= -1e-9).all()
    assert np.abs(z[m_eq:] * r[m_eq:]).max() < 1e-4


def test_updated_solver_equals_a_fresh_one():
    T1, seat_on = _problem(seed=1)
    T2, _ = _problem(seed=2)
    qp = ForceQP(seat_on)
    kw = dict(mu_B_max=0.5, mu_C_max=0.5)
    from seatforce.linalg import solve as blocktri_solve
    D2, B2, g2 = hessian_blocks(T2)
    x0 = blocktri_solve(D2, B2, -g2)
    qp.solve(*hessian_blocks(T1), **kw, x0=x0)
    updated = qp.solve(*hessian_blocks(T2), **kw, x0=x0)
    fresh = ForceQP(seat_on).solve(*hessian_blocks(T2), **kw, x0=x0)
    assert qp.solves == 2 and updated.ok and fresh.ok
    # an update keeps the first data's equilibration, so iterates differ within tolerance
    np.testing.assert_allclose(updated.x, fresh.x, atol=1e-2)
    assert updated.report.objective == pytest.approx(fresh.report.objective, rel=1e-8, abs=1e-6)


@pytest.fixture(scope="module")
def near_liftoff(tmp_path_factory):
    # a low seat force: F_BN close to zero at full extension
    sim = simulate(SimOptions(kind="rocking", seed=21))
    d = tmp_path_factory.mktemp("near") / "t"
    write_trial(sim, d)
    return sim, load_trial(d)


def test_normal_forces_never_negative_and_friction_in_its_bound(near_liftoff):
    sim, trial = near_liftoff
    ident = identify(trial)
    x = ident.x
    for q in ("F_aN", "F_BN", "F_CN"):
        assert x[:, IDX[q]].min() >= -1e-6
    mu_max = CHAIR.mu_B + 2 * CHAIR.mu_sd
    assert np.all(np.abs(x[:, IDX["F_BT"]]) <= mu_max * x[:, IDX["F_BN"]] + 1e-4)
    assert np.all(np.abs(x[:, IDX["F_CT"]]) <= mu_max * x[:, IDX["F_CN"]] + 1e-4)
    assert np.all(ident.lo[:, IDX["F_BN"]] >= 0)


def test_bands_cover_the_truth_and_widen_while_sticking(near_liftoff):
    sim, trial = near_liftoff
    ident = identify(trial)
    idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
    inside = []
    for k, q in enumerate(QUANTITIES):
        if np.ptp(sim.truth[q]) > 1:
            tr = sim.truth[q][idx]
            inside.append((tr >= ident.lo[:, k] - 1e-9) & (tr <= ident.hi[:, k] + 1e-9))
    cover = np.mean(inside)
    assert 0.9 < cover < 0.999, cover
    slip = ident.estimate.contacts.slip_C
    width = (ident.hi - ident.lo)[:, IDX["F_CT"]] / np.maximum(ident.x[:, IDX["F_CN"]], 1.0)
    assert np.median(width[slip == "stick"]) > 1.3 * np.median(width[slip != "stick"])


@pytest.mark.parametrize("slip_model, bound", [("regularised", 0.04), ("static", 0.07)])
def test_qp_recovers_the_truth_from_clean_data(tmp_path, slip_model, bound):
    """With the simulator's own friction law (regularised) clean data give the truth within 4 % of
    each range; the default law (static friction: a contact at rest sticks, one that moves slides
    on the cone's edge) differs from the simulator's at slip speeds below ~2 cm/s, where the
    simulator's friction is -mu tanh(ds / 0.02) F_N: within 7 %."""
    sim = simulate(SimOptions(kind="thrust", seed=5, angle_sd_deg=0.05, force_sd_N=0.5))
    write_trial(sim, tmp_path / "t")
    opts = EstimationOptions(slip_model=slip_model, **({"v_slip": 0.02} if slip_model == "regularised" else {}))
    ident = identify(load_trial(tmp_path / "t"), options=opts)
    idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
    for k, q in enumerate(QUANTITIES):
        rng = np.ptp(sim.truth[q])
        if rng > 1:
            e = np.sqrt(np.mean((ident.x[:, k] - sim.truth[q][idx]) ** 2)) / rng
            assert e < bound, (q, e)


def test_seat_contact_auto_finds_the_lift_off(tmp_path):
    sim = simulate(SimOptions(kind="liftoff", seed=9, seat_mode="auto"))
    write_trial(sim, tmp_path / "t")
    ident = identify(load_trial(tmp_path / "t"))
    assert not ident.seat_on.any()
    assert np.all(ident.x[:, IDX["F_BN"]] == 0)
    sim = simulate(SimOptions(kind="thrust", seed=9, seat_mode="auto"))
    write_trial(sim, tmp_path / "u")
    ident = identify(load_trial(tmp_path / "u"))
    assert ident.seat_on.mean() > 0.95
