"""torques.csv and the report of ``sts torques`` (FORMATS.md, "Sit-to-stand trials")."""
from __future__ import annotations

import numpy as np

from ..readers.sts import StsTrial


def torques_columns(trial: StsTrial, tq, an) -> dict[str, np.ndarray]:
    """Columns of ``sts torques`` output: time, T1..T3 and their bands on every
    angle row (FORMATS.md; while seated they are the free model's torques,
    which ignore the seat: ``standing`` says which rows the cost J and mean |T|
    cover), support_N (with a support), the smoothed
    angles, rates and accelerations, the ground reaction force and centre of
    pressure the model implies, the feet plate's measured ones beside them,
    and ``standing`` (1 in the analysed phase, else 0)."""
    ph = an.phase
    cols = {"time": trial.angles.time}
    for k in range(3):
        cols[f"T{k + 1}"] = tq.T[:, k]
    for k in range(3):
        cols[f"T{k + 1}_lo"] = tq.lo[:, k]
        cols[f"T{k + 1}_hi"] = tq.hi[:, k]
    if tq.f is not None:
        cols["support_N"] = tq.f
    for name, arr in (("phi", tq.phi), ("dphi", tq.dphi), ("ddphi", tq.ddphi)):
        for k in range(3):
            cols[f"{name}{k + 1}"] = arr[:, k]
    cols["GRF_x"], cols["GRF_y"], cols["COP_x"] = an.grf[:, 0], an.grf[:, 1], an.cop_x
    if an.grf_measured is not None:
        cols["GRF_x_measured"], cols["GRF_y_measured"] = an.grf_measured[:, 0], an.grf_measured[:, 1]
        if an.cop_measured is not None:
            cols["COP_x_measured"] = an.cop_measured
    cols["standing"] = ph.astype(float)
    return cols


def torques_report(trial: StsTrial, tq, an, *, whole_trial: bool):
    """The facts of an ``sts torques`` run as a typed report (``--report``)."""
    from .._version import __version__

    from ..report import ChannelNoise, KinematicsReport, StsTorquesReport
    rep = tq.report
    kin = KinematicsReport(
        smoother="kalman", source="markers" if getattr(trial, "lab", None) is not None else "angles",
        channels=tuple(ChannelNoise(c, float(v), "deg", str(src))
                       for c, v, src in zip(rep.get("channels", ("phi1", "phi2", "phi3")),
                                            np.broadcast_to(rep.get("meas_sd_deg_channels", rep["meas_sd_deg"]), (3,)),
                                            np.broadcast_to(np.asarray(rep.get("meas_sd_sources", rep["meas_sd_from"]),
                                                                       dtype=object), (3,)))),
        missing=int(rep["missing"]), rejected=int(rep["rejected_glitches"]),
        process_density=tuple(float(v) for v in rep["q_c"]), order=3)
    plates = {k: int(v) for k, v in an.report.items() if k.endswith(("_missing", "_samples"))} or None
    return StsTorquesReport(trial.name, int(tq.t.size), int(an.phase.sum()), bool(whole_trial),
                            an.seat_off, an.seat_off_from, kin, float(an.measured.J),
                            float(an.measured.mean_abs_T), an.residual, plates, rep.get("band_share"),
                            tuple(trial.warnings), __version__,
                            tuple(getattr(trial.lab, "events", ()) or ()) if trial.lab is not None else ())
