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

    def initial(self, y):
        """q sample by sample: theta1 (and theta2) where measured, else theta1
        from the one measured angle through the chain."""
        from ..model.chain import independent_from_angle
        cols = list(self.columns)
        q = np.full((y.shape[0], self.dof), np.nan)
        if 0 in cols:
            q[:, 0] = y[:, cols.index(0)]
        else:
            q[:, 0] = independent_from_angle(y[:, 0], cols[0], self.body, self.chair)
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
        th, J = dependent_angles(q, self.body, self.chair, seat_on=self.seat_on)
        L = self.body.L
        u = np.stack([np.cos(th), np.sin(th)], -1)          # (n, 3, 2)
        up = np.stack([-np.sin(th), np.cos(th)], -1)
        K = self.chair.A + L[0] * u[:, 0]
        H = K + L[1] * u[:, 1]
        S = H + L[2] * u[:, 2]
        # d(point)/dq = sum_i L_i up_i dtheta_i/dq
        dK = L[0] * up[:, 0, :, None] * J[:, None, 0, :]
        dH = dK + L[1] * up[:, 1, :, None] * J[:, None, 1, :]
        dS = dH + L[2] * up[:, 2, :, None] * J[:, None, 2, :]
        return np.concatenate([K, H, S], 1), np.concatenate([dK, dH, dS], 1)

    def residual(self, y, hq):
        return y - hq

    def initial(self, y):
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

    def initial(self, y):
        return np.array(y, float)
