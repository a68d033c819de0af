"""The bands' systematic-parameter part (estimation/perturb.py) and the
batched chain Jacobians against the implementation they replaced: per
parameter a full chain evaluation, its QP terms and Hessian rebuilt
(tests/data/bands_reference.npz: inputs and results of that code on three
windows of a simulated thrust: F_aN alone on 8 frames, F_aN with the seat
contact lost half way, F_aN + F_aT + F_CN with the coefficients estimated).
That code had the regularised friction law without persistence: the stored
numbers are checked with that model (``options.LEGACY``); the default model
(static friction, persisting) is checked against the same rebuild-per-parameter
procedure written out here."""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from seatforce.estimation.constrained import _pin, _terms, estimate_forces
from seatforce.estimation.options import LEGACY, EstimationOptions, body_perturbations
from seatforce.estimation.qp import hessian_blocks
from seatforce.estimation.perturb import same_motion
from seatforce.kinematics import derived
from seatforce.kinematics.derived import fd_jacobian, state_jacobian, state_jacobians
from helpers.dense import block_tridiagonal
from seatforce.model.chain import chain_state
from seatforce.model.dynamics import equations_of_motion
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR

REF = Path(__file__).parent / "data" / "bands_reference.npz"


@pytest.fixture(scope="module")
def ref():
    with np.load(REF) as z:
        return dict(z)


@pytest.mark.parametrize("case", ["aN", "aN_off", "three"])
def test_bands_equal_the_previous_implementation(ref, case):
    """The stored numbers hold when the model is the one they were made with (LEGACY)."""
    n = int(ref[f"{case}_frames"])
    s = slice(0, n)
    chair = replace(CHAIR, mu_sd=float(ref["mu_sd"]))
    r = estimate_forces(ref["t"][s], ref["q"][s], ref["dq"][s], ref["ddq"][s], ref["cov"][s], ref[f"{case}_y"][s],
                        ref[f"{case}_var"][s], BODY, chair, ref[f"{case}_seat_on"][s], closed=True, opts=LEGACY)
    x_ref = ref[f"{case}_x"]
    np.testing.assert_allclose(r.x, x_ref, rtol=0, atol=1e-6 * np.abs(x_ref).max())
    names = [k[len(case) + 9:] for k in ref if k.startswith(f"{case}_contrib_")]
    assert sorted(names) == sorted(r.contributions)
    for name in names:
        sd_ref = np.sqrt(ref[f"{case}_contrib_{name}"])
        np.testing.assert_allclose(np.sqrt(r.contributions[name]), sd_ref, rtol=1e-6, atol=1e-6 * sd_ref.max(),
                                   err_msg=name)
    np.testing.assert_allclose(r.sd, ref[f"{case}_sd"], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("key", ["mass", "inertia", "com"])
def test_same_motion_equals_the_chain_of_the_scaled_body(ref, key):
    q, dq, ddq = ref["q"], ref["dq"], ref["ddq"]
    other = BODY.scaled(**{key: 1.07})
    st = chain_state(q, dq, ddq, BODY, CHAIR)
    direct = chain_state(q, dq, ddq, other, CHAIR)
    moved = same_motion(st, BODY, other)
    np.testing.assert_allclose(moved.com_acc, direct.com_acc, rtol=1e-12, atol=1e-12)
    M1, r1 = equations_of_motion(moved, other, CHAIR)
    M2, r2 = equations_of_motion(direct, other, CHAIR)
    np.testing.assert_allclose(M1, M2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("open_chain", [False, True])
def test_stacked_jacobian_equals_one_column_at_a_time(ref, open_chain, monkeypatch):
    rng = np.random.default_rng(3)
    q = ref["q"]
    if open_chain:
        q = np.column_stack([q[:, 0], chain_state(ref["q"], ref["dq"], ref["ddq"], BODY, CHAIR).theta[:, 1]])
    dq, ddq = rng.normal(size=q.shape), rng.normal(size=q.shape)
    xbar = rng.normal(size=(q.shape[0], 12)) * 100

    def eom(a, b, c):
        M, r = equations_of_motion(chain_state(a, b, c, BODY, CHAIR, seat_on=not open_chain), BODY, CHAIR)
        return np.einsum("nij,nj->ni", M, xbar) - r

    def eom_stacked(s, sample):
        M, r = equations_of_motion(s, BODY, CHAIR)
        return np.einsum("nij,nj->ni", M, xbar[sample]) - r

    J1 = fd_jacobian(eom, q, dq, ddq)
    for rows in (derived.STACKED_ROWS, 7):      # one chain evaluation, or blocks of samples
        monkeypatch.setattr(derived, "STACKED_ROWS", rows)
        J2, Jg = state_jacobians(q, dq, ddq, BODY, CHAIR, seat_on=not open_chain,
                                 fns=(eom_stacked, lambda s, _: s.gap_B[:, None]))
        assert J2.shape == (q.shape[0], 9, 3 * q.shape[1])
        np.testing.assert_array_equal(J1, J2)
        np.testing.assert_array_equal(
            Jg, state_jacobian(q, dq, ddq, BODY, CHAIR, seat_on=not open_chain, fn=lambda s: s.gap_B[:, None]))


@pytest.mark.parametrize("case", ["aN", "aN_off", "three"])
def test_default_bands_equal_a_hessian_rebuilt_per_parameter(ref, case):
    """The default model's bands, source by source, against the procedure written out:
    the Laplace part as the dense inverse of the Hessian built with the smoother's
    covariance scaled by kin_var_scale, each systematic part as the first-order change
    -H^-1 [(H_p - H) x + (g_p - g)] with the terms rebuilt at the moved parameter."""
    n = int(ref[f"{case}_frames"])
    s = slice(0, n)
    chair = replace(CHAIR, mu_sd=float(ref["mu_sd"]))
    args = (ref["t"][s], ref["q"][s], ref["dq"][s], ref["ddq"][s], ref["cov"][s], ref[f"{case}_y"][s],
            ref[f"{case}_var"][s], BODY, chair, ref[f"{case}_seat_on"][s])
    o = replace(EstimationOptions(), stick_time_s=3.0)
    r = estimate_forces(*args, closed=True, opts=o)
    t, q, dq, ddq, cov, y, yv, _, _, on = args
    fr = r.friction
    used = replace(chair, mu_B=fr.mu_B, mu_C=fr.mu_C)
    first = estimate_forces(*args, closed=True, opts=o, bands=False)      # the same minimiser, no bands
    np.testing.assert_allclose(first.x, r.x, atol=1e-9)
    from seatforce.estimation.constrained import SpanProblem
    sp = SpanProblem.build(t, q, dq, ddq, cov, y, yv, BODY, chair, on, closed=True, opts=o, bands=False)
    T = sp.terms_at(used.mu_B, used.mu_C, fr.stick_time_s)
    D, B, g = hessian_blocks(T)
    Hinv = np.linalg.inv(block_tridiagonal(_pin(D, on), B))
    x = r.x.ravel()
    dt = np.diff(t)

    def change(Tp):
        Dp, Bp, gp = hessian_blocks(Tp)
        dH = block_tridiagonal(Dp, Bp) - block_tridiagonal(D, B)
        rhs = (dH @ x + (gp - g).ravel()).reshape(-1, 12)
        rhs[~on, 6] = 0.0; rhs[~on, 7] = 0.0
        return (-(Hinv @ rhs.ravel())).reshape(-1, 12) ** 2

    expected = {}
    L = fr.cholesky()
    for name, (dB, dC) in (("mu_B", L[:, 0]), ("mu_C", (0.0, L[1, 1]))):
        Tp, *_ = _terms(q, dq, ddq, cov, sp.xbar, y, yv, BODY, chair, on, True, dt, o, mu_B=used.mu_B + dB,
                        mu_C=used.mu_C + dC, W=T.W, ds_var=sp.ds_var, stick_time=fr.stick_time_s)
        expected[name] = change(Tp)
    for name, key, sd in body_perturbations(o):
        other = BODY.scaled(**{key: 1 + sd})
        Tp, *_ = _terms(q, dq, ddq, cov, sp.xbar, y, yv, other, used, on, True, dt, o, W=T.W, ds_var=sp.ds_var,
                        stick_time=fr.stick_time_s)
        expected[name] = change(Tp)
    Tb, *_ = _terms(q, dq, ddq, o.kin_var_scale * cov, sp.xbar, y, yv, BODY, used, on, True, dt, o,
                    stick_time=fr.stick_time_s, J_eom=sp.J_eom)
    Db, Bb, _ = hessian_blocks(Tb)
    expected["kinematics, force plate and friction indeterminacy"] = np.diagonal(
        np.linalg.inv(block_tridiagonal(_pin(Db, on), Bb))).reshape(-1, 12)
    assert sorted(expected) == sorted(r.contributions)
    for name, v in expected.items():
        got = np.sqrt(r.contributions[name])
        np.testing.assert_allclose(got, np.sqrt(np.clip(v, 0, None)), rtol=1e-5, atol=1e-6 * got.max(), err_msg=name)
