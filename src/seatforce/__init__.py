"""seatforce: forces and joint torques of a seated person's body on the chair.

Three-link inverse dynamics (Hong et al., "seed 000") from segment angles or
markers and a footrest force plate; a sit-to-stand model (Jamali et al.,
"seed 001").  Conventions: ``shared/spec/MODEL.md``; files and commands:
``shared/spec/FORMATS.md``.

Layout (one room per role):

- ``seatforce.model``: geometry, closed chain, equations of motion, body parameters
- ``seatforce.kinematics``: smoothing of angles into rates and accelerations
- ``seatforce.estimation``: the paper's exact solves (and later the QP)
- ``seatforce.readers``: trial files and validation (measurements in)
- ``seatforce.writers``: forces.csv, reports, lab and OpenSim files (results out)
- ``seatforce.sim``: synthetic trials with known truth
- ``seatforce.pipeline``: identify a trial (ties the rooms together)
- ``seatforce.plot``: figures
- ``seatforce.cli``: the ``seatforce`` command
"""

from ._version import __version__
from .quantities import KINEMATICS, QUANTITIES

__all__ = ["KINEMATICS", "QUANTITIES", "__version__"]
