"""The systematic parameters' part of the bands: how the gradient of the QP's
cost at its minimiser x moves when one parameter moves (``docs/estimation.md``,
"Bands").

The first-order change of the minimiser is dx = -H^-1 (d grad J(x)), one
solve with the Hessian's factor for all parameters together.  Each gradient
change comes from the one cost term the parameter enters, at the kinematics
already computed (no chain evaluation, no Hessian rebuilt):

- a body parameter (masses, inertias, CoM distances) changes only the
  equations of motion, 1/2 (M x - b)^T W (M x - b) (W, the friction terms'
  slip speeds and the measurements stay: the chain's angles, joints and
  contact points do not depend on them);
- a friction coefficient changes only the friction terms
  1/2 w (F_T - c F_N)^2 (c = -mu E[tanh], w from the same slip moments).
"""
from __future__ import annotations

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import ChainState
from ..model.dynamics import IDX, equations_of_motion
from .qp import QPTerms, friction_gradient

_CONTACTS = ((IDX["F_BN"], IDX["F_BT"]), (IDX["F_CN"], IDX["F_CT"]))


def same_motion(st: ChainState, body: Body, other: Body) -> ChainState:
    """The chain state of the same motion for a body with other masses,
    inertias or CoM distances (the same segment lengths): only the centres of
    mass move along their segments.

    G_i = P_i + l_i u_i with P_i the segment's lower end (A fixed, K, H), so
    its acceleration is ddP_i + l_i e_i (e_i = ddtheta_i u_i^perp - dtheta_i^2 u_i),
    and ddK = L_1 e_1, ddH = ddK + L_2 e_2 follow from the state's own CoM accelerations.
    """
    if not np.array_equal(body.L, other.L):
        raise ValueError("same_motion: the segment lengths differ")
    l, l2, L = body.l, other.l, body.L
    if np.array_equal(l, l2):
        return st
    acc = st.com_acc
    e = np.empty_like(acc)
    base = np.zeros_like(acc)
    e[:, 0] = acc[:, 0] / l[0]                          # A is fixed
    base[:, 1] = L[0] * e[:, 0]                         # ddK
    e[:, 1] = (acc[:, 1] - base[:, 1]) / l[1]
    base[:, 2] = base[:, 1] + L[1] * e[:, 1]            # ddH
    e[:, 2] = (acc[:, 2] - base[:, 2]) / l[2]
    return st._replace(com_acc=base + l2[None, :, None] * e)


def eom_gradient(W, M, rhs, x):
    """Gradient M^T W (M x - rhs) of the equations' cost 1/2 (M x - rhs)^T W (M x - rhs) at x, (n, 12)."""
    res = np.einsum("nij,nj->ni", M, x) - rhs
    return np.einsum("nji,nj->ni", M, np.einsum("nij,nj->ni", W, res))


def friction_gradient_change(T: QPTerms, x, c_B, c_C, v_B, v_C, rho_B=None, rho_C=None, *, g0=None):
    """Change of the cost's gradient at x (n, 12) when the friction terms
    become those with the given c_B, c_C, v_B, v_C (n,) (inf = no term) and
    rho_B, rho_C (n-1,) (:func:`.qp.friction_precision`); g0: T's own
    :func:`.qp.friction_gradient` at x, when already computed."""
    new = ((_CONTACTS[0], c_B, v_B, rho_B), (_CONTACTS[1], c_C, v_C, rho_C))
    return friction_gradient(T, x, new) - (friction_gradient(T, x) if g0 is None else g0)


def body_gradient_change(T: QPTerms, x, st: ChainState, body: Body, other: Body, chair: Chair, *, g0=None):
    """Change of the cost's gradient at x when the body becomes ``other`` (same motion, W kept);
    g0: :func:`eom_gradient` of T at x, when already computed."""
    M, rhs = equations_of_motion(same_motion(st, body, other), other, chair)
    return eom_gradient(T.W, M, rhs, x) - (eom_gradient(T.W, T.M, T.rhs, x) if g0 is None else g0)
