"""seatforce: forces and joint torques of a seated person's body on the chair.

Three-link inverse dynamics (Hong et al., "seed 000") from segment angles or
markers and a footrest force plate; a sit-to-stand model (Jamali et al.,
"seed 001").  Conventions: ``shared/spec/MODEL.md``; files and commands:
``shared/spec/FORMATS.md``.

Layout (one room per role):

- ``seatforce.model``: geometry, closed chain, equations of motion, body parameters
- ``seatforce.kinematics``: smoothing of angles into rates and accelerations
- ``seatforce.estimation``: the paper's exact solves (and later the QP)
- ``seatforce.io``: trial files, validation, outputs
- ``seatforce.sim``: synthetic trials with known truth
- ``seatforce.pipeline``: identify a trial (ties the rooms together)
- ``seatforce.plot``: figures
- ``seatforce.cli``: the ``seatforce`` command
"""

__version__ = "0.1.0"

QUANTITIES = ("F_aN", "F_aT", "F_kx", "F_ky", "F_hx", "F_hy",
              "F_BN", "F_BT", "F_CN", "F_CT", "tau_k", "tau_h")
"""The twelve unknowns of seed 000, eq. (1), in the order used everywhere."""

KINEMATICS = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3",
              "ddtheta1", "ddtheta2", "ddtheta3")
"""Kinematic columns of forces.csv (rad, rad/s, rad/s^2)."""
