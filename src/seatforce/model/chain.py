"""Closed-chain kinematics of the seated model (seed 000, eq. (3) and Appendix 1).

All functions are vectorised over samples: angle arrays have shape (n, 3) with
columns theta1 (shank), theta2 (thigh), theta3 (torso), absolute from +x,
counter-clockwise (MODEL.md section 1).

Closure (MODEL.md): K = A + L1 u1, theta2 = atan2(-K_y, -K_x) (the thigh rests
on B), H = K + L2 u2, theta3 = atan2(C_y - H_y, C_x - H_x) (the torso rests on
C).  With the seat contact on there is one degree of freedom, q = (theta1,);
with it off there are two, q = (theta1, theta2).

Rates and accelerations of a direction angle theta = atan2(P_y, P_x) follow
from P, dP, ddP exactly: dtheta = (P x dP)/|P|^2 and
ddtheta = (P x ddP)/|P|^2 - 2 (P . dP)(P x dP)/|P|^4, which is the paper's
Appendix 1 written without its division by X_2 (singular at vertical links).
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .body import Body, Chair


def _u(theta):
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def _uperp(theta):
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _direction(P, dP, ddP):
    """Angle of vector P and its first two time derivatives."""
    r2 = _dot(P, P)
    c1 = _cross(P, dP)
    th = np.arctan2(P[..., 1], P[..., 0])
    dth = c1 / r2
    ddth = _cross(P, ddP) / r2 - 2.0 * _dot(P, dP) * c1 / r2**2
    return th, dth, ddth


def _point(base, dbase, ddbase, theta, dtheta, ddtheta, length):
    """Position, velocity, acceleration of base + length * u(theta)."""
    u, up = _u(theta), _uperp(theta)
    p = base + length * u
    v = dbase + length * dtheta[..., None] * up
    a = ddbase + length * (ddtheta[..., None] * up - (dtheta**2)[..., None] * u)
    return p, v, a


class ChainState(NamedTuple):
    """Kinematics of the whole chain at n samples.

    theta, dtheta, ddtheta : (n, 3) segment angles, rates, accelerations.
    com_pos, com_vel, com_acc : (n, 3, 2) centre-of-mass positions, velocities,
        accelerations of shank, thigh, torso (m, m/s, m/s^2).
    knee, hip : (n, 2) joint positions K and H.
    s_B, s_C : (n,) moment-arm distances: knee to B along u2, hip to C along u3.
    ds_B, ds_C : (n,) slip speeds d s_B/dt, d s_C/dt (m/s).
    gap_B, gap_C : (n,) signed distance of B (C) from the thigh (torso) line,
        positive when the edge is below the segment's line: zero in contact.
    """

    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    com_pos: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    knee: np.ndarray
    hip: np.ndarray
    s_B: np.ndarray
    s_C: np.ndarray
    ds_B: np.ndarray
    ds_C: np.ndarray
    gap_B: np.ndarray
    gap_C: np.ndarray


def chain_state(q, dq, ddq, body: Body, chair: Chair, *, seat_on: bool = True,
                close_torso: bool = True) -> ChainState:
    """Full kinematics from the independent coordinates.

    Parameters
    ----------
    q, dq, ddq : array (n, k)
        Independent angles with rates and accelerations: k = 1 (theta1) with the
        seat contact on, k = 2 (theta1, theta2) with it off.  With
        ``close_torso=False`` and k = 3, all three angles are taken as given
        (the paper's "case 1": three measured angles).
    seat_on : bool
        Whether the thigh rests on B (closes theta2 from theta1).
    """
    q, dq, ddq = (np.atleast_2d(np.asarray(a, float)) for a in (q, dq, ddq))
    n = q.shape[0]
    A = np.broadcast_to(chair.A, (n, 2))
    C = np.broadcast_to(chair.C, (n, 2))
    zero = np.zeros((n, 2))
    L, lc = body.L, body.l
    th = np.empty((n, 3)); dth = np.empty((n, 3)); ddth = np.empty((n, 3))
    th[:, 0], dth[:, 0], ddth[:, 0] = q[:, 0], dq[:, 0], ddq[:, 0]
    K, dK, ddK = _point(A, zero, zero, th[:, 0], dth[:, 0], ddth[:, 0], L[0])
    if q.shape[1] >= 2:
        th[:, 1], dth[:, 1], ddth[:, 1] = q[:, 1], dq[:, 1], ddq[:, 1]
    elif seat_on:
        th[:, 1], dth[:, 1], ddth[:, 1] = _direction(-K, -dK, -ddK)
    else:
        raise ValueError("with the seat contact off theta2 is independent: q needs 2 columns")
    H, dH, ddH = _point(K, dK, ddK, th[:, 1], dth[:, 1], ddth[:, 1], L[1])
    if q.shape[1] >= 3 and not close_torso:
        th[:, 2], dth[:, 2], ddth[:, 2] = q[:, 2], dq[:, 2], ddq[:, 2]
    else:
        th[:, 2], dth[:, 2], ddth[:, 2] = _direction(C - H, -dH, -ddH)

    G1 = _point(A, zero, zero, th[:, 0], dth[:, 0], ddth[:, 0], lc[0])
    G2 = _point(K, dK, ddK, th[:, 1], dth[:, 1], ddth[:, 1], lc[1])
    G3 = _point(H, dH, ddH, th[:, 2], dth[:, 2], ddth[:, 2], lc[2])
    u2, u3 = _u(th[:, 1]), _u(th[:, 2])
    up2, up3 = _uperp(th[:, 1]), _uperp(th[:, 2])
    s_B = _dot(-K, u2)
    s_C = _dot(C - H, u3)
    # d/dt of (B - K).u2 and (C - H).u3; the second term vanishes in contact
    ds_B = _dot(-dK, u2) + _dot(-K, up2) * dth[:, 1]
    ds_C = _dot(-dH, u3) + _dot(C - H, up3) * dth[:, 2]
    gap_B = -_dot(-K, up2)
    gap_C = -_dot(C - H, up3)
    return ChainState(th, dth, ddth,
                      np.stack([G1[0], G2[0], G3[0]], 1), np.stack([G1[1], G2[1], G3[1]], 1),
                      np.stack([G1[2], G2[2], G3[2]], 1), K, H, s_B, s_C, ds_B, ds_C,
                      gap_B, gap_C)


def dependent_angles(q, body: Body, chair: Chair, *, seat_on: bool = True):
    """All three angles and their Jacobian with respect to q.

    Returns
    -------
    theta : (n, 3)
    J : (n, 3, k) with J[:, i, j] = d theta_i / d q_j
    """
    q = np.atleast_2d(np.asarray(q, float))
    n, k = q.shape
    zeros = np.zeros_like(q)
    J = np.empty((n, 3, k))
    for j in range(k):
        e = np.zeros_like(q); e[:, j] = 1.0
        st = chain_state(q, e, zeros, body, chair, seat_on=seat_on)
        J[:, :, j] = st.dtheta
    return st.theta, J


def second_derivative_1dof(theta1, body: Body, chair: Chair):
    """d theta_i/d theta1 and d^2 theta_i/d theta1^2 of the closed chain, each (n, 3)."""
    theta1 = np.asarray(theta1, float).reshape(-1, 1)
    st = chain_state(theta1, np.ones_like(theta1), np.zeros_like(theta1), body, chair)
    return st.dtheta, st.ddtheta


THETA1_REFERENCE = np.radians(80.0)
"""A typical seated shank angle: where one measured angle has two closed
postures all along (theta2 at rest near a horizontal thigh), the path nearer
this is taken."""

BRANCH_STEP = 0.05
"""The largest sample-to-sample change of the shank angle (rad) a motion makes
in the branch choice of :func:`independent_from_angle` (3 rad/s at 60 Hz):
a jump to the mirror posture (0.2..0.5 rad near a horizontal thigh) costs as
much as ((jump - 0.05) / 0.05)^2 sigmas squared of misfit."""


def independent_from_angle(theta_meas, index: int, body: Body, chair: Chair, *,
                           grid: int = 1441, iters: int = 40, tol: float = np.inf,
                           sd: float = np.radians(1.0)):
    """theta1 of the closed chain (seat contact on) from one measured angle.

    Parameters
    ----------
    theta_meas : (n,) measured theta_{index+1} (rad), a time series.
    index : 0, 1 or 2.
    tol : a measured angle up to this far beyond what any closed posture
        reaches (noise past an extremum of theta_j(theta1)) gets the nearest
        posture; further away it gets NaN.  The default takes the nearest
        posture always: the caller reports how far it was.
    sd : noise of the measured angle (rad), the scale of the misfit of a
        posture that does not reach the measured angle in the branch choice.

    Returns
    -------
    theta1 : (n,), NaN where no closed configuration has (nearly) that angle.

    All preimages are bracketed on a grid of shank angles where the chain
    closes physically (B between knee and hip, C on the torso), with the
    extrema of theta_j(theta1) and the ends of the physical postures as
    candidates for a measured angle beyond them.  The branch is the path through
    the candidates of least cost (Viterbi): the misfit ((theta_j - measured) /
    sd)^2 of each sample plus, for a change of theta1 beyond BRANCH_STEP per
    sample, ((change - BRANCH_STEP) / BRANCH_STEP)^2, so a posture stuck at the end of the physical postures while the
    measured angle moves away, or a jump to the mirror image at rest, loses to
    the continuous path that fits; ties go to the path nearest THETA1_REFERENCE.
    Each root is polished by Newton's method.
    """
    theta_meas = np.asarray(theta_meas, float)
    if index == 0:
        return theta_meas.copy()
    out = _least_cost_path(*_branch_candidates(theta_meas, index, body, chair, grid=grid, tol=tol, sd=sd))
    good = np.isfinite(out)
    if good.any():
        out[good] = _polish(out[good], theta_meas[good], index, body, chair, iters=iters, tol=tol)
    return out


def _branch_candidates(theta_meas, index: int, body: Body, chair: Chair, *, grid: int, tol: float, sd: float):
    """Per sample, the shank angles whose theta_j is the measured one (bracketed on a grid of the
    physical postures) and the extrema and physical ends as candidates beyond them, with their misfits."""
    g = np.linspace(0.05, np.pi - 0.05, grid)
    st = chain_state(g[:, None], np.ones((grid, 1)), np.zeros((grid, 1)), body, chair)
    ok = valid_closure(st, body)
    gt = np.where(ok, st.theta[:, index], np.nan)
    pair = ok[:-1] & ok[1:]
    # local extrema of theta_j(theta1) on the valid grid: candidates when the
    # measured angle lies (by noise) just beyond what the chain reaches
    interior = np.flatnonzero(ok[1:-1] & ok[:-2] & ok[2:]) + 1
    ext = interior[(gt[interior] - gt[interior - 1]) * (gt[interior + 1] - gt[interior]) <= 0]
    ends = np.flatnonzero(ok)[[0, -1]] if ok.any() else np.array([], int)
    special = np.concatenate([ext, ends])
    cands, costs = [], []
    for tm in theta_meas:
        if not np.isfinite(tm):
            cands.append(np.zeros(0)); costs.append(np.zeros(0))
            continue
        f = gt - tm
        cross = np.flatnonzero(pair & (np.sign(f[:-1]) != np.sign(f[1:])))
        f0, f1 = f[cross], f[cross + 1]
        roots = g[cross] + (g[cross + 1] - g[cross]) * f0 / (f0 - f1)
        near = special[np.abs(f[special]) < tol] if np.isfinite(tol) else special
        cands.append(np.concatenate([roots, g[near]]))
        costs.append(np.concatenate([np.zeros(roots.size), (f[near] / sd) ** 2]))
    return cands, costs


def _polish(x, tm, index: int, body: Body, chair: Chair, *, iters: int, tol: float):
    """Each root polished by Gauss-Newton inside the physical interval it was found in
    (B on the thigh, C on the torso); NaN where it ends farther than tol from the measured angle."""
    iv = physical_intervals(body, chair)
    which = np.argmax((iv[:, :1] <= x[None, :] + 1e-9) & (x[None, :] - 1e-9 <= iv[:, 1:]), axis=0)
    lo, hi = iv[which, 0] + 1e-6, iv[which, 1] - 1e-6
    x = np.clip(x, lo, hi)
    for _ in range(iters):
        th, J = dependent_angles(x[:, None], body, chair)
        r = th[:, index] - tm
        Jj = J[:, index, 0]
        # Gauss-Newton on r^2: at an extremum (J -> 0) it stops at the nearest posture
        step = r * Jj / (Jj**2 + 1e-12)
        x = np.clip(x - np.clip(step, -0.05, 0.05), lo, hi)
        if np.all(np.abs(step) < 1e-14):
            break
    th, _ = dependent_angles(x[:, None], body, chair)
    x[~(np.abs(th[:, index] - tm) <= tol)] = np.nan
    return x


def _least_cost_path(cands, costs) -> np.ndarray:
    """The candidate of each sample on the path of least total cost (Viterbi):
    node costs plus ((|theta_i - theta_k| - s) / s)^2 for a change beyond
    s = BRANCH_STEP (i - k) between consecutive samples i > k that have
    candidates (a motion's own changes are free, jumps are not);
    the first sample's candidates also pay a hair for their distance from
    THETA1_REFERENCE (ties).  NaN for samples without candidates."""
    n = len(cands)
    out = np.full(n, np.nan)
    idx = [i for i in range(n) if cands[i].size]
    if not idx:
        return out
    back = []
    first = idx[0]
    acc = costs[first] + 1e-6 * (cands[first] - THETA1_REFERENCE) ** 2
    prev_i = first
    for i in idx[1:]:
        gap = BRANCH_STEP * (i - prev_i)
        step = (np.maximum(np.abs(cands[i][:, None] - cands[prev_i][None, :]) - gap, 0.0) / gap) ** 2
        tot = acc[None, :] + step
        b = np.argmin(tot, axis=1)
        acc = tot[np.arange(b.size), b] + costs[i]
        back.append(b)
        prev_i = i
    k = int(np.argmin(acc))
    for pos in range(len(idx) - 1, -1, -1):
        out[idx[pos]] = cands[idx[pos]][k]
        if pos:
            k = int(back[pos - 1][k])
    return out


def physical_intervals(body: Body, chair: Chair, *, grid: int = 1441) -> np.ndarray:
    """Intervals of theta1 where the chain closes physically (cached per body and chair):
    see :func:`_physical_intervals`."""
    try:
        return _physical_intervals_cached(body, chair, grid).copy()
    except TypeError:          # an unhashable body or chair
        return _physical_intervals(body, chair, grid)


@lru_cache(maxsize=64)
def _physical_intervals_cached(body, chair, grid):
    return _physical_intervals(body, chair, grid)


def _physical_intervals(body: Body, chair: Chair, grid: int) -> np.ndarray:
    """Intervals of theta1 (rad) where the chain closes physically with the seat
    contact on (:func:`valid_closure`: B on the thigh, C on the torso), (k, 2),
    found on a grid of shank angles in (0, pi) and refined by bisection."""
    g = np.linspace(0.05, np.pi - 0.05, grid)
    ok = _valid_at(g, body, chair)
    if not ok.any():
        return np.zeros((0, 2))
    edges = np.flatnonzero(np.diff(ok.astype(int)))
    starts = [0] if ok[0] else []
    ends = []
    for e in edges:
        (starts if not ok[e] else ends).append(e + 1 if not ok[e] else e)
    if ok[-1]:
        ends.append(grid - 1)

    def refine(a, b):      # a valid, b invalid: the boundary between them
        for _ in range(30):
            mid = 0.5 * (a + b)
            a, b = (mid, b) if _valid_at(np.array([mid]), body, chair)[0] else (a, mid)
        return a
    out = []
    for a, b in zip(starts, ends):
        lo = g[a] if a == 0 else refine(g[a], g[a - 1])
        hi = g[b] if b == grid - 1 else refine(g[b], g[b + 1])
        out.append((lo, hi))
    return np.array(out)


def _valid_at(theta1, body, chair):
    th = np.asarray(theta1, float)[:, None]
    st = chain_state(th, np.zeros_like(th), np.zeros_like(th), body, chair)
    return valid_closure(st, body)


def physical_range(body: Body, chair: Chair, near: float) -> tuple[float, float] | None:
    """The interval of physical postures (theta1, rad) nearest ``near``, shrunk
    by a hair (1e-4 rad) so that its ends are strictly physical; None when the
    chain closes nowhere."""
    iv = physical_intervals(body, chair)
    if iv.size == 0:
        return None
    dist = np.where((iv[:, 0] <= near) & (near <= iv[:, 1]), 0.0,
                    np.minimum(np.abs(iv[:, 0] - near), np.abs(iv[:, 1] - near)))
    lo, hi = iv[int(np.argmin(dist))]
    eps = min(1e-4, 0.25 * (hi - lo))
    return float(lo + eps), float(hi - eps)


HEAD_TOP_FACTOR = 1.6
"""The top of the head is about 1.6 torso (hip-shoulder) lengths from the hip
(de Leva 1996: MSHO-MIDH 515 mm, C7 88 mm above, head 243 mm): the seat-back
edge must touch the torso between the hip and there."""


def valid_closure(state: ChainState, body: Body, *, seat_on: bool = True) -> np.ndarray:
    """Whether each sample is a physically closed chain: B between knee and hip
    (0 < s_B < L2, when the seat contact is on) and C on the torso between the
    hip and the top of the head (0 < s_C <= HEAD_TOP_FACTOR L3)."""
    ok = (state.s_C > 0) & (state.s_C <= HEAD_TOP_FACTOR * body.L[2])
    if seat_on:
        ok &= (state.s_B > 0) & (state.s_B < body.L[1])
    return ok & np.all(np.isfinite(state.theta), axis=1)


def closure_gaps(theta, body: Body, chair: Chair):
    """Distances of B and C from the thigh and torso lines for given angles.

    Used with three measured angles (which need not close exactly) and to detect
    the thigh lifting off the seat edge.  Returns gap_B, gap_C, s_B, s_C, each (n,).
    """
    theta = np.atleast_2d(theta)
    st = chain_state(theta, np.zeros_like(theta), np.zeros_like(theta), body, chair,
                     close_torso=False)
    return st.gap_B, st.gap_C, st.s_B, st.s_C
