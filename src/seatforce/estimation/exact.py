"""The paper's exact solves: seed 000, eqs. (5) and (6).

Eq. (1) has nine rows in twelve quantities.  Two friction ties (eq. (2))
and one more piece of information make it square:

- G2 (seat contact on): the measured footrest force F_aN;
- G1 (seat contact off): F_BN = F_BT = 0, and F_aN is estimated (the measured
  one, if any, is only compared).

The 12 x 12 systems (the nine rows plus the three ties) are solved sample by
sample; this is algebraically the paper's 9 x 9 G1/G2 with the tied columns
folded in.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model.dynamics import IDX


class ExactResult(NamedTuple):
    """x : (n, 12) the twelve quantities (NaN where a sample could not be solved);
    cond : (n,) condition numbers of the square systems; method : "G1" or "G2"."""

    x: np.ndarray
    cond: np.ndarray
    method: str


def solve_tied(M, rhs, *, c_B, c_C, known: dict) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (1) with the two friction ties and one known quantity, sample by sample.

    Parameters
    ----------
    M, rhs : (n, 9, 12), (n, 9) from :func:`seatforce.model.equations_of_motion`.
    c_B, c_C : (n,) friction ratios, F_BT = c_B F_BN, F_CT = c_C F_CN.
    known : one entry {name: (n,) values}, e.g. {"F_aN": measured} (G2) or
        {"F_BN": 0} (G1).

    Returns
    -------
    x : (n, 12), NaN where a system is singular or has missing numbers;
    cond : (n,) condition numbers.
    """
    if len(known) != 1:
        raise ValueError("exactly one known quantity makes eq. (1) square")
    (name, value), = known.items()
    n = M.shape[0]
    T = np.zeros((n, 3, 12)); t = np.zeros((n, 3))
    T[:, 0, IDX["F_BT"]] = 1.0; T[:, 0, IDX["F_BN"]] = -np.asarray(c_B)
    T[:, 1, IDX["F_CT"]] = 1.0; T[:, 1, IDX["F_CN"]] = -np.asarray(c_C)
    T[:, 2, IDX[name]] = 1.0
    t[:, 2] = value
    S = np.concatenate([M, T], axis=1)
    b = np.concatenate([rhs, t], axis=1)
    good = np.all(np.isfinite(S), axis=(1, 2)) & np.all(np.isfinite(b), axis=1)
    x = np.full((n, 12), np.nan)
    cond = np.full(n, np.inf)
    if good.any():
        cond[good] = np.linalg.cond(S[good])
        ok = good.copy()
        ok[good] = cond[good] < 1e12
        if ok.any():
            x[ok] = np.linalg.solve(S[ok], b[ok][..., None])[..., 0]
    return x, cond


def solve_exact(M, rhs, *, c_B, c_C, F_aN=None, seat_on: bool = True) -> ExactResult:
    """The paper's G2 (seat contact on, measured F_aN) or G1 (seat contact off:
    F_BN = F_BT = 0, F_aN estimated).

    Parameters
    ----------
    M, rhs : (n, 9, 12), (n, 9) equations of motion.
    c_B, c_C : (n,) friction ratios (the paper's: mu_B, mu_C).
    F_aN : (n,) measured footrest normal force (N), needed for G2.
    """
    if seat_on:
        if F_aN is None:
            raise ValueError("G2 needs the measured F_aN")
        x, cond = solve_tied(M, rhs, c_B=c_B, c_C=c_C, known={"F_aN": F_aN})
        return ExactResult(x, cond, "G2")
    x, cond = solve_tied(M, rhs, c_B=c_B, c_C=c_C, known={"F_BN": np.zeros(M.shape[0])})
    return ExactResult(x, cond, "G1")
