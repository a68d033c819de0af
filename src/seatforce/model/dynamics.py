"""Equations of motion of the seated model: seed 000, eq. (1) and (4).

Nine rows (per segment: x force, y force, moment about the CoM) in the twelve
quantities ``F_aN F_aT F_kx F_ky F_hx F_hy F_BN F_BT F_CN F_CT tau_k tau_h``:
``M @ x = rhs`` with rhs = (m1 ax1, m1 (ay1 + g), I1 ddth1, m2 ax2, ...).

Sign conventions (MODEL.md): F_k and tau_k act on the thigh, their opposites
on the shank; F_h and tau_h act on the torso, their opposites on the thigh;
F_B = F_BN n_B + F_BT t_B with n_B = (-sin th2, cos th2), t_B = -u2 (same at
C); F_ax = F_aN sin th_f + F_aT cos th_f, F_ay = F_aN cos th_f - F_aT sin th_f.
Moment arms of the contact normals: (s_B - l2) and (s_C - l3).
"""
from __future__ import annotations

import numpy as np

from .body import Body, Chair
from .chain import ChainState

G = 9.81
"""Gravitational acceleration (m/s^2), MODEL.md."""

V_SLIP = 0.02
"""Slip speed (m/s) of the regularised Coulomb law F_T = -mu F_N tanh(ds/V_SLIP):
below about this speed a contact counts as sticking.  The public samples'
generator uses this law and value."""

IDX = {name: i for i, name in enumerate(
    ("F_aN", "F_aT", "F_kx", "F_ky", "F_hx", "F_hy",
     "F_BN", "F_BT", "F_CN", "F_CT", "tau_k", "tau_h"))}


def equations_of_motion(state: ChainState, body: Body, chair: Chair):
    """Matrix and right-hand side of eq. (1) at every sample.

    Parameters
    ----------
    state : ChainState with n samples.

    Returns
    -------
    M : (n, 9, 12) coefficient matrices
    rhs : (n, 9) right-hand sides (N, N, N m per segment)
    """
    th = state.theta
    n = th.shape[0]
    s = np.sin(th); c = np.cos(th)
    sf, cf = np.sin(chair.footrest), np.cos(chair.footrest)
    m, L, lc, I = body.m, body.L, body.l, body.I
    M = np.zeros((n, 9, 12))
    i = IDX
    # shank: F_a at A, -F_k at K, -tau_k
    M[:, 0, i["F_aN"]] = sf; M[:, 0, i["F_aT"]] = cf; M[:, 0, i["F_kx"]] = -1
    M[:, 1, i["F_aN"]] = cf; M[:, 1, i["F_aT"]] = -sf; M[:, 1, i["F_ky"]] = -1
    # l1 (F_ax sin th1 - F_ay cos th1) = l1 (-F_aN cos(th1+thf) + F_aT sin(th1+thf))
    M[:, 2, i["F_aN"]] = -lc[0] * np.cos(th[:, 0] + chair.footrest)
    M[:, 2, i["F_aT"]] = lc[0] * np.sin(th[:, 0] + chair.footrest)
    M[:, 2, i["F_kx"]] = (L[0] - lc[0]) * s[:, 0]
    M[:, 2, i["F_ky"]] = -(L[0] - lc[0]) * c[:, 0]
    M[:, 2, i["tau_k"]] = -1
    # thigh: F_k at K, -F_h at H, F_B at B, tau_k - tau_h
    M[:, 3, i["F_BN"]] = -s[:, 1]; M[:, 3, i["F_BT"]] = -c[:, 1]
    M[:, 3, i["F_kx"]] = 1; M[:, 3, i["F_hx"]] = -1
    M[:, 4, i["F_BN"]] = c[:, 1]; M[:, 4, i["F_BT"]] = -s[:, 1]
    M[:, 4, i["F_ky"]] = 1; M[:, 4, i["F_hy"]] = -1
    M[:, 5, i["F_BN"]] = state.s_B - lc[1]
    M[:, 5, i["F_kx"]] = lc[1] * s[:, 1]; M[:, 5, i["F_ky"]] = -lc[1] * c[:, 1]
    M[:, 5, i["F_hx"]] = (L[1] - lc[1]) * s[:, 1]; M[:, 5, i["F_hy"]] = -(L[1] - lc[1]) * c[:, 1]
    M[:, 5, i["tau_k"]] = 1; M[:, 5, i["tau_h"]] = -1
    # torso: F_h at H, F_C at C, tau_h
    M[:, 6, i["F_CN"]] = -s[:, 2]; M[:, 6, i["F_CT"]] = -c[:, 2]; M[:, 6, i["F_hx"]] = 1
    M[:, 7, i["F_CN"]] = c[:, 2]; M[:, 7, i["F_CT"]] = -s[:, 2]; M[:, 7, i["F_hy"]] = 1
    M[:, 8, i["F_CN"]] = state.s_C - lc[2]
    M[:, 8, i["F_hx"]] = lc[2] * s[:, 2]; M[:, 8, i["F_hy"]] = -lc[2] * c[:, 2]
    M[:, 8, i["tau_h"]] = 1

    acc = state.com_acc
    rhs = np.empty((n, 9))
    for k in range(3):
        rhs[:, 3 * k] = m[k] * acc[:, k, 0]
        rhs[:, 3 * k + 1] = m[k] * (acc[:, k, 1] + G)
        rhs[:, 3 * k + 2] = I[k] * state.ddtheta[:, k]
    return M, rhs


def friction_ratio_paper(n: int, chair: Chair):
    """The paper's eq. (2): F_BT = mu_B F_BN, F_CT = mu_C F_CN, fixed sign.

    Right while the person extends (knee towards B, hip up towards C).
    Returns c_B, c_C of shape (n,).
    """
    return np.full(n, chair.mu_B), np.full(n, chair.mu_C)


def friction_ratio_slip(state: ChainState, chair: Chair, *, v_slip: float = V_SLIP):
    """Friction opposing slip (MODEL.md, Friction), regularised Coulomb law.

    F_T = -mu F_N tanh(ds/v_slip): sliding (|ds| >> v_slip) gives the full
    Coulomb value against the slip, sticking gives a fraction of it.
    Returns c_B, c_C of shape (n,) with F_BT = c_B F_BN, F_CT = c_C F_CN.
    """
    return (-chair.mu_B * np.tanh(state.ds_B / v_slip),
            -chair.mu_C * np.tanh(state.ds_C / v_slip))
