"""Kinematics of the whole chain from the smoothed independent coordinates,
with their covariances carried through the chain by linearisation."""
from __future__ import annotations

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import ChainState, chain_state


def _stencil(q, dq, ddq, eps):
    """The central-difference points: (3d, 2, n, 3d), [j, 0] the state with
    component j moved by +eps, [j, 1] by -eps."""
    base = np.concatenate([q, dq, ddq], 1)
    step = eps * np.eye(base.shape[1])[:, None, None, :] * np.array([1.0, -1.0])[None, :, None, None]
    return base[None, None] + step


def _central(F, eps):
    """(3d, 2, n, k) function values at the stencil -> Jacobian (n, k, 3d)."""
    return np.moveaxis((F[:, 0] - F[:, 1]) / (2 * eps), 0, -1)


def fd_jacobian(f, q, dq, ddq, *, eps: float = 1e-6):
    """Central-difference Jacobian of f(q, dq, ddq) -> (n, k) with respect to
    the state (q, dq, ddq) (each (n, d)) of every sample: (n, k, 3d)."""
    d = q.shape[1]
    Z = _stencil(q, dq, ddq, eps)
    F = np.stack([np.stack([f(z[:, :d], z[:, d:2 * d], z[:, 2 * d:]) for z in zj]) for zj in Z])
    return _central(F, eps)


def state_jacobians(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fns, eps: float = 1e-6):
    """Jacobians of several fn(ChainState) -> (m, k) with respect to the
    smoothed state (q, dq, ddq) of the chain, each (n, k, 3d).

    The chain is evaluated once, at every perturbed state stacked
    (6 d n rows, perturbation by perturbation, each block the n samples in
    order), and each fn once on that stacked state: fn must act sample by
    sample (row i of its result from row i of the state; a per-sample
    argument of n rows is repeated with ``np.tile(a, (m // n, 1))``)."""
    n, d = q.shape
    Z = _stencil(q, dq, ddq, eps).reshape(-1, 3 * d)
    st = chain_state(Z[:, :d], Z[:, d:2 * d], Z[:, 2 * d:], body, chair, seat_on=seat_on)
    return [_central(np.asarray(fn(st)).reshape(3 * d, 2, n, -1), eps) for fn in fns]


def state_jacobian(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fn, eps: float = 1e-6):
    """Jacobian of fn(ChainState) -> (n, k) with respect to the smoothed state
    (q, dq, ddq) of the chain: (n, k, 3d) (fn acting sample by sample, see
    :func:`state_jacobians`)."""
    return state_jacobians(q, dq, ddq, body, chair, seat_on=seat_on, fns=(fn,), eps=eps)[0]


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
