"""The paper's case 2: one measured angle drives the closed chain.  theta2 of a
near-horizontal thigh (1.4 deg at rest with the default chair) is flat in theta1
near the posture, and with a 0.42 m thigh the chain closes physically on both
sides of that extremum: the smoother must stay on the physical branch."""
from dataclasses import replace

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401
from seatforce import load_trial

from seatforce.model.chain import chain_state, physical_intervals, valid_closure
from seatforce import identify
from seatforce.sim import DEFAULT_BODY, SimOptions, simulate, write_trial

BODY = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=0.42))


def _nrmse_cov(ident, sim):
    import sys
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import coverage, nrmse
    e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
    c = coverage(ident.lo, ident.hi, sim.truth, sim.truth["time"], ident.time)[0] if ident.lo is not None else None
    return e, c


@pytest.mark.parametrize("kind, one", [("thrust", True), ("rocking", True), ("thrust", "theta1")])
def test_one_angle_trials_identify(tmp_path, kind, one):
    sim = simulate(SimOptions(kind=kind, seed=1, one_angle=one, body=BODY))
    assert np.degrees(sim.truth["theta2"][0]) == pytest.approx(1.41, abs=0.01)
    write_trial(sim, tmp_path)
    trial = load_trial(tmp_path)
    ident = identify(trial)
    e, c = _nrmse_cov(ident, sim)
    assert e <= 0.12 and c >= 0.85, (e, c)
    st = ident.state
    assert np.all((st.s_B > 0) & (st.s_B < BODY.L[1]))
    paper = identify(trial, method="exact", smoother="poly4")
    assert np.all(paper.state.s_B < BODY.L[1])
    if one is True:
        assert any("beyond every physical posture" in w for w in paper.report.warnings)


def test_physical_intervals_bound_the_valid_closures():
    from seatforce.sim import DEFAULT_CHAIR
    iv = physical_intervals(BODY, DEFAULT_CHAIR)
    assert iv.shape[0] >= 1
    g = np.linspace(0.06, np.pi - 0.06, 3001)
    st = chain_state(g[:, None], np.zeros((g.size, 1)), np.zeros((g.size, 1)), BODY, DEFAULT_CHAIR)
    ok = valid_closure(st, BODY)
    inside = np.any((g[:, None] > iv[:, 0] + 1e-6) & (g[:, None] < iv[:, 1] - 1e-6), axis=1)
    assert np.all(ok[inside])


HELD_OUT = [
    # thigh (m), seat height L_alpha (m), rest theta1 (deg), noise (deg), kind, amplitude (deg), seed:
    # trials of benchmarks/case2.py that failed before the branch of the one measured angle was
    # chosen over the whole series (stuck at the end of the physical postures: nRMSE ~0.5)
    (0.401, 0.45, 75.647, 0.77, "thrust", 11.4, 1011),
    (0.42, 0.45, 75.204, 0.97, "thrust", 11.7, 1020),
    # rest at the thigh's most level posture (nRMSE 0.65, then a numerically indefinite refusal)
    (0.433, 0.47, 91.65, 0.52, "push", 11.8, 1017),
    # the mirror image of the rest posture is physical (0.45 m thigh): both ends at rest, noisy
    (0.45, 0.46, 79.346, 0.99, "thrust", 18.9, 1073),
]


@pytest.mark.parametrize("thigh, L_alpha, rest, sd, kind, amp, seed", HELD_OUT)
def test_theta2_only_trials_keep_the_branch_of_the_motion(tmp_path, thigh, L_alpha, rest, sd, kind, amp, seed):
    from seatforce.sim import DEFAULT_CHAIR
    body = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=thigh))
    chair = replace(DEFAULT_CHAIR, L_alpha=L_alpha)
    sim = simulate(SimOptions(kind=kind, seed=seed, one_angle=True, body=body, chair=chair,
                              rest_theta1_deg=rest, angle_sd_deg=sd, amplitude_deg=amp))
    write_trial(sim, tmp_path)
    trial = load_trial(tmp_path)
    ident = identify(trial)
    idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
    err = np.degrees(np.abs(ident.state.theta[:, 0] - sim.truth["theta1"][idx]))
    assert err.max() < 6.0, err.max()         # never on the mirrored branch (10..30 deg away)
    e, c = _nrmse_cov(ident, sim)
    assert e <= 0.12 and c >= 0.85, (e, c)
    paper = identify(trial, method="exact", smoother="poly4")      # never refused
    assert np.all((paper.state.s_B > 0) & (paper.state.s_B < body.L[1]))


def test_branch_of_one_angle_follows_the_motion_not_the_physical_end():
    """theta1 from a noisy theta2 series that starts at rest near a horizontal thigh:
    sample-by-sample continuity went to the mirror side at rest and then stayed at
    the end of the physical postures (98 deg) through the whole extension."""
    from seatforce.model.chain import independent_from_angle
    from seatforce.sim import DEFAULT_CHAIR
    body = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=0.401))
    chair = replace(DEFAULT_CHAIR, L_alpha=0.45)
    sim = simulate(SimOptions(kind="thrust", seed=1011, one_angle=True, body=body, chair=chair,
                              rest_theta1_deg=75.647, angle_sd_deg=0.77, amplitude_deg=11.4))
    th1 = independent_from_angle(sim.angles[:, 1], 1, body, chair, sd=np.radians(0.77))
    hi = physical_intervals(body, chair)[0, 1]
    moving = sim.truth["theta2"] > np.radians(5.0)
    assert moving.sum() > 20
    assert np.all(np.abs(th1[moving] - sim.truth["theta1"][moving]) < np.radians(5.0))
    assert np.all(th1 < hi - np.radians(1.0))


def test_exempt_kinematic_covariance_is_not_calibrated():
    """The band with the whole smoother covariance exempt equals the band without
    the calibration (kin_var_scale = 1); with nothing exempt, the calibrated one."""
    from seatforce.estimation.constrained import EstimationOptions, estimate_forces
    from seatforce.sim import DEFAULT_CHAIR
    sim = simulate(SimOptions(kind="thrust", seed=3, duration=1.2))
    tr = sim.truth
    t = tr["time"]
    q, dq, ddq = (tr[k][:, None] for k in ("theta1", "dtheta1", "ddtheta1"))
    P = np.broadcast_to(np.diag([1e-4, 1e-2, 1.0]), (t.size, 3, 3)).copy()
    y, y_var = tr["F_aN"], np.full(t.size, 25.0)
    on = np.ones(t.size, bool)
    args = (t, q, dq, ddq, P, y, y_var, DEFAULT_BODY, DEFAULT_CHAIR, on)
    plain = estimate_forces(*args, closed=True, opts=EstimationOptions(kin_var_scale=1.0))
    exempt = estimate_forces(*args, closed=True, P_exempt=P)
    scaled = estimate_forces(*args, closed=True)
    none = estimate_forces(*args, closed=True, P_exempt=np.zeros_like(P))
    np.testing.assert_allclose(exempt.sd, plain.sd, rtol=1e-6)
    np.testing.assert_allclose(none.sd, scaled.sd, rtol=1e-6)
    assert np.mean(scaled.sd < plain.sd - 1e-9) > 0.5       # the calibration does shrink
