"""The constrained estimate's modelling choices (``docs/estimation.md``)."""
from __future__ import annotations

from dataclasses import dataclass

from ..model.dynamics import V_SLIP


@dataclass(frozen=True)
class EstimationOptions:
    """Modelling choices of the constrained estimate (units in brackets).

    sd_slide : friction ratio's frame-to-frame scatter about Coulomb's law while sliding [-]
    stick_fraction : sd of the friction ratio while sticking, as a fraction of mu [-]
        (0.3: static friction within about +-0.6 of its Coulomb limit at 2 sigma)
    eom_floor_N, eom_floor_Nm : model error of the equations of motion [N], [N m]
    rate_sd_N, rate_sd_Nm : random-walk prior on the quantities' change [N/sqrt(s)], [N m/sqrt(s)]
    mass_sd, inertia_sd, com_sd : relative 1-sigma uncertainty of the body parameters [-]
        (the defaults are for segments given explicitly; :func:`body_uncertainty`
        gives the larger ones of the de Leva regressions)
    mu_bound_sds : the Coulomb bound is mu + this many mu_sd [-]
    """

    sd_slide: float = 0.02
    stick_fraction: float = 0.3
    eom_floor_N: float = 0.5
    eom_floor_Nm: float = 0.05
    rate_sd_N: float = 3000.0
    rate_sd_Nm: float = 300.0
    mass_sd: float = 0.01
    inertia_sd: float = 0.03
    com_sd: float = 0.01
    mu_bound_sds: float = 2.0
    v_slip: float = V_SLIP
    normal_scale_floor_N: float = 20.0
    kin_var_scale: float = 0.35
    """Variance factor on the smoother's covariance: the white-jerk model treats
    the acceleration as a random walk and overstates the acceleration
    uncertainty of smooth human motion (sd x 0.6 here; docs/estimation.md)."""
    estimate_mu: str = "auto"
    """Estimate mu_B, mu_C from the data: "auto" (where two or more quantities
    are measured: from F_aN alone they are not identifiable), "on" or "off"."""
    mu_model: str = "separate"
    """"separate": mu_B and mu_C each with its own prior; "offset": one
    per-session offset added to both (trial.toml's values + delta, delta ~ N(0, mu_sd^2))."""
    mu_min_information: float = 0.25
    """A coefficient counts as identified when the data's information about it
    is at least this fraction of the prior's (posterior sd <= 0.89 prior sd)."""
    mu_max_iter: int = 12
    mu_tol: float = 1e-4
    mu_method: str = "gauss-newton"
    """"gauss-newton" on the profile posterior (the default), or "alternating"
    (forces with mu fixed, then mu with the forces fixed; for comparison only)."""


def body_perturbations(opts: EstimationOptions):
    """(name, Body.scaled keyword, relative sd) of each systematic body parameter with sd > 0."""
    return [(n, k, sd) for n, k, sd in (("masses", "mass", opts.mass_sd), ("inertias", "inertia", opts.inertia_sd),
                                        ("centres of mass", "com", opts.com_sd)) if sd > 0]


def body_uncertainty(body_from: str) -> dict:
    """Relative 1-sigma body-parameter uncertainties: small for segments given
    explicitly, those of the de Leva (1996) regressions for [subject]."""
    if body_from == "segments":
        return {}
    return {"mass_sd": 0.05, "inertia_sd": 0.10, "com_sd": 0.03}
