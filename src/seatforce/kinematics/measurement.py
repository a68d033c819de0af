"""Measurement models of the smoother: what the camera sees as a function of
the chain's independent coordinates q (theta1; with the seat contact off
theta1 and theta2)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import dependent_angles


@dataclass(frozen=True)
class _ChainMeasurement:
    """What every measurement model shares: the body, the chair, and whether
    the chain closes at the seat edge (one degree of freedom) or not (two)."""

    body: Body
    chair: Chair
    seat_on: bool = True

    @property
    def dof(self) -> int:
        return 1 if self.seat_on else 2

    def physical_range(self, near):
        """(lo, hi) of theta1 where the chain closes physically, nearest the
        posture ``near`` (rad); None with the seat contact off (two degrees of
        freedom: the thigh is free) or when it closes nowhere."""
        if not self.seat_on or not np.isfinite(near):
            return None
        from ..model.chain import physical_range
        return physical_range(self.body, self.chair, float(near))

    def coupling(self, q):
        """Process-noise mixing of the degrees of freedom at postures q (n, d):
        (n, d, d).  With the seat contact off, theta2 moves as the closed
        chain's theta2 plus a lift, d theta2 = J_c d theta1 + d lift, with
        J_c = d theta2/d theta1 of the closed chain at that theta1; the driving
        noises of theta1 and of the lift are independent."""
        q = np.atleast_2d(q)
        n = q.shape[0]
        L = np.broadcast_to(np.eye(self.dof), (n, self.dof, self.dof)).copy()
        if not self.seat_on:
            from ..model.chain import dependent_angles
            _, J = dependent_angles(q[:, :1], self.body, self.chair)
            Jc = J[:, 1, 0]
            L[:, 1, 0] = np.where(np.isfinite(Jc), Jc, 0.0)
        return L


@dataclass(frozen=True)
class AngleMeasurement(_ChainMeasurement):
    """Measured segment angles (any subset of theta1..3, ``columns``) through
    the closed chain.  Angle residuals are wrapped to (-pi, pi]."""

    columns: tuple[int, ...] = (0, 1, 2)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"theta{k + 1}" for k in self.columns)

    def __call__(self, q):
        """h(q): (n, m) and its Jacobian (n, m, d)."""
        th, J = dependent_angles(q, self.body, self.chair, seat_on=self.seat_on)
        return th[:, self.columns], J[:, self.columns, :]

    def residual(self, y, hq):
        return np.angle(np.exp(1j * (y - hq)))

    def initial(self, y, sd=None):
        """q sample by sample: theta1 (and theta2) where measured, else theta1
        from the one measured angle through the chain (its branch chosen over
        the whole series, misfits scaled by the noise sd (m,), rad)."""
        from ..model.chain import independent_from_angle
        cols = list(self.columns)
        q = np.full((y.shape[0], self.dof), np.nan)
        if 0 in cols:
            q[:, 0] = y[:, cols.index(0)]
        else:
            kw = {} if sd is None else {"sd": float(np.asarray(sd, float).ravel()[0])}
            q[:, 0] = independent_from_angle(y[:, 0], cols[0], self.body, self.chair, **kw)
        if self.dof == 2:
            q[:, 1] = y[:, cols.index(1)]
        return q


@dataclass(frozen=True)
class MarkerMeasurement(_ChainMeasurement):
    """Knee, hip and shoulder positions in the chair frame (m):
    K = A + L1 u1, H = K + L2 u2, S = H + L3 u3 (FORMATS.md: theta from markers)."""

    names = ("knee_x", "knee_y", "hip_x", "hip_y", "shoulder_x", "shoulder_y")
    columns = (0, 1, 2)

    def __call__(self, q):
        """h(q): (n, 6) knee, hip, shoulder (x, y) and the Jacobian (n, 6, d).

        The closed chain written out for the points and their first
        derivatives only (MODEL.md's closure: theta2 = atan2(-K_y, -K_x) with
        the seat contact on, theta3 = atan2(C - H)); the same numbers as
        :func:`seatforce.model.chain.dependent_angles` at a sixth of the cost
        (the smoother calls it a dozen times per live window)."""
        q = np.atleast_2d(np.asarray(q, float))
        n, d = q.shape
        L1, L2, L3 = (float(v) for v in self.body.L)
        h, (c1, s1, c2, s2, c3, s3, Kx, Ky, Px, Py) = self._points(q)
        J = np.empty((n, 6, d))
        r2K, r2P = Kx * Kx + Ky * Ky, Px * Px + Py * Py
        for j in range(d):
            d1 = 1.0 if j == 0 else 0.0                  # d theta1 / d q_j
            dKx, dKy = L1 * -s1 * d1, L1 * c1 * d1
            # d theta2 / d q_j: (K x dK) / |K|^2 closed at B; else q_2 itself
            d2 = (Kx * dKy - Ky * dKx) / r2K if self.seat_on else (1.0 if j == 1 else 0.0)
            # (P x dP) / |P|^2 with dP = -dH (products grouped as chain_state groups them: the same bits)
            d3 = (Px * -(dKy + L2 * d2 * c2) + Py * (dKx + L2 * d2 * -s2)) / r2P
            Jj = J[:, :, j]
            Jj[:, 0], Jj[:, 1] = dKx, dKy
            Jj[:, 2], Jj[:, 3] = dKx + L2 * -s2 * d2, dKy + L2 * c2 * d2
            Jj[:, 4], Jj[:, 5] = Jj[:, 2] + L3 * -s3 * d3, Jj[:, 3] + L3 * c3 * d3
        return h, J

    def points(self, q):
        """h(q) alone (n, 6): the same numbers as ``self(q)[0]``, without the Jacobian."""
        return self._points(np.atleast_2d(np.asarray(q, float)))[0]

    def _points(self, q):
        """The markers (n, 6) and the cosines, sines and vectors the Jacobian reuses."""
        L1, L2, L3 = (float(v) for v in self.body.L)
        (Ax, Ay), (Cx, Cy) = self.chair.A, self.chair.C
        c1, s1 = np.cos(q[:, 0]), np.sin(q[:, 0])
        Kx, Ky = Ax + L1 * c1, Ay + L1 * s1
        th2 = np.arctan2(-Ky, -Kx) if self.seat_on else q[:, 1]
        c2, s2 = np.cos(th2), np.sin(th2)
        Hx, Hy = Kx + L2 * c2, Ky + L2 * s2
        Px, Py = Cx - Hx, Cy - Hy
        th3 = np.arctan2(Py, Px)
        c3, s3 = np.cos(th3), np.sin(th3)
        h = np.empty((q.shape[0], 6))
        h[:, 0], h[:, 1], h[:, 2], h[:, 3], h[:, 4], h[:, 5] = Kx, Ky, Hx, Hy, Hx + L3 * c3, Hy + L3 * s3
        return h, (c1, s1, c2, s2, c3, s3, Kx, Ky, Px, Py)

    def residual(self, y, hq):
        return y - hq

    def initial(self, y, sd=None):
        """theta1 = ankle -> knee, theta2 = knee -> hip, sample by sample."""
        A = self.chair.A
        q = np.full((y.shape[0], self.dof), np.nan)
        q[:, 0] = np.arctan2(y[:, 1] - A[1], y[:, 0] - A[0])
        if self.dof == 2:
            q[:, 1] = np.arctan2(y[:, 3] - y[:, 1], y[:, 2] - y[:, 0])
        return q


@dataclass(frozen=True)
class DirectMeasurement:
    """Each degree of freedom measured directly (the sit-to-stand angles
    phi1..3, or marker coordinates smoothed one by one): h(q) = q."""

    names: tuple[str, ...]
    angles: bool = True

    @property
    def dof(self) -> int:
        return len(self.names)

    @property
    def columns(self):
        return tuple(range(self.dof))

    def __call__(self, q):
        q = np.atleast_2d(q)
        J = np.broadcast_to(np.eye(self.dof), (q.shape[0], self.dof, self.dof))
        return q.copy(), np.array(J)

    def residual(self, y, hq):
        return np.angle(np.exp(1j * (y - hq))) if self.angles else y - hq

    def initial(self, y, sd=None):
        return np.array(y, float)
