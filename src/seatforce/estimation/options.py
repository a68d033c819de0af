"""The constrained estimate's modelling choices (``docs/estimation.md``)."""
from __future__ import annotations

from dataclasses import dataclass

from ..model.dynamics import V_SLIP


@dataclass(frozen=True)
class EstimationOptions:
    """Modelling choices of the constrained estimate (units in brackets).

    sd_slide : friction ratio's frame-to-frame scatter about Coulomb's law while sliding [-]
    stick_fraction : sd of the friction ratio while sticking, as a fraction of mu [-]
        (1/sqrt(3) = 0.58: static friction anywhere inside the cone, uniformly)
    slip_model : how stick and slip are told apart (:mod:`.slip`): "static" (a
        contact at rest sticks; the probability from the slip speed and its
        uncertainty) or "regularised" (the simulator's own law, -mu tanh(ds/v))
    stick_prior : "static": probability of sticking before the data [-]
    stick_dwell_s : "static": mean time a contact stays sticking (or sliding) before
        it switches [s] (a two-state chain over the frames); 0 (default): each
        frame decided on its own (the chain was measured worse: docs/estimation.md)
    slide_speed_m_s : "static": sd of the slip speed of a sliding contact [m/s]
    v_slip : speed over which sliding friction builds up to mu F_N [m/s]
    stick_time_s : how long static friction persists while a contact sticks [s]
        (the correlation of the sticking part of the friction residual from
        frame to frame is exp(-dt / stick_time_s)); None: chosen once per
        recording by maximum likelihood from ``stick_time_grid_s``
        (:mod:`.persistence`); 0: independent frames
    stick_time_grid_s : the candidates of that choice [s]
    stick_time_default_s : the persistence where no recording is seen to choose
        it (a live session, a lone span given its friction) [s]
    eom_floor_N, eom_floor_Nm : model error of the equations of motion [N], [N m]
    rate_sd_N, rate_sd_Nm : random-walk prior on the quantities' change [N/sqrt(s)], [N m/sqrt(s)]
    mass_sd, inertia_sd, com_sd : relative 1-sigma uncertainty of the body parameters [-]
        (the defaults are for segments given explicitly; :func:`body_uncertainty`
        gives the larger ones of the de Leva regressions)
    mu_bound_sds : the Coulomb bound is mu + this many mu_sd [-]
    """

    sd_slide: float = 0.02
    stick_fraction: float = 0.58
    eom_floor_N: float = 0.5
    eom_floor_Nm: float = 0.05
    rate_sd_N: float = 3000.0
    rate_sd_Nm: float = 300.0
    mass_sd: float = 0.01
    inertia_sd: float = 0.03
    com_sd: float = 0.01
    mu_bound_sds: float = 2.0
    slip_model: str = "static"
    stick_prior: float = 0.5
    stick_dwell_s: float = 0.0
    slide_speed_m_s: float = 0.1
    v_slip: float = 0.01
    stick_time_s: float | None = None
    stick_time_grid_s: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 10.0)
    stick_time_default_s: float = 10.0
    normal_scale_floor_N: float = 20.0
    kin_var_scale: float = 0.35
    """Variance factor on the smoother's covariance: the white-jerk model treats
    the acceleration as a random walk and overstates the acceleration
    uncertainty of smooth human motion (sd x 0.6 here; docs/estimation.md)."""
    estimate_mu: str = "auto"
    """Estimate mu_B, mu_C from the data: "auto" (each where the data's
    information about it reaches ``mu_min_information`` of the prior's: where
    the contact slides while the frame has a redundant equation, e.g. a second
    measured force, or F_aN alone with the seat contact lost), "on" (try even
    then), "count" (the earlier rule: only with two or more measured
    quantities) or "off"."""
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


LEGACY = EstimationOptions(stick_fraction=0.3, slip_model="regularised", v_slip=V_SLIP, stick_time_s=0.0,
                           estimate_mu="count")
"""The model before issue 20's second half: the regularised friction law, no
persistence of static friction, mu estimated only with two measured
quantities (kept so the stored references of that model stay checked)."""
