"""The sit-to-stand three-link model of seed 001 (MODEL.md section 2).

Origin at the ankle; phi1, phi2, phi3 absolute angles of shank, thigh and
head-arms-trunk (HAT) from +x, counter-clockwise (the person faces +x).
Segment i: mass m_i, length l_i, CoM at d_i from its lower joint, inertia J_i
about the CoM.  T1, T2, T3: ankle, knee and hip torques; generalized forces
Q = (T1 - T2, T2 - T3, T3) + the support term.

Equations (5)-(7) of the paper, M(phi) phi'' + c(phi, phi') + g(phi) = Q, with
the paper's correction a4 = (m2 d2 + m3 l2) l1 (its own kinetic energy; the
printed (m2 + m3) l1 l2 contradicts it):

    a1 = J1 + m1 d1^2 + (m2 + m3) l1^2     a4 = (m2 d2 + m3 l2) l1
    a2 = J2 + m2 d2^2 + m3 l2^2            a5 = m3 l2 d3
    a3 = J3 + m3 d3^2                      a6 = m3 l1 d3
    b1 = (m1 d1 + (m2 + m3) l1) g,  b2 = (m2 d2 + m3 l2) g,  b3 = m3 d3 g

Optional support (walker handle) at Q = (X_Q, Y_Q): a pull of magnitude
f >= 0 on the HAT's tip P = sum l_j u_j towards Q adds -f dr/dphi_i to Q_i,
r = |P - Q| (Appendix A.3-A.4, with the sign of a pull).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import Segment
from .dynamics import G


@dataclass(frozen=True)
class StsBody:
    shank: Segment
    thigh: Segment
    hat: Segment

    @property
    def segments(self):
        return (self.shank, self.thigh, self.hat)

    @property
    def m(self):
        return np.array([s.mass_kg for s in self.segments])

    @property
    def l(self):  # noqa: E743 - the paper's symbol
        return np.array([s.length_m for s in self.segments])

    @property
    def d(self):
        return np.array([s.com_m for s in self.segments])

    @property
    def J(self):
        return np.array([s.inertia_kgm2 for s in self.segments])

    def coefficients(self):
        """a1..a6, b1..b3 of eq. (8) with the corrected a4."""
        m1, m2, m3 = self.m; l1, l2, _ = self.l; d1, d2, d3 = self.d; J1, J2, J3 = self.J
        a = np.array([J1 + m1 * d1**2 + (m2 + m3) * l1**2, J2 + m2 * d2**2 + m3 * l2**2, J3 + m3 * d3**2,
                      (m2 * d2 + m3 * l2) * l1, m3 * l2 * d3, m3 * l1 * d3])
        b = G * np.array([m1 * d1 + (m2 + m3) * l1, m2 * d2 + m3 * l2, m3 * d3])
        return a, b

    def scaled(self, *, mass=1.0, inertia=1.0, com=1.0) -> "StsBody":
        return StsBody(*(Segment(s.mass_kg * mass, s.length_m, s.com_m * com, s.inertia_kgm2 * inertia)
                         for s in self.segments))


def mass_matrix(phi, body: StsBody):
    """M (n, 3, 3)."""
    phi = np.atleast_2d(phi)
    a, _ = body.coefficients()
    c21 = np.cos(phi[:, 1] - phi[:, 0]); c31 = np.cos(phi[:, 2] - phi[:, 0]); c32 = np.cos(phi[:, 2] - phi[:, 1])
    M = np.empty((phi.shape[0], 3, 3))
    M[:, 0, 0], M[:, 1, 1], M[:, 2, 2] = a[0], a[1], a[2]
    M[:, 0, 1] = M[:, 1, 0] = a[3] * c21
    M[:, 1, 2] = M[:, 2, 1] = a[4] * c32
    M[:, 0, 2] = M[:, 2, 0] = a[5] * c31
    return M


def bias(phi, dphi, body: StsBody):
    """c(phi, phi') + g(phi): velocity and gravity terms of eqs. (5)-(7), (n, 3)."""
    phi = np.atleast_2d(phi); dphi = np.atleast_2d(dphi)
    a, b = body.coefficients()
    s21 = np.sin(phi[:, 1] - phi[:, 0]); s31 = np.sin(phi[:, 2] - phi[:, 0]); s32 = np.sin(phi[:, 2] - phi[:, 1])
    w1, w2, w3 = dphi[:, 0] ** 2, dphi[:, 1] ** 2, dphi[:, 2] ** 2
    out = np.empty_like(phi)
    out[:, 0] = -a[3] * w2 * s21 - a[5] * w3 * s31 + b[0] * np.cos(phi[:, 0])
    out[:, 1] = a[3] * w1 * s21 - a[4] * w3 * s32 + b[1] * np.cos(phi[:, 1])
    out[:, 2] = a[5] * w1 * s31 + a[4] * w2 * s32 + b[2] * np.cos(phi[:, 2])
    return out


def support_jacobian(phi, body: StsBody, support):
    """dr/dphi_i of Appendix A.4, (n, 3); r = |tip - Q|."""
    phi = np.atleast_2d(phi)
    l = body.l
    X = (l * np.cos(phi)).sum(1) - support[0]
    Y = (l * np.sin(phi)).sum(1) - support[1]
    r = np.hypot(X, Y)
    return (-l * np.sin(phi) * X[:, None] + l * np.cos(phi) * Y[:, None]) / r[:, None]


def generalized_forces(phi, dphi, ddphi, body: StsBody):
    """Q = M phi'' + c + g, (n, 3)."""
    return np.einsum("nij,nj->ni", mass_matrix(phi, body), np.atleast_2d(ddphi)) + bias(phi, dphi, body)


def torques_from_q(Q):
    """(T1, T2, T3) from Q = (T1 - T2, T2 - T3, T3)."""
    T3 = Q[:, 2]
    T2 = Q[:, 1] + T3
    T1 = Q[:, 0] + T2
    return np.stack([T1, T2, T3], 1)


def inverse_dynamics(phi, dphi, ddphi, body: StsBody, *, support=None, f=None):
    """Joint torques (n, 3) of a motion; with a support, the pull f (n,) is given
    (use :func:`min_torque_support` to choose it)."""
    Q = generalized_forces(phi, dphi, ddphi, body)
    if support is not None and f is not None:
        Q = Q + np.asarray(f)[:, None] * support_jacobian(phi, body, support)
    return torques_from_q(Q)


def min_torque_support(phi, dphi, ddphi, body: StsBody, support, r):
    """The pull f >= 0 of each frame minimising sum r_i T_i^2 (closed form,
    clipped at zero), and the torques with it."""
    T0 = inverse_dynamics(phi, dphi, ddphi, body)
    dT = torques_from_q(support_jacobian(phi, body, support))     # torques per unit pull
    r = np.asarray(r, float)
    f = -np.sum(r * T0 * dT, 1) / np.maximum(np.sum(r * dT**2, 1), 1e-30)
    f = np.maximum(f, 0.0)
    return f, T0 + f[:, None] * dT


def forward_dynamics(phi, dphi, T, body: StsBody, *, support=None, f=None):
    """phi'' (n, 3) under joint torques T (n, 3)."""
    T = np.atleast_2d(T)
    Q = np.stack([T[:, 0] - T[:, 1], T[:, 1] - T[:, 2], T[:, 2]], 1)
    if support is not None and f is not None:
        Q = Q - np.asarray(f)[:, None] * support_jacobian(phi, body, support)
    return np.linalg.solve(mass_matrix(phi, body), (Q - bias(phi, dphi, body))[..., None])[..., 0]


def simulate(phi0, dphi0, torque_fn, t, body: StsBody, *, rtol=1e-9, atol=1e-11):
    """Integrate the equations under torques torque_fn(t, phi, dphi) -> (3,);
    returns phi, dphi at times t (each (n, 3))."""
    from scipy.integrate import solve_ivp

    def rhs(tt, z):
        p, v = z[:3], z[3:]
        a = forward_dynamics(p[None], v[None], np.asarray(torque_fn(tt, p, v))[None], body)[0]
        return np.concatenate([v, a])
    sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([phi0, dphi0]), t_eval=t, rtol=rtol, atol=atol,
                    method="DOP853")
    return sol.y[:3].T, sol.y[3:].T


def cost_J(t, phi, T, target, r):
    """J = 1/2 sum (phi_i(t_f) - phi_i^des)^2 + 1/2 int sum r_i T_i^2 dt (trapezoid)."""
    final = 0.5 * float(np.sum((phi[-1] - np.asarray(target)) ** 2))
    integrand = np.sum(np.asarray(r) * T**2, 1)
    return final + 0.5 * float(np.trapezoid(integrand, t))


def mean_abs_torque(T) -> float:
    """Mean over time and the three joints of |T_i| (the paper's 35.8 / 35.5 N m)."""
    return float(np.mean(np.abs(T)))


def segment_points(phi, dphi, ddphi, body: StsBody):
    """Joint and centre-of-mass kinematics of the sit-to-stand chain (ankle at
    the origin, MODEL.md section 2).

    Returns
    -------
    joints : (n, 4, 2) ankle, knee, hip, shoulder positions (m);
    com, com_acc : (n, 3, 2) CoM positions (m) and accelerations (m/s^2) of
    shank, thigh, HAT.
    """
    phi, dphi, ddphi = (np.atleast_2d(np.asarray(a, float)) for a in (phi, dphi, ddphi))
    n = phi.shape[0]
    u = np.stack([np.cos(phi), np.sin(phi)], -1)                    # (n, 3, 2)
    up = np.stack([-np.sin(phi), np.cos(phi)], -1)
    acc_u = ddphi[..., None] * up - (dphi**2)[..., None] * u        # d2/dt2 of u_i
    joints = np.zeros((n, 4, 2))
    jacc = np.zeros((n, 4, 2))
    for k in range(3):
        joints[:, k + 1] = joints[:, k] + body.l[k] * u[:, k]
        jacc[:, k + 1] = jacc[:, k] + body.l[k] * acc_u[:, k]
    com = joints[:, :3] + body.d[None, :, None] * u
    com_acc = jacc[:, :3] + body.d[None, :, None] * acc_u
    return joints, com, com_acc


def ground_reaction(phi, dphi, ddphi, body: StsBody, T1, *, feet_mass: float = 0.0, floor_y: float = 0.0,
                    support=None, f=None):
    """The ground reaction force and centre of pressure the model implies.

    The feet are at rest on the floor: the ground pushes on them with
    GRF = sum m_i (a_i - g) - F_support + m_feet g (their weight taken at the
    ankle), and its point on the floor (height ``floor_y`` from the ankle, m)
    balances the ankle torque T1 that the feet exert on the shank:
    x_COP = (T1 + floor_y GRF_x) / GRF_y.

    Returns
    -------
    grf : (n, 2) N (x forward, y up); cop_x : (n,) m from the ankle.
    """
    _, _, acc = segment_points(phi, dphi, ddphi, body)
    grf = np.einsum("i,nik->nk", body.m, acc)
    grf[:, 1] += (body.m.sum() + feet_mass) * G
    if support is not None and f is not None:
        phi = np.atleast_2d(phi)
        tip = np.stack([(body.l * np.cos(phi)).sum(1), (body.l * np.sin(phi)).sum(1)], 1)
        d = np.asarray(support, float) - tip
        grf -= np.asarray(f)[:, None] * d / np.linalg.norm(d, axis=1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        cop = (np.asarray(T1) + floor_y * grf[:, 0]) / grf[:, 1]
    return grf, cop
