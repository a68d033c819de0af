"""Physical sanity of results from lab data: a result no body can produce is
never written silently.

Each check takes arrays and the body's mass and returns one line saying what
the result looks like, or None when it is plausible; :func:`enforce` turns
the problems into one TrialError (exit 2), or, with the override a command
offers (``--allow-implausible``), into warnings that the command says.

- :func:`plate_direction`: a plate mapped under the body must push it up on
  average (the force *on the body*, MODEL.md).  A mean vertical force below
  zero is a sign or mapping error.
- :func:`weight_agreement`: while the body stands on its plates (the
  standing phase of a sit-to-stand, from seat-off, when the seat carries
  nothing), their mean vertical force equals the body's weight up to the
  change of vertical momentum, a few percent over a phase that starts and
  ends nearly at rest; more than :data:`WEIGHT_MARGIN` off is a wrong
  mapping, a wrong mass, a plate the body is not on, or a unit slip.
- :func:`plate_carries`: the feet of a sit-to-stand rest on their plate
  throughout (seated they carry 15-25 % of the body's weight, standing all
  of it): a mean vertical force below :data:`FEET_SHARE_MIN` of the weight
  is a plate the feet are not on, or channels that are not a force.
- :func:`torque_limit`: a joint torque beyond :data:`TORQUE_PER_KG` N m per
  kg of body mass (several times what the strongest joints reach: knee and
  hip peaks are 2 to 5 N m/kg in jumps and landings) comes from invented
  kinematics (extrapolated gaps, a unit slip, a wrong mapping).
"""
from __future__ import annotations

import numpy as np

from .errors import TrialError
from .model.dynamics import G

TORQUE_PER_KG = 15.0
"""Largest plausible joint torque, N m per kg of body mass."""
WEIGHT_MARGIN = 0.25
"""Largest relative difference between the plates' mean vertical force and the body's weight while standing."""
FEET_SHARE_MIN = 0.05
"""Smallest plausible mean vertical force of a sit-to-stand's feet plate, as a share of the body's weight."""


def plate_direction(name: str, F_up) -> str | None:
    """A problem if the plate's vertical force on the body (N, samples (k,),
    NaN ignored) points down on average."""
    F = np.asarray(F_up, float)
    ok = np.isfinite(F)
    if not ok.any():
        return None
    mean = float(F[ok].mean())
    if mean < 0.0:
        return (f"the {name} plate pushes the body down (mean vertical force {mean:.0f} N over "
                f"{int(ok.sum())} samples): check its sign or mapping")
    return None


def plate_carries(name: str, F_up, mass_kg: float, *, min_share: float = FEET_SHARE_MIN) -> str | None:
    """A problem if the plate's vertical force on the body (N, samples (k,);
    unloaded samples 0, NaN ignored) averages less than ``min_share`` of the
    weight ``mass_kg`` g."""
    F = np.asarray(F_up, float)
    ok = np.isfinite(F)
    if not ok.any() or not mass_kg > 0:
        return None
    mean, W = float(F[ok].mean()), mass_kg * G
    if mean < min_share * W:
        return (f"the {name} plate carries {mean:.3g} N on average over {int(ok.sum())} samples, below "
                f"{min_share:.0%} of the body weight ({min_share * W:.0f} N for {mass_kg:.1f} kg): are the feet on "
                "it, and are its channels a force?")
    return None


def weight_agreement(F_up_total, mass_kg: float, *, what: str = "the plates",
                     margin: float = WEIGHT_MARGIN) -> str | None:
    """A problem if the mean of the total vertical force on the body (N,
    samples (k,) while standing; NaN ignored) differs from the weight
    ``mass_kg`` g by more than ``margin`` of it."""
    F = np.asarray(F_up_total, float)
    ok = np.isfinite(F)
    if not ok.any() or not mass_kg > 0:
        return None
    W = mass_kg * G
    mean = float(F[ok].mean())
    if abs(mean - W) > margin * W:
        return (f"the vertical force of {what} is {100 * mean / W:.0f} % of the body weight ({W:.0f} N for "
                f"{mass_kg:.1f} kg) while standing, beyond the {100 * margin:.0f} % margin: is the body on the "
                "plates, and are the mapping and the mass right?")
    return None


def torque_limit(t, T, mass_kg: float, *, names=("T1", "T2", "T3"), per_kg: float = TORQUE_PER_KG) -> str | None:
    """A problem if any joint torque (T (n, j) N m at t (n,) s, NaN ignored)
    exceeds ``per_kg`` N m per kg of ``mass_kg``."""
    T = np.atleast_2d(np.asarray(T, float))
    if T.shape[0] != np.size(t):
        T = T.T
    a = np.abs(np.nan_to_num(T, nan=0.0))
    limit = per_kg * mass_kg
    if not a.size or float(a.max()) <= limit:
        return None
    i, j = np.unravel_index(int(np.argmax(a)), a.shape)
    return (f"joint torque {names[j]} reaches {float(T[i, j]):.3g} N m at {float(np.asarray(t)[i]):.3f} s, beyond "
            f"{per_kg:g} N m per kg of body mass ({limit:.0f} N m for {mass_kg:.1f} kg): the kinematics or the "
            "mapping look wrong (gaps, units, markers)")


def enforce(problems, *, where: str, override: bool = False, option: str = "--allow-implausible") -> list[str]:
    """Raise one TrialError naming ``where`` and the first problem (and how
    many more), unless ``override``: then return the warnings to say, each
    naming the option that let the result through."""
    found = [p for p in problems if p]
    if not found:
        return []
    if not override:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise TrialError(where, f"{found[0]}{more}; nothing written ({option} writes it anyway)")
    return [f"{option}: written although {p}" for p in found]
