"""Equations of motion against independent references: a Newton-Euler sum of
point forces written from scratch, and the work-energy balance of the whole
body along a motion (finite differences, no use of the library's kinematics)."""
import math

import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.estimation import solve_tied
from seatforce.model import chain_state, equations_of_motion
from seatforce.model.dynamics import G
from seatforce.sim import DEFAULT_BODY, DEFAULT_CHAIR

BODY, CHAIR = DEFAULT_BODY, DEFAULT_CHAIR
IDX = {q: i for i, q in enumerate(QUANTITIES)}


def u(a):
    return np.array([math.cos(a), math.sin(a)])


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def own_chain(th1):
    """Closed chain written independently: knee, hip and the angles."""
    A = np.array([-CHAIR.D1, -(CHAIR.L_alpha - CHAIR.D2)])
    C = np.array([CHAIR.L_beta + CHAIR.L_gamma * math.cos(CHAIR.seat_back),
                  CHAIR.L_gamma * math.sin(CHAIR.seat_back)])
    K = A + BODY.L[0] * u(th1)
    th2 = math.atan2(-K[1], -K[0])
    H = K + BODY.L[1] * u(th2)
    th3 = math.atan2(C[1] - H[1], C[0] - H[0])
    return A, C, K, H, np.array([th1, th2, th3])


def test_rows_equal_newton_euler_sums():
    rng = np.random.default_rng(3)
    for _ in range(20):
        th1 = rng.uniform(1.1, 1.45)
        A, C, K, H, th = own_chain(th1)
        st = chain_state([[th1]], [[rng.normal()]], [[rng.normal()]], BODY, CHAIR)
        M, rhs = equations_of_motion(st, BODY, CHAIR)
        x = rng.normal(0, 100, 12)
        f = dict(zip(QUANTITIES, x))
        tf = CHAIR.footrest
        Fa = np.array([f["F_aN"] * math.sin(tf) + f["F_aT"] * math.cos(tf),
                       f["F_aN"] * math.cos(tf) - f["F_aT"] * math.sin(tf)])
        Fk = np.array([f["F_kx"], f["F_ky"]]); Fh = np.array([f["F_hx"], f["F_hy"]])
        nB, tB = np.array([-math.sin(th[1]), math.cos(th[1])]), -u(th[1])
        nC, tC = np.array([-math.sin(th[2]), math.cos(th[2])]), -u(th[2])
        FB = f["F_BN"] * nB + f["F_BT"] * tB
        FC = f["F_CN"] * nC + f["F_CT"] * tC
        G1 = A + BODY.l[0] * u(th[0]); G2 = K + BODY.l[1] * u(th[1]); G3 = H + BODY.l[2] * u(th[2])
        B = np.zeros(2)
        sums = [
            (Fa - Fk, cross(A - G1, Fa) + cross(K - G1, -Fk) - f["tau_k"]),
            (Fk - Fh + FB, cross(K - G2, Fk) + cross(H - G2, -Fh) + cross(B - G2, FB) + f["tau_k"] - f["tau_h"]),
            (Fh + FC, cross(H - G3, Fh) + cross(C - G3, FC) + f["tau_h"]),
        ]
        lhs = M[0] @ x
        for k, (F, Mo) in enumerate(sums):
            # rows are: net force (with weight moved to the right) and net moment
            assert lhs[3 * k] == pytest.approx(F[0], abs=1e-9)
            assert lhs[3 * k + 1] == pytest.approx(F[1], abs=1e-9)
            assert lhs[3 * k + 2] == pytest.approx(Mo, abs=1e-9)
        assert rhs[0, 1] == pytest.approx(BODY.m[0] * (st.com_acc[0, 0, 1] + G))


def test_work_energy_balance_of_the_exact_solution():
    """dE/dt = F_B . v_B + F_C . v_C + tau_k (w2 - w1) + tau_h (w3 - w2):
    the footrest pin does no work, the joint forces cancel."""
    def th1_of(t):
        return 1.3 - 0.2 * math.sin(1.7 * t) + 0.05 * math.cos(4.1 * t)

    def energy(t):
        h = 1e-5
        E = 0.0
        for k in range(3):
            def com(tt):
                A, C, K, H, th = own_chain(th1_of(tt))
                base = (A, K, H)[k]
                return base + BODY.l[k] * u(th[k]), th[k]
            (p1, a1), (p0, a0) = com(t + h), com(t - h)
            v = (p1 - p0) / (2 * h); w = (a1 - a0) / (2 * h)
            p, _ = com(t)
            E += 0.5 * BODY.m[k] * v @ v + 0.5 * BODY.I[k] * w**2 + BODY.m[k] * G * p[1]
        return E

    rng = np.random.default_rng(7)
    for t0 in (0.3, 0.9, 1.6):
        h = 1e-3
        dE = (energy(t0 + h) - energy(t0 - h)) / (2 * h)
        # library solution at t0 with arbitrary friction ratios and footrest force
        hh = 1e-4
        th1 = th1_of(t0)
        d1 = (th1_of(t0 + hh) - th1_of(t0 - hh)) / (2 * hh)
        dd1 = (th1_of(t0 + hh) - 2 * th1 + th1_of(t0 - hh)) / hh**2
        st = chain_state([[th1]], [[d1]], [[dd1]], BODY, CHAIR)
        M, rhs = equations_of_motion(st, BODY, CHAIR)
        x, _ = solve_tied(M, rhs, c_B=[rng.uniform(-0.3, 0.3)], c_C=[rng.uniform(-0.3, 0.3)],
                          known={"F_aN": [300.0]})
        f = dict(zip(QUANTITIES, x[0]))
        # velocities of the body's material points at B and C, and angular rates
        A, C, K, H, th = own_chain(th1)
        sB = np.linalg.norm(K); sC = np.linalg.norm(C - H)

        def material(tt):
            _, _, Kt, Ht, tht = own_chain(th1_of(tt))
            return Kt + sB * u(tht[1]), Ht + sC * u(tht[2]), tht
        (pB1, pC1, a1), (pB0, pC0, a0) = material(t0 + hh), material(t0 - hh)
        vB = (pB1 - pB0) / (2 * hh); vC = (pC1 - pC0) / (2 * hh); w = (a1 - a0) / (2 * hh)
        nB, tB = np.array([-math.sin(th[1]), math.cos(th[1])]), -u(th[1])
        nC, tC = np.array([-math.sin(th[2]), math.cos(th[2])]), -u(th[2])
        P = ((f["F_BN"] * nB + f["F_BT"] * tB) @ vB + (f["F_CN"] * nC + f["F_CT"] * tC) @ vC
             + f["tau_k"] * (w[1] - w[0]) + f["tau_h"] * (w[2] - w[1]))
        assert P == pytest.approx(dE, rel=2e-4, abs=1e-3)
