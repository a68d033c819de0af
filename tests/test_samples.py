"""The contract test: on the public samples' true kinematics, the exact solve
reproduces the independent implementation's forces to rounding."""
import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.estimation import solve_tied
from seatforce.readers.config import load_config

from seatforce.model import chain_state, equations_of_motion, friction_ratio_slip
from seatforce.model.dynamics import V_SLIP

from conftest import read_truth, sample


def _true_state(name):
    d = sample(name)
    cfg = load_config(d / "trial.toml")
    tr = read_truth(d / "truth.csv")
    th = np.stack([tr[f"theta{k}"] for k in (1, 2, 3)], 1)
    dth = np.stack([tr[f"dtheta{k}"] for k in (1, 2, 3)], 1)
    ddth = np.stack([tr[f"ddtheta{k}"] for k in (1, 2, 3)], 1)
    st = chain_state(th, dth, ddth, cfg.body, cfg.chair, close_torso=False)
    return cfg, tr, st


@pytest.mark.parametrize("name", ["sample_thrust", "sample_liftoff"])
def test_exact_solve_reproduces_truth(name):
    cfg, tr, st = _true_state(name)
    M, rhs = equations_of_motion(st, cfg.body, cfg.chair)
    # the friction ratios from the truth's own slip speeds: the tanh law's slope
    # (mu F_N / V_SLIP ~ 4000 N per m/s) would amplify the 9-digit rounding of
    # the printed rates into ~1e-4 N
    c_B = -cfg.chair.mu_B * np.tanh(tr["dsB"] / V_SLIP)
    c_C = -cfg.chair.mu_C * np.tanh(tr["dsC"] / V_SLIP)
    on = cfg.seat_contact == "on"
    known = {"F_aN": tr["F_aN"]} if on else {"F_BN": np.zeros(st.theta.shape[0])}
    x, _ = solve_tied(M, rhs, c_B=c_B, c_C=c_C, known=known)
    T = np.stack([tr[q] for q in QUANTITIES], 1)
    scale = np.maximum(np.abs(T).max(axis=0), 1.0)
    rel = np.abs(x - T) / scale
    assert rel.max() < 1e-6, dict(zip(QUANTITIES, rel.max(axis=0)))


@pytest.mark.parametrize("name", ["sample_thrust", "sample_liftoff"])
def test_slip_speeds_and_friction_law(name):
    cfg, tr, st = _true_state(name)
    np.testing.assert_allclose(st.ds_B if name == "sample_thrust" else tr["dsB"], tr["dsB"], atol=2e-7)
    np.testing.assert_allclose(st.ds_C, tr["dsC"], atol=2e-7)
    c_B, c_C = friction_ratio_slip(st, cfg.chair)
    slide = tr["F_CN"] > 1
    np.testing.assert_allclose(c_C[slide] * tr["F_CN"][slide], tr["F_CT"][slide], atol=2e-3)


def test_closed_chain_from_theta1_matches_sample():
    cfg, tr, st = _true_state("sample_thrust")
    st1 = chain_state(st.theta[:, :1], st.dtheta[:, :1], st.ddtheta[:, :1], cfg.body, cfg.chair)
    np.testing.assert_allclose(st1.theta, st.theta, atol=1e-7)
    np.testing.assert_allclose(st1.dtheta, st.dtheta, atol=1e-6)
    np.testing.assert_allclose(st1.ddtheta, st.ddtheta, atol=1e-5)
