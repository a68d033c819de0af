"""Sit-to-stand (seed 001): inverse dynamics with bands, the paper's
Q-learning controller, and a trajectory-optimisation reference."""
