"""seatforce: the forces and joint torques of a seated person's body on the chair.

Three-link inverse dynamics (Hong et al., "seed 000") from segment angles,
markers or video and a footrest force plate, estimated with bands; and a
sit-to-stand model (Jamali et al., "seed 001").  Conventions:
``shared/spec/MODEL.md``; files and commands: ``shared/spec/FORMATS.md``.

The library in five lines::

    import seatforce
    trial = seatforce.load_trial("examples/thrust")      # any trial folder, lab files too
    ident = seatforce.identify(trial)                    # the constrained estimate with 95 % bands
    df = ident.to_dataframe()                            # forces.csv's columns, as a pandas DataFrame
    ident.plot("forces.png")

From arrays in memory: :meth:`Trial.from_arrays` (or ``from_dataframes``);
choices are types: :class:`Method`, :class:`Kalman`, :class:`Poly4`,
:class:`Windows`, ...; sit-to-stand: :mod:`seatforce.sts`.

Rooms (one per role): ``model`` (geometry, equations of motion, body
parameters), ``kinematics`` (smoothers), ``estimation`` (the one
:class:`~seatforce.estimation.estimator.Estimator`, the QP, the exact
solves, friction), ``readers`` (measurements in), ``writers`` (results
out), ``offline`` and ``live`` (the drivers), ``control`` (sit-to-stand
controllers), ``sim`` (trials with known truth), ``batch`` (Dask),
``cli`` (the ``seatforce`` command).  Importing ``seatforce`` is cheap: the
rest loads when first used.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import TrialError
from .quantities import KINEMATICS, QUANTITIES

if TYPE_CHECKING:
    from . import sts
    from .api import identify, load_trial, simulate, smooth
    from .estimation.options import EstimationOptions
    from .identification import Identification
    from .model.body import Body, Chair, Segment
    from .options import Butterworth, Kalman, Method, Poly4, SeatContact, Smoother, Spline, Windows
    from .report import IdentifyReport
    from .trial import Subject, Trial

_LAZY = {
    "load_trial": "api", "identify": "api", "smooth": "api", "simulate": "api",
    "Trial": "trial", "Subject": "trial", "Identification": "identification", "IdentifyReport": "report",
    "Body": "model.body", "Chair": "model.body", "Segment": "model.body",
    "Method": "options", "SeatContact": "options", "Kalman": "options", "Poly4": "options",
    "Butterworth": "options", "Spline": "options", "Smoother": "options", "Windows": "options",
    "EstimationOptions": "estimation.options",
}

__all__ = ["__version__", "QUANTITIES", "KINEMATICS", "TrialError", "sts",
           "load_trial", "identify", "smooth", "simulate", "Trial", "Subject", "Identification", "IdentifyReport",
           "Body", "Chair", "Segment", "Method", "SeatContact", "Kalman", "Poly4", "Butterworth", "Spline",
           "Smoother", "Windows", "EstimationOptions"]


def __getattr__(name: str) -> Any:
    """The public names, imported when first used (``import seatforce`` stays fast)."""
    if name == "sts":
        return importlib.import_module(".sts", __name__)
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'seatforce' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
