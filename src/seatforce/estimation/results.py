"""Typed results of the force estimators (what each stage hands the next).

Everything here is a frozen dataclass or an enum: the command line, batch,
plots and files format these objects; nothing reads a result by string key.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class SolverStatus(str, enum.Enum):
    """Outcome of one QP solve, mapped explicitly from Clarabel's status."""

    SOLVED = "solved"
    ALMOST_SOLVED = "almost_solved"
    MAX_ITERATIONS = "max_iterations"
    MAX_TIME = "max_time"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    ALMOST_PRIMAL_INFEASIBLE = "almost_primal_infeasible"
    ALMOST_DUAL_INFEASIBLE = "almost_dual_infeasible"
    NUMERICAL_ERROR = "numerical_error"
    INSUFFICIENT_PROGRESS = "insufficient_progress"
    CALLBACK_TERMINATED = "callback_terminated"
    UNSOLVED = "unsolved"

    @property
    def usable(self) -> bool:
        """Whether the solution may be used (at full or reduced accuracy)."""
        return self in (SolverStatus.SOLVED, SolverStatus.ALMOST_SOLVED)

    @classmethod
    def from_clarabel(cls, status) -> "SolverStatus":
        """Clarabel's ``SolverStatus`` -> ours, name by name (an unknown one is UNSOLVED)."""
        import clarabel
        S = clarabel.SolverStatus
        table = {
            S.Solved: cls.SOLVED, S.AlmostSolved: cls.ALMOST_SOLVED, S.MaxIterations: cls.MAX_ITERATIONS,
            S.MaxTime: cls.MAX_TIME, S.PrimalInfeasible: cls.PRIMAL_INFEASIBLE,
            S.DualInfeasible: cls.DUAL_INFEASIBLE, S.AlmostPrimalInfeasible: cls.ALMOST_PRIMAL_INFEASIBLE,
            S.AlmostDualInfeasible: cls.ALMOST_DUAL_INFEASIBLE, S.NumericalError: cls.NUMERICAL_ERROR,
            S.InsufficientProgress: cls.INSUFFICIENT_PROGRESS, S.CallbackTerminated: cls.CALLBACK_TERMINATED,
            S.Unsolved: cls.UNSOLVED,
        }
        return table.get(status, cls.UNSOLVED)


@dataclass(frozen=True)
class SolverReport:
    """How a QP solve went.

    status : of the solve whose solution is used; iterations; solve_time_s
    (the solver's own figure, s); tolerance : the gap/feasibility tolerance
    it met (1e-9, or the looser 1e-7 after a fallback); fallback : whether the
    first solve failed and a fresh solver at the looser tolerance was used;
    first_status : the first solve's status; objective : optimal cost.
    """

    status: SolverStatus
    iterations: int
    solve_time_s: float
    tolerance: float
    fallback: bool
    first_status: SolverStatus
    objective: float = float("nan")

    @property
    def usable(self) -> bool:
        return self.status.usable

    def describe(self) -> str:
        s = f"{self.status.value}, {self.iterations} iterations, {self.solve_time_s:.2f} s, tolerance {self.tolerance:g}"
        if self.fallback:
            s += f" after a fallback (first solve {self.first_status.value})"
        return s


BOUND_NAMES = ("F_aN>=0", "F_BN>=0", "F_CN>=0", "F_BT<=muF_BN", "-F_BT<=muF_BN", "F_CT<=muF_CN", "-F_CT<=muF_CN")
"""The QP's seven inequality bounds per frame, in the order of ``ContactDiagnostics.active``."""

SEAT_BOUNDS = (1, 3, 4)
"""Indices in BOUND_NAMES of the bounds that belong to the seat edge B (absent while the seat contact is off)."""


@dataclass(frozen=True)
class ContactDiagnostics:
    """Per frame: slip_B, slip_C : (n,) "slide+", "slide-", "stick" or "off";
    active : (n, 7) bool, which bounds of BOUND_NAMES hold with equality."""

    slip_B: np.ndarray
    slip_C: np.ndarray
    active: np.ndarray

    def slip_counts(self, which: str) -> dict[str, int]:
        lab = self.slip_B if which == "B" else self.slip_C
        keys = ("slide+", "slide-", "stick", "off") if which == "B" else ("slide+", "slide-", "stick")
        return {k: int((lab == k).sum()) for k in keys}

    def active_counts(self) -> dict[str, int]:
        return {name: int(self.active[:, j].sum()) for j, name in enumerate(BOUND_NAMES)}


@dataclass(frozen=True)
class FrictionEstimate:
    """Friction coefficients used by an estimate.

    mu_B, mu_C : values; sd_B, sd_C : their 1-sigma uncertainty; source :
    "prior" (trial.toml's mu_B, mu_C, mu_sd) or "estimated" (posterior from
    the data, at least one of them); note : why (e.g. "not identifiable from
    F_aN alone"); corr_BC : posterior correlation of mu_B and mu_C; source_B,
    source_C : "prior" or "estimated" per coefficient; iterations :
    Gauss-Newton steps with the Coulomb bounds, one QP each (0: none);
    stick_time_s : how long static friction persists while a contact sticks
    (s; 0: independent frames; ``docs/estimation.md``, "Persistence");
    stick_time_source : "estimated" (maximum likelihood over the recording),
    "given" (``EstimationOptions.stick_time_s``) or "default" (no recording
    to choose it from); log_evidence : the recording's log-evidence at each
    candidate of ``EstimationOptions.stick_time_grid_s`` (empty unless estimated).
    """

    mu_B: float
    mu_C: float
    sd_B: float
    sd_C: float
    source: str = "prior"
    note: str = ""
    corr_BC: float = 0.0
    source_B: str = "prior"
    source_C: str = "prior"
    iterations: int = 0
    stick_time_s: float = 0.0
    stick_time_source: str = "given"
    log_evidence: tuple[float, ...] = ()

    def covariance(self) -> np.ndarray:
        """(2, 2) covariance of (mu_B, mu_C)."""
        c = self.corr_BC * self.sd_B * self.sd_C
        return np.array([[self.sd_B**2, c], [c, self.sd_C**2]])

    def cholesky(self) -> np.ndarray:
        """Lower L with L L^T = covariance(), also where it is singular (one shared offset:
        correlation 1): columns are mu_B's sd with its correlated share of mu_C, then mu_C's rest."""
        r = self.corr_BC
        return np.array([[self.sd_B, 0.0], [r * self.sd_C, self.sd_C * np.sqrt(max(1.0 - r * r, 0.0))]])


@dataclass(frozen=True)
class ForceEstimate:
    """The twelve quantities over a span of frames (seatforce.QUANTITIES order).

    t : (n,) s; x : (n, 12); lo, hi : (n, 12) central 95 % bands or None;
    sd : (n, 12) or None; contributions : {source: (n, 12) variance} of the
    band; solver : SolverReport (None for the exact solve); contacts :
    ContactDiagnostics (None for the exact solve); friction : coefficients used.
    """

    t: np.ndarray
    x: np.ndarray
    lo: np.ndarray | None
    hi: np.ndarray | None
    sd: np.ndarray | None
    solver: SolverReport | None
    contacts: ContactDiagnostics | None
    friction: FrictionEstimate
    contributions: dict = field(default_factory=dict)

    def band_share(self) -> dict[str, float]:
        """Share of the total band variance by source (sums to 1)."""
        tot = sum(float(np.sum(v)) for v in self.contributions.values())
        return {k: float(np.sum(v)) / tot for k, v in self.contributions.items()} if tot > 0 else {}
