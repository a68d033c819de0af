"""Kinematics of the whole chain from the smoothed independent coordinates,
with their covariances carried through the chain by linearisation."""
from __future__ import annotations

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import ChainState, chain_state


def state_jacobian(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fn, eps: float = 1e-6):
    """Central-difference Jacobian of fn(ChainState) -> (n, k) with respect to
    the smoothed state (q, dq, ddq) of every sample: (n, k, 3d)."""
    d = q.shape[1]
    base = np.concatenate([q, dq, ddq], 1)
    cols = []
    for j in range(3 * d):
        out = []
        for sgn in (1.0, -1.0):
            z = base.copy()
            z[:, j] += sgn * eps
            st = chain_state(z[:, :d], z[:, d:2 * d], z[:, 2 * d:], body, chair, seat_on=seat_on)
            out.append(fn(st))
        cols.append((out[0] - out[1]) / (2 * eps))
    return np.stack(cols, axis=-1)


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
