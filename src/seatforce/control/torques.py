"""Joint torques of a measured sit-to-stand, with 95 % bands.

The angles are smoothed by the project's Kalman smoother (one white-jerk
degree of freedom per angle, noise by maximum likelihood unless trial.toml
fixes it), the torques follow from the corrected equations (5)-(7), and the
bands carry the smoother's covariance (calibrated as for the seated model,
:data:`seatforce.estimation.constrained.EstimationOptions.kin_var_scale`) and
the body parameters' uncertainty (masses, inertias, CoM positions).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..estimation.constrained import Z95, EstimationOptions, body_perturbations
from ..kinematics.derived import fd_jacobian
from ..kinematics.kalman import smooth_chain
from ..kinematics.measurement import DirectMeasurement
from ..model.sts import StsBody, inverse_dynamics, min_torque_support


@dataclass(frozen=True)
class StsTorques:
    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    T: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    f: np.ndarray | None
    report: dict = field(default_factory=dict)


def _torques(phi, dphi, ddphi, body: StsBody, support, r):
    if support is None:
        return inverse_dynamics(phi, dphi, ddphi, body), None
    return min_torque_support(phi, dphi, ddphi, body, support, r)[::-1]


def torques_with_bands(t, y, body: StsBody, *, angle_sd=None, support=None, r=(1.0, 1.0, 1.0),
                       opts: EstimationOptions = EstimationOptions()) -> StsTorques:
    """Smooth the angles y (n, 3) and compute T1..T3 with central 95 % bands."""
    est = smooth_chain(t, y, DirectMeasurement(("phi1", "phi2", "phi3")), meas_sd=angle_sd)
    phi, dphi, ddphi = est.q, est.dq, est.ddq
    T, f = _torques(phi, dphi, ddphi, body, support, r)
    # linearised propagation of the smoother's covariance: dT/d(phi, dphi, ddphi)
    J = fd_jacobian(lambda a, b, c: _torques(a, b, c, body, support, r)[0], phi, dphi, ddphi)
    var = np.einsum("nij,njk,nik->ni", J, est.cov * opts.kin_var_scale, J)
    contrib = {"kinematics": var.copy()}
    for name, key, sd in body_perturbations(opts):
        dT = _torques(phi, dphi, ddphi, body.scaled(**{key: 1 + sd}), support, r)[0] - T
        contrib[name] = dT**2
        var = var + dT**2
    sd = np.sqrt(var)
    total = sum(v.sum() for v in contrib.values())
    report = {"meas_sd_deg": float(np.degrees(np.median(est.meas_sd))),
              "meas_sd_from": "; ".join(sorted(set(est.meas_sd_source))), "q_c": [float(v) for v in est.q_c],
              "rejected_glitches": int(est.rejected.sum()), "missing": int(est.missing.any(1).sum()),
              "band_share": {k: float(v.sum() / total) for k, v in contrib.items()}}
    return StsTorques(t, phi, dphi, ddphi, T, T - Z95 * sd, T + Z95 * sd, f, report)
