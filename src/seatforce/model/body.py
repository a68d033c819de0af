"""Body segments and chair geometry (MODEL.md section 1)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segment:
    """One rigid segment.

    Attributes
    ----------
    mass_kg : float
        Mass m_i (kg).
    length_m : float
        Length L_i from the lower joint to the upper one (m).
    com_m : float
        Distance l_i of the centre of mass from the lower joint (m).
    inertia_kgm2 : float
        Moment of inertia I_i about the centre of mass, sagittal plane (kg m^2).
    """

    mass_kg: float
    length_m: float
    com_m: float
    inertia_kgm2: float


@dataclass(frozen=True)
class Body:
    """Shank (both legs), thigh (both legs) and torso (head, arms, trunk)."""

    shank: Segment
    thigh: Segment
    torso: Segment

    @property
    def segments(self) -> tuple[Segment, Segment, Segment]:
        return (self.shank, self.thigh, self.torso)

    @property
    def m(self) -> np.ndarray:
        """Masses, shape (3,), kg."""
        return np.array([s.mass_kg for s in self.segments])

    @property
    def L(self) -> np.ndarray:
        """Lengths, shape (3,), m."""
        return np.array([s.length_m for s in self.segments])

    @property
    def l(self) -> np.ndarray:  # noqa: E743 - the paper's symbol
        """Centre-of-mass distances from the lower joint, shape (3,), m."""
        return np.array([s.com_m for s in self.segments])

    @property
    def I(self) -> np.ndarray:  # noqa: E743 - the paper's symbol
        """Moments of inertia about the centres of mass, shape (3,), kg m^2."""
        return np.array([s.inertia_kgm2 for s in self.segments])

    def scaled(self, *, mass: float = 1.0, inertia: float = 1.0, com: float = 1.0) -> "Body":
        """A body with masses, inertias and CoM distances multiplied by factors."""
        return Body(*(Segment(s.mass_kg * mass, s.length_m, s.com_m * com,
                              s.inertia_kgm2 * inertia) for s in self.segments))


@dataclass(frozen=True)
class Chair:
    """Chair geometry and contact friction (seed 000, Fig. 2; FORMATS.md [chair]).

    Lengths in metres, angles in radians.  Origin at B, the seat bottom's front
    edge; +x from the footrest towards the seat back, +y up.
    """

    D1: float
    D2: float
    L_alpha: float
    L_beta: float
    L_gamma: float
    seat_back: float
    footrest: float
    mu_B: float
    mu_C: float
    mu_sd: float = 0.0

    @property
    def A(self) -> np.ndarray:
        """Ankle pin A = (-D1, -(L_alpha - D2)), shape (2,)."""
        return np.array([-self.D1, -(self.L_alpha - self.D2)])

    @property
    def C(self) -> np.ndarray:
        """Seat-back edge C = (L_beta + L_gamma cos th_r, L_gamma sin th_r), shape (2,)."""
        return np.array([self.L_beta + self.L_gamma * np.cos(self.seat_back),
                         self.L_gamma * np.sin(self.seat_back)])

    def with_mu(self, mu_B: float, mu_C: float) -> "Chair":
        from dataclasses import replace
        return replace(self, mu_B=mu_B, mu_C=mu_C)
