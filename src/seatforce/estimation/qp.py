"""Constrained estimation of the twelve quantities: one sparse QP solved with
Clarabel (formulation: ``docs/estimation.md``).

Per frame k the unknowns are x_k = (F_aN, F_aT, F_kx, F_ky, F_hx, F_hy, F_BN,
F_BT, F_CN, F_CT, tau_k, tau_h).  The cost is a sum of squared, whitened
residuals (a Gaussian posterior):

- equations of motion  (M_k x_k - b_k)^T W_k (M_k x_k - b_k), W_k the inverse
  covariance of the equations' residual from the smoothed kinematics;
- every measured quantity j (the footrest force F_aN, and where a rig has
  them F_aT, F_BN, F_CN, ...)  (x_jk - y_jk)^2 / var_y,jk;
- friction following the slip  (F_T - c F_N)^2 / var_T, c = -mu tanh(ds/v),
  with a variance that grows where the contact sticks and the data cannot
  decide;
- a weak random-walk prior on how fast each quantity changes,
  (x_{k+1} - x_k)^T diag(1/(s^2 dt)) (x_{k+1} - x_k);

subject to F_aN, F_BN, F_CN >= 0, |F_BT| <= mu_B,max F_BN,
|F_CT| <= mu_C,max F_CN, and F_BN = F_BT = 0 where the seat contact is off.

The Hessian is block tridiagonal (12 x 12 blocks).  :class:`ForceQP` builds
the sparsity of P and A once for a number of frames and a contact pattern;
later solves only update the numbers (Clarabel's data update, presolve off).
Every solve's status is mapped explicitly (:class:`.results.SolverStatus`)
and reported with the tolerance it met and whether a fallback ran.
"""
from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

from ..linalg import matvec
from ..model.dynamics import IDX
from .results import SEAT_BOUNDS, SolverReport, SolverStatus

NQ = 12
_aN, _BN, _BT, _CN, _CT = IDX["F_aN"], IDX["F_BN"], IDX["F_BT"], IDX["F_CN"], IDX["F_CT"]
_COUPLING = (np.array(list(range(NQ)) + [_BT, _BN, _CT, _CN]), np.array(list(range(NQ)) + [_BN, _BT, _CN, _CT]))
"""(i, j) of the entries of a coupling block H[k, k+1] that may be non-zero: the
diagonal (the random walk) and the friction pairs (correlated friction residuals)."""


@dataclass(frozen=True)
class QPTerms:
    """Numbers of the cost over n frames (see the module docstring).

    M : (n, 9, 12); rhs : (n, 9); W : (n, 9, 9) inverse covariances of the
    equations' residuals; y : (n, 12) measured quantities (NaN = not measured
    in that frame); y_var : (n, 12) their variances (N^2, N^2 m^2; inf = none);
    c_B, c_C : (n,) friction ratios to follow; v_B, v_C : (n,) variances of
    F_T - c F_N (N^2; inf = no term); seat_on : (n,) bool; rate_var : (n-1, 12)
    prior variances of the frame-to-frame changes; rho_B, rho_C : (n-1,)
    correlations of consecutive standardised friction residuals
    (F_T - c F_N) / sqrt(v), or None: independent frames
    (:func:`friction_precision`).
    """

    M: np.ndarray
    rhs: np.ndarray
    W: np.ndarray
    y: np.ndarray
    y_var: np.ndarray
    c_B: np.ndarray
    c_C: np.ndarray
    v_B: np.ndarray
    v_C: np.ndarray
    seat_on: np.ndarray
    rate_var: np.ndarray
    rho_B: np.ndarray | None = None
    rho_C: np.ndarray | None = None

    def friction(self):
        """((iN, iT), c, v, rho) of the seat edge B and of the seat-back edge C."""
        return (((_BN, _BT), self.c_B, self.v_B, self.rho_B), ((_CN, _CT), self.c_C, self.v_C, self.rho_C))


def friction_correlation(v, rho) -> np.ndarray:
    """The correlations (n-1,) the friction residual's prior uses: rho, and 0
    across a frame without a term (v = inf) or everywhere when rho is None."""
    v = np.asarray(v, float)
    ok = np.isfinite(v)
    if rho is None:
        return np.zeros(max(v.size - 1, 0))
    return np.where(ok[:-1] & ok[1:], np.asarray(rho, float), 0.0)


def friction_precision(v, rho=None):
    """Tridiagonal precision (q0 (n,), q1 (n-1,)) of a friction residual r (n,), N^-2.

    The standardised residual z_k = r_k / sqrt(v_k) is a first-order
    autoregression: z_0 ~ N(0, 1), z_k = rho_k z_(k-1) + sqrt(1 - rho_k^2) e_k,
    so every z_k is N(0, 1) (the friction law's own spread, frame by frame)
    and consecutive frames are correlated by rho_k (a static friction force
    that persists while the contact sticks).  Its negative log density is
    1/2 r^T Q r with Q_kk = q0_k, Q_(k,k+1) = q1_k, and
    log det Q = sum_k log(1/v_k) - sum_k log(1 - rho_k^2) over the frames
    with a term.  v = inf: no term (and no correlation across it); rho None
    or 0: independent frames, q0 = 1/v.
    """
    v = np.asarray(v, float)
    ok = np.isfinite(v)
    s = np.where(ok, 1.0 / np.sqrt(np.where(ok, v, 1.0)), 0.0)
    n = v.size
    if rho is None:
        return s**2, np.zeros(max(n - 1, 0))
    rho = friction_correlation(v, rho)
    f = 1.0 / (1.0 - rho**2)
    d = np.ones(n)
    d[1:] = f
    d[:-1] += rho**2 * f
    return d * s**2, -rho * f * s[:-1] * s[1:]


def tri_mult(q0, q1, r):
    """Q r for the symmetric tridiagonal Q (diagonal q0 (n,), off-diagonal q1 (n-1,)); r (n,) or (n, p)."""
    r = np.asarray(r, float)
    q0 = q0.reshape((-1,) + (1,) * (r.ndim - 1))
    q1 = q1.reshape((-1,) + (1,) * (r.ndim - 1))
    out = q0 * r
    out[:-1] += q1 * r[1:]
    out[1:] += q1 * r[:-1]
    return out


def friction_gradient(T: "QPTerms", x, terms=None):
    """Gradient (n, 12) of the friction cost 1/2 sum r^T Q r at x, r = F_T - c F_N
    (``terms``: ((iN, iT), c, v, rho) pairs to use instead of T's)."""
    out = np.zeros_like(np.asarray(x, float))
    for (iN, iT), c, v, rho in (terms or T.friction()):
        q0, q1 = friction_precision(v, rho)
        Qr = tri_mult(q0, q1, x[:, iT] - c * x[:, iN])
        out[:, iT] += Qr
        out[:, iN] -= c * Qr
    return out


def hessian_blocks(T: QPTerms):
    """Cost = 1/2 x^T H x + g^T x + const with H block tridiagonal.

    Returns D (n, 12, 12) diagonal blocks, B (n-1, 12, 12) super-diagonal
    blocks, g (n, 12).
    """
    n = T.M.shape[0]
    MtW = np.transpose(T.M, (0, 2, 1)) @ T.W
    D = MtW @ T.M
    g = -np.einsum("nij,nj->ni", MtW, T.rhs)
    y = np.asarray(T.y, float).reshape(n, NQ)
    y_var = np.asarray(T.y_var, float).reshape(n, NQ)
    has_y = np.isfinite(y) & np.isfinite(y_var) & (y_var > 0)
    w_y = np.where(has_y, 1.0 / np.where(has_y, y_var, 1.0), 0.0)
    idx = np.arange(NQ)
    D[:, idx, idx] += w_y
    g -= w_y * np.where(has_y, y, 0.0)
    wr = 1.0 / T.rate_var                                 # (n-1, 12)
    D[:-1, idx, idx] += wr
    D[1:, idx, idx] += wr
    B = np.zeros((n - 1, NQ, NQ))
    B[:, idx, idx] = -wr
    for (iN, iT), c, v, rho in T.friction():
        # 1/2 r^T Q r, r_k = a_k . x_k with a_k = e_T - c_k e_N: Q_kl a_k a_l^T in block (k, l)
        q0, q1 = friction_precision(v, rho)
        D[:, iT, iT] += q0
        D[:, iN, iN] += q0 * c**2
        D[:, iT, iN] -= q0 * c
        D[:, iN, iT] -= q0 * c
        B[:, iT, iT] += q1
        B[:, iN, iN] += q1 * c[:-1] * c[1:]
        B[:, iT, iN] -= q1 * c[1:]
        B[:, iN, iT] -= q1 * c[:-1]
    return D, B, g


@dataclass(frozen=True)
class QPSolution:
    """x : (n, 12); report : SolverReport (status, iterations, time,
    tolerance, fallback); active : (n, 7) bool, which of the bounds
    (:data:`.results.BOUND_NAMES`) hold with equality."""

    x: np.ndarray
    report: SolverReport
    active: np.ndarray

    @property
    def ok(self) -> bool:
        return self.report.status is SolverStatus.SOLVED


def hess_mult(D, B, x):
    """H x for the block-tridiagonal H of :func:`hessian_blocks`; x (n, 12)."""
    return matvec(D, B, x)


class ForceQP:
    """The QP's structure for n frames and a seat-contact pattern; solve with numbers.

    Parameters
    ----------
    seat_on : (n,) bool, the thigh rests on B (else F_BN = F_BT = 0).
    """

    def __init__(self, seat_on, *, tol: float = 1e-9, max_iter: int = 100):
        seat_on = np.asarray(seat_on, bool)
        self.n = n = seat_on.size
        self.seat_on = seat_on.copy()
        # P: upper triangle of each diagonal block, and the diagonal of each coupling block
        iu, ju = np.triu_indices(NQ)
        kk = np.arange(n)[:, None]
        r = (kk * NQ + iu).ravel(); c = (kk * NQ + ju).ravel()
        kk1 = np.arange(n - 1)[:, None]
        self._bi, self._bj = _COUPLING
        r2 = (kk1 * NQ + self._bi).ravel(); c2 = ((kk1 + 1) * NQ + self._bj).ravel()
        rows = np.concatenate([r, r2]); cols = np.concatenate([c, c2])
        self._P, self._P_perm = self._pattern(rows, cols, (n * NQ, n * NQ))
        self._iu, self._ju = iu, ju
        # A: equalities (seat off) first, then the seven bounds of each frame
        off = np.flatnonzero(~seat_on)
        eq_r = np.repeat(np.arange(2 * off.size), 1)
        eq_c = np.stack([off * NQ + _BN, off * NQ + _BT], 1).ravel()
        m_eq = 2 * off.size
        # bound rows: [-aN], [-BN], [-CN], [BT - mu BN], [-BT - mu BN], [CT - mu CN], [-CT - mu CN]
        base = m_eq + 7 * np.arange(n)[:, None]
        f = np.arange(n)[:, None] * NQ
        br = np.concatenate([base + 0, base + 1, base + 2, base + 3, base + 3, base + 4, base + 4,
                             base + 5, base + 5, base + 6, base + 6], 1).ravel()
        bc = np.concatenate([f + _aN, f + _BN, f + _CN, f + _BT, f + _BN, f + _BT, f + _BN,
                             f + _CT, f + _CN, f + _CT, f + _CN], 1).ravel()
        self.m_eq = m_eq
        self.m = m_eq + 7 * n
        self._A, self._A_perm = self._pattern(np.concatenate([eq_r, br]), np.concatenate([eq_c, bc]),
                                              (self.m, n * NQ))
        self._cones = ([clarabel.ZeroConeT(m_eq)] if m_eq else []) + [clarabel.NonnegativeConeT(7 * n)]
        s = clarabel.DefaultSettings()
        s.verbose = False
        s.presolve_enable = False          # data updates need the structure untouched
        s.input_sparse_dropzeros = False
        s.tol_gap_abs = tol; s.tol_gap_rel = tol; s.tol_feas = tol
        s.max_iter = max_iter
        # written in the step from a good first estimate, the KKT solves are accurate without
        # iterative refinement, which costs a third of the solve (6000 frames: 1.77 -> 1.15 s,
        # changes below 1e-5 N).  Equilibration stays: without it a badly scaled problem can
        # end in a false infeasibility certificate.  The fallback restores Clarabel's defaults.
        s.iterative_refinement_enable = False
        self.tol = tol
        self.fallback_tol = 1e-7
        self._settings = s
        self._solver = None
        self.solves = 0
        self.fallbacks = 0      # solves that needed the looser tolerance (1e-7)

    @staticmethod
    def _pattern(rows, cols, shape):
        nnz = rows.size
        M = sp.coo_matrix((np.arange(1, nnz + 1, dtype=float), (rows, cols)), shape=shape).tocsc()
        perm = M.data.astype(np.int64) - 1          # CSC position -> entry of our (rows, cols) list
        M.data = np.zeros(nnz)
        return M, perm

    def _P_values(self, D, B):
        vals = np.concatenate([D[:, self._iu, self._ju].ravel(),
                               B[:, self._bi, self._bj].ravel()])
        return vals[self._P_perm]

    def _A_values(self, mu_B: float, mu_C: float):
        n = self.n
        eq = np.ones(self.m_eq)
        one = np.ones((n, 1))
        bnd = np.concatenate([-one, -one, -one, one, -mu_B * one, -one, -mu_B * one,
                              one, -mu_C * one, -one, -mu_C * one], 1).ravel()
        return np.concatenate([eq, bnd])[self._A_perm]

    def solve(self, D, B, g, *, mu_B_max: float, mu_C_max: float, x0=None) -> QPSolution:
        """Minimise 1/2 x^T H x + g^T x under the bounds.

        The solver works on the step from ``x0`` (a first estimate, (n, 12)):
        the cost's value at the optimum is then small, so the solver's relative
        tolerances are tight in newtons too.
        """
        Pv = self._P_values(D, B)
        Av = self._A_values(mu_B_max, mu_C_max)
        x0 = np.zeros((self.n, NQ)) if x0 is None else np.asarray(x0, float)
        q = (np.asarray(g, float) + hess_mult(D, B, x0)).ravel()
        A0 = self._A.copy(); A0.data = Av
        b = -(A0 @ x0.ravel())
        if self._solver is None:
            P = self._P.copy(); P.data = Pv
            A = self._A.copy(); A.data = Av
            self._solver = clarabel.DefaultSolver(P, q, A, b, self._cones, self._settings)
        else:
            self._solver.update(P=Pv, q=q, A=Av, b=b)
        sol = self._solver.solve()
        self.solves += 1
        first = SolverStatus.from_clarabel(sol.status)
        status, tol_used, fallback = first, self.tol, False
        if first is not SolverStatus.SOLVED:
            # the problem is always feasible (zero forces are) and bounded (H is positive
            # definite): any other status, an infeasibility "certificate" too, is numerical.
            # A fresh solver (its own scaling: an updated one keeps the first data's) at a looser
            # tolerance; the report says so
            s2 = clarabel.DefaultSettings()     # Clarabel's own iterative refinement
            for k in ("verbose", "presolve_enable", "input_sparse_dropzeros"):
                setattr(s2, k, getattr(self._settings, k))
            s2.max_iter = max(4 * self._settings.max_iter, 200)
            s2.tol_gap_abs = s2.tol_gap_rel = s2.tol_feas = self.fallback_tol
            P = self._P.copy(); P.data = Pv
            A = self._A.copy(); A.data = Av
            sol2 = clarabel.DefaultSolver(P, q, A, b, self._cones, s2).solve()
            st2 = SolverStatus.from_clarabel(sol2.status)
            if st2.usable:
                sol, status, tol_used, fallback = sol2, st2, self.fallback_tol, True
                self.fallbacks += 1
        x = x0 + np.asarray(sol.x).reshape(self.n, NQ)
        s = np.asarray(sol.s)[self.m_eq:].reshape(self.n, 7)
        z = np.asarray(sol.z)[self.m_eq:].reshape(self.n, 7)
        scale = np.maximum(1.0, np.abs(x[:, [_aN, _BN, _CN, _BN, _BN, _CN, _CN]]))
        active = (s < 1e-5 * scale) & (z > 1e-9)
        active[np.ix_(~self.seat_on, SEAT_BOUNDS)] = False     # the seat edge's bounds do not exist there
        rep = SolverReport(status, int(sol.iterations), float(sol.solve_time), tol_used, fallback, first,
                           float(sol.obj_val))
        return QPSolution(x, rep, active)

    def matrices(self, D, B, g, *, mu_B_max: float, mu_C_max: float):
        """The full P (upper), q, A, b and cone sizes, for independent checks."""
        P = self._P.copy(); P.data = self._P_values(D, B)
        A = self._A.copy(); A.data = self._A_values(mu_B_max, mu_C_max)
        return P, np.asarray(g, float).ravel(), A, np.zeros(self.m), self.m_eq
