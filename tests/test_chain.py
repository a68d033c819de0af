"""Closed-chain kinematics: closure, analytic derivatives against finite
differences of the positions, and the inverse from one measured angle."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st_

from seatforce.kinematics.assemble import chain_from_one_angle
from seatforce.model import chain_state, independent_from_angle
from seatforce.model.chain import dependent_angles
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR


def test_closure_puts_B_on_the_thigh_and_C_on_the_torso():
    th1 = np.linspace(1.0, 1.5, 11)[:, None]
    st = chain_state(th1, np.zeros_like(th1), np.zeros_like(th1), BODY, CHAIR)
    np.testing.assert_allclose(st.gap_B, 0, atol=1e-12)
    np.testing.assert_allclose(st.gap_C, 0, atol=1e-12)
    np.testing.assert_allclose(st.s_B, np.linalg.norm(st.knee, axis=1))
    np.testing.assert_allclose(st.s_C, np.linalg.norm(CHAIR.C - st.hip, axis=1))


@pytest.mark.parametrize("seat_on", [True, False])
def test_rates_and_accelerations_match_finite_differences(seat_on):
    t = np.linspace(0, 2, 4001)
    h = t[1] - t[0]
    q1 = 1.3 - 0.2 * np.sin(1.3 * t); d1 = -0.26 * np.cos(1.3 * t); dd1 = 0.338 * np.sin(1.3 * t)
    if seat_on:
        q, dq, ddq = q1[:, None], d1[:, None], dd1[:, None]
    else:
        q2 = 0.2 + 0.1 * np.cos(2 * t)
        q = np.stack([q1, q2], 1); dq = np.stack([d1, -0.2 * np.sin(2 * t)], 1)
        ddq = np.stack([dd1, -0.4 * np.cos(2 * t)], 1)
    st = chain_state(q, dq, ddq, BODY, CHAIR, seat_on=seat_on)
    fd_v = np.gradient(st.theta, h, axis=0)
    fd_a = np.gradient(st.dtheta, h, axis=0)
    s = slice(5, -5)
    np.testing.assert_allclose(st.dtheta[s], fd_v[s], atol=1e-6)
    np.testing.assert_allclose(st.ddtheta[s], fd_a[s], atol=1e-5)
    np.testing.assert_allclose(st.com_vel[s], np.gradient(st.com_pos, h, axis=0)[s], atol=1e-6)
    np.testing.assert_allclose(st.com_acc[s], np.gradient(st.com_vel, h, axis=0)[s], atol=1e-5)
    np.testing.assert_allclose(st.ds_C[s], np.gradient(st.s_C, h)[s], atol=1e-6)
    if seat_on:
        np.testing.assert_allclose(st.ds_B[s], np.gradient(st.s_B, h)[s], atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st_.floats(1.0, 1.5))
def test_inverse_from_theta2_round_trips(th1):
    th, _ = dependent_angles(np.array([[th1]]), BODY, CHAIR)
    back = independent_from_angle(th[:, 1], 1, BODY, CHAIR)
    assert back[0] == pytest.approx(th1, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st_.floats(1.0, 1.5))
def test_inverse_from_theta3_gives_a_closed_posture_with_that_angle(th1):
    # theta3(theta1) has an extremum: two postures can share a torso angle
    th, _ = dependent_angles(np.array([[th1]]), BODY, CHAIR)
    back = independent_from_angle(th[:, 2], 2, BODY, CHAIR)
    th_b, _ = dependent_angles(back[:, None], BODY, CHAIR)
    assert th_b[0, 2] == pytest.approx(th[0, 2], abs=1e-9)


def test_case2_derivatives_from_theta2_equal_those_from_theta1():
    t = np.linspace(0, 1, 50)
    q = 1.35 - 0.15 * t**2; dq = -0.3 * t; ddq = -0.3 * np.ones_like(t)
    st = chain_state(q[:, None], dq[:, None], ddq[:, None], BODY, CHAIR)
    for j in (1, 2):   # theta3 stays on one side of its extremum over this motion
        back = chain_from_one_angle(j, st.theta[:, j], st.dtheta[:, j], st.ddtheta[:, j], BODY, CHAIR)
        np.testing.assert_allclose(back.theta, st.theta, atol=1e-9)
        np.testing.assert_allclose(back.dtheta, st.dtheta, atol=1e-8)
        np.testing.assert_allclose(back.ddtheta, st.ddtheta, atol=1e-7)


def test_impossible_angle_gives_nan():
    assert np.isnan(independent_from_angle(np.array([2.5]), 1, BODY, CHAIR, tol=np.radians(2))[0])
