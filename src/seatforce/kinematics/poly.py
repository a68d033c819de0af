"""The paper's smoother: a 4th-order polynomial fitted to each angle over the
trial and differentiated analytically (seed 000, section 3.2)."""
from __future__ import annotations

import numpy as np
from numpy.polynomial import Polynomial


def poly_derivatives(t, y, t_out, *, degree: int = 4):
    """Least-squares polynomial fit of y(t) and its first two derivatives.

    Parameters
    ----------
    t, y : (n,) sample times (s) and values; NaN values are left out of the fit.
    t_out : (m,) times at which to evaluate.

    Returns
    -------
    value, rate, acceleration : (m,) each.
    """
    t = np.asarray(t, float); y = np.asarray(y, float)
    ok = np.isfinite(y)
    if ok.sum() <= degree:
        raise ValueError(f"a degree-{degree} fit needs more than {degree} samples, got {ok.sum()}")
    p = Polynomial.fit(t[ok], y[ok], degree)   # scaled domain: well conditioned
    d1 = p.deriv(1); d2 = p.deriv(2)
    return p(t_out), d1(t_out), d2(t_out)
