"""The names used everywhere: the twelve unknowns of seed 000, eq. (1), and
forces.csv's kinematic columns (a leaf module: it imports nothing)."""

QUANTITIES = ("F_aN", "F_aT", "F_kx", "F_ky", "F_hx", "F_hy",
              "F_BN", "F_BT", "F_CN", "F_CT", "tau_k", "tau_h")
"""The twelve unknowns of seed 000, eq. (1), in the order used everywhere."""

KINEMATICS = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3",
              "ddtheta1", "ddtheta2", "ddtheta3")
"""Kinematic columns of forces.csv (rad, rad/s, rad/s^2)."""
