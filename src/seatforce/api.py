"""The library's face: what ``seatforce`` offers at the top of the package.

Everything the command line does is available in memory here; the command
line is a thin layer over these functions (FORMATS.md, "Added in the third
round").

>>> import seatforce
>>> trial = seatforce.simulate(kind="thrust", seed=1, duration=2.0)
>>> ident = seatforce.identify(trial)
>>> df = ident.to_dataframe()
>>> list(df.columns[:3]), len(df) == trial.measurements.output_rows().size
(['time', 'F_aN', 'F_aT'], True)
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .estimation.options import EstimationOptions
from .identification import Identification
from .kinematics.channels import SmoothedChannels
from .options import Kalman, Method, Smoother, Windows
from .trial import Trial, load_trial as _load_trial

__all__ = ["load_trial", "identify", "smooth", "simulate"]


def load_trial(path: str | Path, *, progress: bool = False) -> Trial:
    """Read and validate a trial folder of any format: trial.toml with CSV
    files, a video and a CAN log, or a C3D / TRC+MOT lab recording
    (FORMATS.md; docs/lab.md).  A video is tracked and a CAN log decoded here.

    Raises :class:`seatforce.TrialError` (one line naming the file, the row or
    key and the problem) for anything malformed.
    """
    return _load_trial(path, progress=progress)


def identify(trial: Trial, *, method: Method | str = Method.QP, smoother: Smoother | str = Kalman(),
             bands: bool = True, window: Windows | None = None, client: Any = None,
             options: EstimationOptions | None = None, use_all_angles: bool = True) -> Identification:
    """The forces and joint torques of a trial, with 95 % bands.

    Parameters
    ----------
    trial : from :func:`load_trial`, :meth:`seatforce.Trial.from_arrays` or :func:`simulate`.
    method : ``Method.QP`` (default: the constrained estimate) or ``Method.EXACT``
        (the paper's G1/G2 solve); the words "qp", "exact" too.
    smoother : ``Kalman()`` (default), ``Poly4()`` (the paper's), or the
        comparisons ``Butterworth(cutoff_hz)`` and ``Spline()``; their words
        ("kalman", "poly4", "butter:6", "spline") too.
    bands : compute the 95 % bands (QP only).
    window : cut a long recording into windows (:class:`seatforce.Windows`);
        None: automatic (windows of 5000 frames above 20 000 frames).
    client : a ``dask.distributed.Client`` to solve the windows on.
    options : the constrained estimate's modelling choices.
    use_all_angles : with three measured angles and a per-angle smoother, use
        them all (the paper's case 1); False drives the chain from one (case 2).

    Returns
    -------
    Identification : ``.to_dataframe()`` (forces.csv's columns), ``.forces``,
        ``.bands``, ``.kinematics`` (labelled, with units), ``.report``, ``.plot()``.
    """
    from .offline import identify as _identify
    ident = _identify(trial, method=method, smoother=smoother, bands=bands, window=window, client=client,
                      options=options, use_all_angles=use_all_angles)
    return replace(ident, report=replace(ident.report, timings_s={"read": trial.read_s,
                                                                  **(ident.report.timings_s or {})}))


def smooth(time: ArrayLike, data: Mapping[str, ArrayLike] | ArrayLike, *, names: Sequence[str] | None = None,
           noise_sd: float | Mapping[str, float] | None = None) -> SmoothedChannels:
    """The default smoother on any channels (``seatforce smooth``'s core):
    values, rates and accelerations with 95 % bands.

    time : (n,) s, strictly increasing; data : {name: (n,)} or (n, m) with
    ``names``; NaN = missing; noise_sd : one sd for all channels or {name: sd}
    (their units); the others are estimated from the data.  ``.to_dataframe()``
    gives the columns ``seatforce smooth`` writes.
    """
    from .errors import TrialError
    from .kinematics.channels import smooth_channels
    from .readers.csv import check_time
    t = np.asarray(time, float)
    check_time(t, "smooth: time", first=0, unit="sample")
    if isinstance(data, Mapping):
        names = tuple(str(k) for k in data)
        y = np.stack([np.asarray(data[k], float) for k in data], 1)
    else:
        y = np.asarray(data, float).reshape(t.size, -1)
        names = tuple(names) if names is not None else tuple(f"y{k}" for k in range(y.shape[1]))
    sd: Any = noise_sd
    if isinstance(noise_sd, Mapping):
        sd = np.array([float(noise_sd.get(nm, np.nan)) for nm in names])
    try:
        return smooth_channels(t, y, names, noise_sd=sd, fixed_label="given")
    except ValueError as exc:
        raise TrialError("smooth", str(exc)) from None


def simulate(options: Any = None, /, **fields: Any) -> Trial:
    """A simulated trial with known truth, in memory (``seatforce simulate``'s
    trial, without the files): ``options`` a :class:`seatforce.sim.SimOptions`,
    or its fields as keywords (``kind="thrust"``, ``seed=1``, ``markers=True``,
    ``measure=("F_aT",)``, ...).  The truth is ``trial.truth`` (truth.csv's columns).
    """
    from .sim import SimOptions
    from .sim.simulate import simulate as _simulate, sim_to_trial
    opts = replace(options or SimOptions(), **fields)
    trial: Trial = sim_to_trial(_simulate(opts))
    return trial
