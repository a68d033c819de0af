"""The paper's polynomial smoother on analytic polynomials."""
import numpy as np

from seatforce.kinematics import poly_derivatives


def test_quartic_is_recovered_with_exact_derivatives():
    t = np.linspace(0, 3.5, 211)
    c = [0.3, -0.2, 0.5, -0.1, 0.02]
    y = sum(ck * t**k for k, ck in enumerate(c))
    dy = sum(k * ck * t**(k - 1) for k, ck in enumerate(c) if k)
    ddy = sum(k * (k - 1) * ck * t**(k - 2) for k, ck in enumerate(c) if k > 1)
    y_gap = y.copy(); y_gap[50:60] = np.nan
    v, d, dd = poly_derivatives(t, y_gap, t)
    np.testing.assert_allclose(v, y, atol=1e-10)
    np.testing.assert_allclose(d, dy, atol=1e-9)
    np.testing.assert_allclose(dd, ddy, atol=1e-8)


def test_fit_is_least_squares():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 100); y = np.sin(3 * t) + rng.normal(0, 0.01, t.size)
    v, _, _ = poly_derivatives(t, y, t)
    ref = np.polyval(np.polyfit(t, y, 4), t)
    np.testing.assert_allclose(v, ref, atol=1e-10)
