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


STACKED_ROWS = 60_000
"""At most this many perturbed states per chain evaluation in
:func:`state_jacobians` (memory: the equations of motion of 60 000 states
take about 50 MB); longer trials are taken in blocks of samples."""


def state_jacobians(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fns, eps: float = 1e-6):
    """Jacobians of several fn(ChainState, sample) -> (m, k) with respect to
    the smoothed state (q, dq, ddq) of the chain, each (n, k, 3d).

    The chain is evaluated once for every perturbed state stacked (for a
    block of samples, perturbation by perturbation; at most STACKED_ROWS
    rows), and each fn once on that stacked state: fn must act sample by
    sample, row i of its result from row i of the state, ``sample`` (m,) the
    index of the sample each row belongs to (to pick per-sample arguments)."""
    n, d = q.shape
    p = 6 * d
    block = max(1, STACKED_ROWS // p)
    out = [[] for _ in fns]
    for s0 in range(0, n, block):
        rows = np.arange(s0, min(n, s0 + block))
        Z = _stencil(q[rows], dq[rows], ddq[rows], eps).reshape(-1, 3 * d)
        st = chain_state(Z[:, :d], Z[:, d:2 * d], Z[:, 2 * d:], body, chair, seat_on=seat_on)
        sample = np.tile(rows, p)
        for o, fn in zip(out, fns):
            o.append(_central(np.asarray(fn(st, sample)).reshape(3 * d, 2, rows.size, -1), eps))
    return [np.concatenate(o) for o in out]


def state_jacobian(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool, fn, eps: float = 1e-6):
    """Jacobian of fn(ChainState) -> (n, k) with respect to the smoothed state
    (q, dq, ddq) of the chain: (n, k, 3d) (fn acting sample by sample, see
    :func:`state_jacobians`)."""
    return state_jacobians(q, dq, ddq, body, chair, seat_on=seat_on, fns=(lambda st, _: fn(st),), eps=eps)[0]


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
