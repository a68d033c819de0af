"""Synthetic trials with known truth (for tests, notebooks and benchmarks).

``simulate`` solves the model's own equations; ``simulate_mujoco`` (the
``[sim]`` extra) makes the same trials in an independent physics engine.
"""
from .simulate import SimOptions, SimTrial, simulate, write_trial, DEFAULT_BODY, DEFAULT_CHAIR
from .engine import EngineOptions, simulate_mujoco
from .mujoco_rig import ContactParams

__all__ = ["SimOptions", "SimTrial", "simulate", "write_trial", "DEFAULT_BODY", "DEFAULT_CHAIR",
           "EngineOptions", "ContactParams", "simulate_mujoco"]
