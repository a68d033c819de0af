"""Force estimation: the paper's exact solves (G1, G2)."""
from .exact import ExactResult, solve_exact, solve_tied

__all__ = ["ExactResult", "solve_exact", "solve_tied"]
