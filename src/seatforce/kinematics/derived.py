"""Kinematics of the whole chain from the smoothed independent coordinates,
with their covariances carried through the chain by linearisation."""
from __future__ import annotations

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import ChainState, chain_state


def fd_jacobian(f, q, dq, ddq, *, eps: float = 1e-6):
    """Central-difference Jacobian of f(q, dq, ddq) -> (n, k) with respect to
    the state (q, dq, ddq) (each (n, d)) of every sample: (n, k, 3d)."""
    d = q.shape[1]
    base = np.concatenate([q, dq, ddq], 1)
    cols = []
    for j in range(3 * d):
        zp = base.copy(); zm = base.copy()
        zp[:, j] += eps; zm[:, j] -= eps
        fp = f(zp[:, :d], zp[:, d:2 * d], zp[:, 2 * d:])
        fm = f(zm[:, :d], zm[:, d:2 * d], zm[:, 2 * d:])
        cols.append((fp - fm) / (2 * eps))
    return np.stack(cols, axis=-1)


def state_jacobian(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fn, eps: float = 1e-6):
    """Jacobian of fn(ChainState) -> (n, k) with respect to the smoothed state
    (q, dq, ddq) of the chain: (n, k, 3d)."""
    return fd_jacobian(lambda a, b, c: fn(chain_state(a, b, c, body, chair, seat_on=seat_on)), q, dq, ddq, eps=eps)


def angles_vector(st: ChainState) -> np.ndarray:
    return np.concatenate([st.theta, st.dtheta, st.ddtheta], 1)


def chain_with_covariance(est, rows, body: Body, chair: Chair, *, seat_on: bool):
    """ChainState at the output rows and the covariance of
    (theta1..3, dtheta1..3, ddtheta1..3), (n, 9, 9)."""
    q, dq, ddq = est.q[rows], est.dq[rows], est.ddq[rows]
    st = chain_state(q, dq, ddq, body, chair, seat_on=seat_on)
    G = state_jacobian(q, dq, ddq, body, chair, seat_on=seat_on, fn=angles_vector)
    P = est.cov[rows]
    return st, G @ P @ np.transpose(G, (0, 2, 1))
