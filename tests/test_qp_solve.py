"""ForceQP's solve path: the first solve's settings against Clarabel's defaults."""
import numpy as np
import pytest

from seatforce.estimation.qp import ForceQP, hess_mult, hessian_blocks
from seatforce.estimation.results import SolverStatus

from test_qp import _problem


def _cost(D, B, g, x):
    return 0.5 * float(np.sum(x * hess_mult(D, B, x))) + float(np.sum(g * x))


@pytest.fixture(scope="module")
def qp_numbers():
    T, seat_on = _problem(seat_off_from=25)
    D, B, g = hessian_blocks(T)
    return D, B, g, seat_on


def test_fast_first_solve_equals_clarabel_defaults(qp_numbers):
    clarabel = pytest.importorskip("clarabel")
    D, B, g, seat_on = qp_numbers
    qp = ForceQP(seat_on)
    # an independent reference: a fresh solver with all of Clarabel's defaults (tolerance 1e-9)
    P, q, A, b, m_eq = qp.matrices(D, B, g, mu_B_max=0.5, mu_C_max=0.5)
    s = clarabel.DefaultSettings(); s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-9
    cones = [clarabel.ZeroConeT(m_eq), clarabel.NonnegativeConeT(A.shape[0] - m_eq)]
    ref = clarabel.DefaultSolver(P, q, A, b, cones, s).solve()
    x_ref = np.asarray(ref.x).reshape(-1, 12)
    # in the step form from a first estimate 5 N off, as estimate_forces writes it
    x0 = x_ref + np.random.default_rng(1).normal(0, 5.0, x_ref.shape)
    x0[~seat_on, 6:8] = 0.0
    sol = qp.solve(D, B, g, mu_B_max=0.5, mu_C_max=0.5, x0=x0)
    assert sol.report.status is SolverStatus.SOLVED and not sol.report.fallback
    J, J_ref = _cost(D, B, g, sol.x), _cost(D, B, g, x_ref)
    assert J <= J_ref + 1e-8 * abs(J_ref)
    assert sol.x[:, [0, 6, 8]].min() >= -1e-6
