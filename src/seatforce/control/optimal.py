"""The minimum-J sit-to-stand by trajectory optimisation: the reference that
says how far Q-learning is from the optimum.

Direct collocation in inverse-dynamics form: the angles are a clamped cubic
spline through free values at ``nodes`` (20) collocation times (the first fixed at
the initial posture; zero rates at both ends: the person starts and ends at
rest); the system is fully actuated, so the dynamics hold exactly at every
collocation point when the torques are those of the corrected equations
(5)-(7) for the spline's angles, rates and accelerations.  J is integrated
on a fine grid; L-BFGS-B minimises it from two starts (a minimum-jerk
motion to the target, and the measured motion when given) and keeps the best.
The spline's basis is computed once and the finite-difference gradient's
points (scipy's own) are evaluated together in one vectorised call.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from ..model.sts import StsBody, cost_J, inverse_dynamics, mean_abs_torque, min_torque_support


@dataclass(frozen=True)
class Motion:
    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    T: np.ndarray
    f: np.ndarray | None
    J: float
    mean_abs_T: float

    @property
    def final(self):
        return self.phi[-1]


def score(t, phi, dphi, ddphi, body: StsBody, target, r, support=None) -> Motion:
    """Torques and cost of a motion with the corrected model (the independent re-scoring)."""
    if support is None:
        T, f = inverse_dynamics(phi, dphi, ddphi, body), None
    else:
        f, T = min_torque_support(phi, dphi, ddphi, body, support, r)
    return Motion(t, phi, dphi, ddphi, T, f, cost_J(t, phi, T, target, r), mean_abs_torque(T))


def spline_motion(t_nodes, values, t_eval):
    cs = CubicSpline(t_nodes, values, bc_type=((1, np.zeros(3)), (1, np.zeros(3))))
    return cs(t_eval), cs(t_eval, 1), cs(t_eval, 2)


def _starts(tn, t_f, phi0, target, measured) -> list[np.ndarray]:
    """The optimiser's starts: a minimum-jerk motion to the target, and the measured motion when given."""
    s = tn / t_f
    smooth = 10 * s**3 - 15 * s**4 + 6 * s**5
    starts = [(phi0 + np.outer(smooth, target - phi0))[1:].ravel()]
    if measured is not None:
        tm, pm = measured
        starts.append(np.stack([np.interp(tn, tm, pm[:, i]) for i in range(3)], 1)[1:].ravel())
    return starts


def optimal_motion(phi0, target, t_f, body: StsBody, r, *, support=None, nodes: int = 20, fine: int = 161,
                   measured=None, progress=None) -> tuple[Motion, dict]:
    """Minimise J from the posture phi0 towards target over [0, t_f].

    measured : optional (t, phi) of the measured motion, a second start.
    progress : called once per optimiser iteration.
    Returns the motion on the fine grid and a report.

    J is multimodal in the motion: more collocation nodes and more starts can
    find lower minima (on sample_sts: 16 nodes 0.091, 20 nodes 0.067, 24 nodes
    0.072); the result is the best of the starts tried, a local optimum.
    """
    phi0 = np.asarray(phi0, float); target = np.asarray(target, float)
    tn = np.linspace(0.0, t_f, nodes)
    tf_ = np.linspace(0.0, t_f, fine)

    def unpack(z):
        return np.vstack([phi0, z.reshape(nodes - 1, 3)])

    # the clamped spline is linear in its node values: its basis on the fine grid, once
    eye = np.eye(nodes)
    basis = [np.concatenate([d[:, 0] for d in spline_motion(tn, np.repeat(e[:, None], 3, 1), tf_)]) for e in eye]
    basis = np.stack(basis, -1)                         # (3 fine: angles, rates, accelerations; nodes)

    def J_batch(Z):
        """J of m motions at once, Z (m, 3 (nodes - 1)): one vectorised inverse dynamics."""
        m = Z.shape[0]
        V = np.concatenate([np.broadcast_to(phi0, (m, 1, 3)), Z.reshape(m, nodes - 1, 3)], 1)
        pva = basis @ V                                 # (m, 3 fine, 3)
        p, v, a = (pva[:, j * fine:(j + 1) * fine].reshape(m * fine, 3) for j in range(3))
        T = (inverse_dynamics(p, v, a, body) if support is None
             else min_torque_support(p, v, a, body, support, r)[1]).reshape(m, fine, 3)
        return cost_J(tf_, p.reshape(m, fine, 3), T, target, r)

    def J_of(z):
        return J_batch(np.asarray(z)[None])[0]

    def batch_map(_fun, xs):
        """scipy's finite-difference points, evaluated together (the same points scipy would take)."""
        return J_batch(np.stack(list(xs)))

    starts = _starts(tn, t_f, phi0, target, measured)
    best, runs = None, []
    for z0 in starts:
        # L-BFGS-B's own small vector operations: threads only cost synchronisation
        # (5x slower on a loaded 2-core machine)
        with threadpool_limits(limits=1, user_api="blas"):
            res = minimize(J_of, z0, method="L-BFGS-B", options={"maxiter": 3000, "maxfun": 200000, "ftol": 1e-12,
                                                                  "gtol": 1e-9, "workers": batch_map},
                           callback=(lambda *_: progress()) if progress is not None else None)
        runs.append({"start": "minimum-jerk" if len(runs) == 0 else "measured", "J": float(res.fun),
                     "iterations": int(res.nit), "converged": bool(res.success), "message": str(res.message)})
        if best is None or res.fun < best.fun:
            best = res
    p, v, a = spline_motion(tn, unpack(best.x), tf_)
    return score(tf_, p, v, a, body, target, r, support), {"runs": runs, "nodes": nodes}
