"""Smoothed angles -> kinematics of the whole chain (seed 000, cases 1 and 2).

Case 1: every angle measured and used as smoothed (the chain need not close
exactly; moment arms are then projections).  Case 2: one measured angle, the
others from the closed chain (eq. (3)); rates and accelerations by implicit
differentiation of the chain.
"""
from __future__ import annotations

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import (ChainState, chain_state, independent_from_angle, physical_intervals,
                           second_derivative_1dof)

CASE2_PREFERENCE = (1, 0, 2)
"""Which measured angle drives the chain when not all are used: theta2 first,
as in the paper's Fig. 9, then theta1, then theta3."""


J_MIN_CASE2 = 0.05
"""Smallest |d theta_j / d theta1| the paper's case 2 divides by (rad/rad)."""


def chain_from_one_angle(j: int, th, dth, ddth, body: Body, chair: Chair) -> ChainState:
    """Closed chain (seat contact on) from theta_j and its two derivatives, each (n,)."""
    th1 = independent_from_angle(th, j, body, chair)
    if j == 0:
        # the nearest physical posture (B on the thigh, C on the torso)
        iv = physical_intervals(body, chair)
        if iv.size:
            lo, hi = iv[:, 0][:, None], iv[:, 1][:, None]
            cand = np.clip(th1[None, :], lo, hi)
            th1 = np.where(np.isfinite(th1), cand[np.argmin(np.abs(cand - th1[None, :]), 0), np.arange(th1.size)], th1)
        d1, dd1 = dth, ddth
    else:
        J, Hs = second_derivative_1dof(th1, body, chair)
        # near an extremum of theta_j(theta1) the measured angle says little about theta1:
        # its rates are not divided by a vanishing slope (at most J_MIN_CASE2 times the measured one's)
        Jj = np.where(J[:, j] >= 0, 1.0, -1.0) * np.maximum(np.abs(J[:, j]), J_MIN_CASE2)
        d1 = dth / Jj
        dd1 = (ddth - Hs[:, j] * d1**2) / Jj
    return chain_state(th1[:, None], d1[:, None], dd1[:, None], body, chair)


def chain_from_angles(th, dth, ddth, available, body: Body, chair: Chair, *,
                      seat_on: bool, use_all: bool = True) -> ChainState:
    """Kinematics of the chain from smoothed angles.

    Parameters
    ----------
    th, dth, ddth : (n, 3) smoothed angles, rates, accelerations; columns that
        are not ``available`` are ignored.
    available : three booleans, which angles were measured.
    seat_on : the thigh rests on B (one degree of freedom) or not (two).
    use_all : with every angle measured, use them all (case 1); otherwise one
        angle drives the closed chain (case 2).
    """
    avail = tuple(bool(a) for a in available)
    if seat_on:
        if use_all and all(avail):
            return chain_state(th, dth, ddth, body, chair, close_torso=False)
        j = next(k for k in CASE2_PREFERENCE if avail[k])
        return chain_from_one_angle(j, th[:, j], dth[:, j], ddth[:, j], body, chair)
    if not (avail[0] and avail[1]):
        raise ValueError("with the seat contact off theta1 and theta2 must both be measured")
    if use_all and avail[2]:
        return chain_state(th, dth, ddth, body, chair, seat_on=False, close_torso=False)
    return chain_state(th[:, :2], dth[:, :2], ddth[:, :2], body, chair, seat_on=False)
