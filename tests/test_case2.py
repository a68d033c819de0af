"""The paper's case 2: one measured angle drives the closed chain.  theta2 of a
near-horizontal thigh (1.4 deg at rest with the default chair) is flat in theta1
near the posture, and with a 0.42 m thigh the chain closes physically on both
sides of that extremum: the smoother must stay on the physical branch."""
from dataclasses import replace

import numpy as np
import pytest

from conftest import ROOT  # noqa: F401
from seatforce.io import load_trial
from seatforce.model.chain import chain_state, physical_intervals, valid_closure
from seatforce.pipeline import identify
from seatforce.sim import DEFAULT_BODY, SimOptions, simulate, write_trial

BODY = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=0.42))


def _nrmse_cov(ident, sim):
    import sys
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import coverage, nrmse
    e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
    c = coverage(ident.lo, ident.hi, sim.truth, sim.truth["time"], ident.time)[0] if ident.lo is not None else None
    return e, c


@pytest.mark.parametrize("kind, one", [("thrust", True), ("rocking", True), ("thrust", "theta1")])
def test_one_angle_trials_identify(tmp_path, kind, one):
    sim = simulate(SimOptions(kind=kind, seed=1, one_angle=one, body=BODY))
    assert np.degrees(sim.truth["theta2"][0]) == pytest.approx(1.41, abs=0.01)
    write_trial(sim, tmp_path)
    trial = load_trial(tmp_path)
    ident = identify(trial)
    e, c = _nrmse_cov(ident, sim)
    assert e <= 0.12 and c >= 0.85, (e, c)
    st = ident.state
    assert np.all((st.s_B > 0) & (st.s_B < BODY.L[1]))
    paper = identify(trial, method="exact", smoother="poly4")
    assert np.all(paper.state.s_B < BODY.L[1])
    if one is True:
        assert any("beyond every physical posture" in w for w in paper.report["warnings"])


def test_physical_intervals_bound_the_valid_closures():
    from seatforce.sim import DEFAULT_CHAIR
    iv = physical_intervals(BODY, DEFAULT_CHAIR)
    assert iv.shape[0] >= 1
    g = np.linspace(0.06, np.pi - 0.06, 3001)
    st = chain_state(g[:, None], np.zeros((g.size, 1)), np.zeros((g.size, 1)), BODY, DEFAULT_CHAIR)
    ok = valid_closure(st, BODY)
    inside = np.any((g[:, None] > iv[:, 0] + 1e-6) & (g[:, None] < iv[:, 1] - 1e-6), axis=1)
    assert np.all(ok[inside])
