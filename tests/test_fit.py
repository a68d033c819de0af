"""The fit test between kinematics and the declared body and chair
(seatforce.estimation.fit): honest simulated trials pass with a margin, the
slips of issue 23 are refused with what was measured against what was declared."""
from dataclasses import replace

import numpy as np
import pytest

from seatforce.errors import TrialError
from seatforce.estimation import fit
from seatforce.sim import SimOptions, simulate
from seatforce.sim.simulate import DEFAULT_BODY, DEFAULT_CHAIR


@pytest.fixture(scope="module")
def sims():
    """Honest markers and angles, clean and with the most glitches simulate allows."""
    out = {}
    for kind in ("thrust", "liftoff"):
        n = simulate(SimOptions(kind=kind, seed=2)).t_frames.size
        for outliers in (0, n // 4):
            s = simulate(SimOptions(kind=kind, seed=2, markers=True, outliers=outliers))
            a = simulate(SimOptions(kind=kind, seed=2, outliers=outliers))
            out[(kind, min(outliers, 1))] = (s, a)
    return out


def _check(sim, *, markers=None, angles=None, **kw):
    seat_on = sim.options.kind != "liftoff"
    return fit.check_fit(sim.t_frames, DEFAULT_BODY, DEFAULT_CHAIR, markers=markers, angles=angles,
                         seat_on=seat_on, where="trial", **kw)


def test_honest_trials_fit_with_a_margin(sims):
    for (kind, outliers), (s, a) in sims.items():
        for rep in (_check(s, markers=s.markers), _check(a, angles=a.angles)):
            assert rep.frames > 100
            assert rep.misfit_m < fit.FRAME_TOL_M / 3, (kind, outliers, rep)
            assert rep.misfit_share < 0.7 * fit.MISFIT_SHARE, (kind, outliers, rep)
        rep = _check(s, markers=s.markers)
        for got, want in zip(rep.lengths_m, rep.declared_m):
            assert abs(got - want) < 0.05 * want


def test_geometry_of_exact_postures_is_zero_misfit(sims):
    s, _ = sims[("thrust", 0)]
    th = np.column_stack([s.truth[f"theta{k}"] for k in (1, 2, 3)])
    g = fit.geometry(*fit.points_from_angles(th, DEFAULT_BODY, DEFAULT_CHAIR), DEFAULT_BODY, DEFAULT_CHAIR)
    np.testing.assert_allclose(g["misfit"], 0.0, atol=1e-9)
    np.testing.assert_allclose(g["lengths"], np.broadcast_to(DEFAULT_BODY.L, g["lengths"].shape), atol=1e-12)


def _moved(markers, **how):
    m = {k: np.array(v) for k, v in markers.items()}
    for k, dv in how.items():
        m[k] = m[k] + np.asarray(dv)
    return m


@pytest.mark.parametrize("case, make, needles", [
    ("knee and hip one marker", lambda m: {**m, "knee": m["hip"]}, ("knee-hip distance 0.00 m", "thigh 0.40 m",
                                                                    "mapped to one marker")),
    ("hip and shoulder one marker", lambda m: {**m, "shoulder": m["hip"]}, ("hip-shoulder distance 0.00 m",
                                                                            "one marker")),
    ("knee and hip swapped", lambda m: {**m, "knee": m["hip"], "hip": m["knee"]}, ("knee and hip swapped",)),
    ("forward reversed", lambda m: {k: v * [-1, 1] for k, v in m.items()}, ("forward reversed",)),
    ("shifted 10 cm forward", lambda m: {k: v + [0.1, 0] for k, v in m.items()}, ("do not fit the chair",
                                                                                  "chair frame")),
    ("shifted 10 cm up", lambda m: {k: v + [0, 0.1] for k, v in m.items()}, ("do not fit", "B 0.09")),
    ("lateral axis for forward", lambda m: {k: v * [0.02, 1] for k, v in m.items()}, ("hardly differ",)),
])
def test_marker_slips_are_refused_with_what_was_measured(sims, case, make, needles):
    s, _ = sims[("thrust", 0)]
    with pytest.raises(TrialError) as e:
        _check(s, markers=make(s.markers))
    msg = str(e.value)
    assert msg.startswith("trial: ") and "\n" not in msg
    for n in needles:
        assert n in msg, (n, msg)


def test_the_lab_hint_names_origin_m(sims):
    s, _ = sims[("thrust", 0)]
    with pytest.raises(TrialError, match="is origin_m right"):
        _check(s, markers={k: v + [0.0, 0.1] for k, v in s.markers.items()}, lab=True)
    with pytest.raises(TrialError, match="is origin = 'RASI' the marker at the seat edge B"):   # [lab] origin = marker
        _check(s, markers={k: v + [0.0, 0.1] for k, v in s.markers.items()}, lab="RASI")


def test_negated_angles_are_refused_as_such(sims):
    _, a = sims[("thrust", 0)]
    with pytest.raises(TrialError, match="100% of the [0-9]+ frames .* fit negated"):
        _check(a, angles=-a.angles)


def test_angles_of_another_chair_are_refused(sims):
    _, a = sims[("thrust", 0)]
    other = replace(DEFAULT_CHAIR, D1=DEFAULT_CHAIR.D1 - 0.1)
    with pytest.raises(TrialError, match="do not fit the chair"):
        fit.check_fit(a.t_frames, DEFAULT_BODY, other, angles=a.angles)


def test_one_angle_is_tested_against_the_physical_postures_and_the_rejections_count(sims):
    _, a = sims[("thrust", 0)]
    one = np.where(np.arange(3) == 1, a.angles, np.nan)
    rep = _check(a, angles=one, samples=120, rejected=30)
    assert rep.source == "one angle" and rep.frames == a.angles.shape[0] and rep.misfit_m < 1e-3
    assert rep.rejected_share == 0.25
    with pytest.raises(TrialError, match=r"40% of the kinematic samples \(48 of 120\)"):
        _check(a, angles=one, samples=120, rejected=48)
    # theta2 far beyond anything the closed chain reaches (a thigh pointing 60 deg down)
    with pytest.raises(TrialError, match="do not fit the chair"):
        _check(a, angles=np.where(np.arange(3) == 1, -1.0, np.nan) + 0 * a.angles)
    # theta2 and theta3 without theta1: the lines cannot be built
    two = np.where(np.arange(3) == 0, np.nan, a.angles)
    assert _check(a, angles=two).source == "angles (chain not testable)"


def test_one_angle_misfit_is_the_distance_beyond_the_physical_postures():
    from seatforce.model.chain import physical_intervals

    lo, hi = physical_intervals(DEFAULT_BODY, DEFAULT_CHAIR)[0]
    m = fit.one_angle_misfit(np.array([0.5 * (lo + hi), hi + 0.1, np.nan]), 0, DEFAULT_BODY, DEFAULT_CHAIR)
    np.testing.assert_allclose(m[:2], [0.0, 0.1 * DEFAULT_BODY.L[0]], atol=1e-9)
    assert np.isnan(m[2])


def test_a_lifted_thigh_is_no_misfit_with_the_seat_contact_off(sims):
    s, _ = sims[("liftoff", 0)]
    on = fit.measure_fit(DEFAULT_BODY, DEFAULT_CHAIR, markers=s.markers, seat_on=True)
    off = fit.measure_fit(DEFAULT_BODY, DEFAULT_CHAIR, markers=s.markers, seat_on=False)
    assert off.misfit_share <= on.misfit_share and off.misfit_share < 0.05


def test_smoother_counts():
    class Est:
        missing = np.array([[True, False], [False, False]])
        rejected = np.array([[False, True], [False, False]])
        bridged = 2
    assert fit.smoother_counts(Est()) == {"samples": 3, "rejected": 1, "bridged": 2}
    assert fit.smoother_counts(None) == {"samples": 0, "rejected": 0, "bridged": 0}
