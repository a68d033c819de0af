"""Synthetic trials with known truth (for tests, notebooks and benchmarks)."""
from .simulate import SimOptions, SimTrial, simulate, write_trial, DEFAULT_BODY, DEFAULT_CHAIR

__all__ = ["SimOptions", "SimTrial", "simulate", "write_trial", "DEFAULT_BODY", "DEFAULT_CHAIR"]
