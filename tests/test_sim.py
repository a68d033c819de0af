"""The simulator's truth obeys the model and is physical."""
import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.model import chain_state, equations_of_motion
from seatforce.sim import SimOptions, simulate
from seatforce.sim.simulate import KINDS


@pytest.mark.parametrize("kind", KINDS)
def test_truth_satisfies_eq1_and_contacts_push(kind):
    opts = SimOptions(kind=kind, seed=11, duration=20.0 if kind == "long" else None)
    sim = simulate(opts)
    tr = sim.truth
    th = np.stack([tr[f"theta{k}"] for k in (1, 2, 3)], 1)
    dth = np.stack([tr[f"dtheta{k}"] for k in (1, 2, 3)], 1)
    ddth = np.stack([tr[f"ddtheta{k}"] for k in (1, 2, 3)], 1)
    st = chain_state(th, dth, ddth, opts.body, opts.chair, close_torso=False)
    M, rhs = equations_of_motion(st, opts.body, opts.chair)
    x = np.stack([tr[q] for q in QUANTITIES], 1)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", M, x), rhs, atol=1e-8)
    for q in ("F_aN", "F_BN", "F_CN"):
        assert tr[q].min() >= 0, q
    for T, N in (("F_BT", "F_BN"), ("F_CT", "F_CN")):
        assert np.all(np.abs(tr[T]) <= 0.3 * tr[N] + 1e-9)


def test_seeded_and_reproducible():
    a = simulate(SimOptions(kind="thrust", seed=3, gaps=2, outliers=2))
    b = simulate(SimOptions(kind="thrust", seed=3, gaps=2, outliers=2))
    np.testing.assert_array_equal(a.angles, b.angles)
    assert np.isnan(a.angles).any(axis=1).sum() >= 8
    c = simulate(SimOptions(kind="thrust", seed=4))
    assert not np.array_equal(a.force, c.force)
