"""Planar inverse dynamics of a serial chain by Newton-Euler, from the distal
end (where external forces may act) to the proximal joints.  Used for the
third-party check on the ISB running data and as an independent derivation
of the sit-to-stand equations."""
from __future__ import annotations

import numpy as np

from .chain import _cross, _direction
from .dynamics import G


def newton_euler_chain(joints, coms, masses, inertias, alpha, acc_com, *, ext_force=None, ext_point=None,
                       g=G):
    """Net joint forces and moments of a planar chain, distal segment first.

    Parameters
    ----------
    joints : list of (n, 2): proximal joint position of each segment, distal
        segment first (segment i hangs from joints[i]; its distal end is
        joints[i-1], the previous segment's proximal joint).
    coms : list of (n, 2) centre-of-mass positions; masses, inertias : lists.
    alpha : list of (n,) angular accelerations; acc_com : list of (n, 2).
    ext_force, ext_point : (n, 2) an external force on the distal segment and
        its point of application (e.g. the ground reaction at the CoP).

    Returns
    -------
    forces : list of (n, 2) force of each proximal joint on its segment;
    moments : list of (n,) moment of each proximal joint on its segment
        (counter-clockwise positive).
    """
    n = joints[0].shape[0]
    F_dist = np.zeros((n, 2)) if ext_force is None else np.asarray(ext_force, float)
    P_dist = joints[0] if ext_point is None else np.asarray(ext_point, float)
    M_dist = np.zeros(n)
    forces, moments = [], []
    gvec = np.array([0.0, -g])
    for i in range(len(joints)):
        m, I = masses[i], inertias[i]
        # m a = F_prox + F_dist + m g ;  I alpha = M_prox + M_dist + (P_prox - G) x F_prox + (P_dist - G) x F_dist
        F_prox = m * acc_com[i] - F_dist - m * gvec
        M_prox = (I * alpha[i] - M_dist - _cross(P_dist - coms[i], F_dist) - _cross(joints[i] - coms[i], F_prox))
        forces.append(F_prox); moments.append(M_prox)
        # the next (more proximal) segment feels the reaction at this joint
        F_dist, M_dist, P_dist = -F_prox, -M_prox, joints[i]
    return forces, moments


def leg_moments(pos, vel, acc, grf, cop, *, masses, inertias, com_fraction):
    """Net moments at hip, knee and ankle of a planar leg in stance.

    Parameters
    ----------
    pos, vel, acc : dicts hip, knee, ankle, toe -> (n, 2) marker kinematics.
    grf, cop : (n, 2) ground reaction force and its point of application.
    masses, inertias : dicts thigh, shank, foot; com_fraction : dict thigh,
        shank (CoM from the proximal joint as a fraction of the length); the
        foot's CoM is at the ankle.

    Returns
    -------
    (n, 3): the moment of the proximal segment on the distal one at hip,
    knee, ankle (counter-clockwise positive).
    """
    segs = (("foot", "ankle", "toe"), ("shank", "knee", "ankle"), ("thigh", "hip", "knee"))
    joints, coms, ms, Is, alpha, acom = [], [], [], [], [], []
    for name, prox, dist in segs:
        d, dd, ddd = pos[dist] - pos[prox], vel[dist] - vel[prox], acc[dist] - acc[prox]
        _, _, al = _direction(d, dd, ddd)
        c = 0.0 if name == "foot" else com_fraction[name]
        joints.append(pos[prox]); coms.append(pos[prox] + c * d)
        acom.append(acc[prox] + c * ddd)
        ms.append(masses[name]); Is.append(inertias[name]); alpha.append(al)
    _, moments = newton_euler_chain(joints, coms, ms, Is, alpha, acom, ext_force=grf, ext_point=cop)
    # moments[i] acts on segment i from its proximal joint: ankle (on foot), knee (on shank), hip (on thigh)
    return np.stack([moments[2], moments[1], moments[0]], 1)
