"""Extensor-thrust events: found on simulated trials with known thrusts (onset
within 50 ms of the prescribed motion's start, one event per thrust), none on
thrust-free trials (sitting still with sensor noise, glitches and gaps; slow
rocking), and the online detector equal to the whole-trial function whatever
the block sizes."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seatforce import QUANTITIES
from seatforce.events import (COLUMNS, ThrustDetector, ThrustOptions, detect_thrusts, events_table, plot_thrusts,
                              weight_of)
from seatforce import load_trial
from seatforce import identify
from seatforce.sim import SimOptions, simulate, write_trial
from seatforce.sim.simulate import _profile

TOL_S = 0.050


def true_onsets(opts: SimOptions) -> np.ndarray:
    """Start times of the prescribed extensions (the steps towards extension) in [0, T)."""
    prof, full, _ = _profile(opts, np.random.default_rng(opts.seed))
    on = np.array([term[1] for term in prof.terms if term[0] == "step" and term[3] * full > 0])
    return on[on >= 0]


_CACHE = {}


def identified(tmp_path_factory, **kw):
    """(opts, t, x, lo, hi, W) of a simulated trial identified from its files (cached per module)."""
    key = tuple(sorted(kw.items()))
    if key not in _CACHE:
        opts = SimOptions(**kw)
        d = tmp_path_factory.mktemp("events")
        write_trial(simulate(opts), d)
        trial = load_trial(d)
        ident = identify(trial)
        _CACHE[key] = (opts, ident.time, ident.x, ident.lo, ident.hi, weight_of(trial.config.body))
    return _CACHE[key]


def _matched(events, onsets):
    got = np.array([e.onset_s for e in events])
    return got, (got - onsets) if got.size == onsets.size else None


THRUST_TRIALS = [dict(kind="thrust", seed=0), dict(kind="thrust", seed=1, markers=True),
                 dict(kind="rocking", seed=2), dict(kind="thrust", seed=3, one_angle=True),
                 dict(kind="long", seed=0, duration=20.0), dict(kind="long", seed=3, duration=20.0, gaps=2, outliers=3)]
QUIET_TRIALS = [dict(kind="quiet", seed=0, duration=6.0, gaps=3, outliers=6),
                dict(kind="quiet", seed=1, duration=6.0, markers=True),
                dict(kind="sway", seed=0, duration=9.0), dict(kind="sway", seed=2, duration=9.0, one_angle=True)]


@pytest.mark.parametrize("kw", THRUST_TRIALS, ids=lambda kw: "-".join(f"{v}" for v in kw.values()))
def test_thrusts_of_identified_trials_found_with_their_onsets(tmp_path_factory, kw):
    opts, t, x, lo, hi, W = identified(tmp_path_factory, **kw)
    events = detect_thrusts(t, x, lo, hi, weight_N=W)
    onsets = true_onsets(opts)
    got, err = _matched(events, onsets)
    assert err is not None, f"{got.size} events for {onsets.size} thrusts: {got} vs {onsets}"
    assert np.abs(err).max() <= TOL_S, err
    for ev in events:
        # complete, unless the trial ended within min_gap_s of the loads falling back
        assert ev.complete or (ev is events[-1] and t[-1] - ev.end_s < ThrustOptions().min_gap_s)
        assert ev.onset_s <= ev.detected_s <= ev.closed_s and ev.onset_s < ev.peak_s < ev.end_s
        assert ev.duration_s == pytest.approx(ev.end_s - ev.onset_s)
        i = int(np.argmin(np.abs(t - ev.peak_s)))           # the peak's numbers are that row's, band and all
        for q in ("F_BN", "F_CN", "tau_h"):
            k = QUANTITIES.index(q)
            assert (getattr(ev, f"peak_{q}"), getattr(ev, f"peak_{q}_lo"), getattr(ev, f"peak_{q}_hi")) == \
                (x[i, k], lo[i, k], hi[i, k])
        # the peak is the largest seat-back load of the event, well above the quiet level
        inside = (t >= ev.onset_s) & (t < ev.end_s)
        assert ev.peak_F_CN == x[inside, QUANTITIES.index("F_CN")].max()
        assert ev.peak_F_CN_lo - ev.baseline_F_CN > 0.065 * W and ev.peak_tau_h < ev.baseline_tau_h


@pytest.mark.parametrize("kw", QUIET_TRIALS, ids=lambda kw: "-".join(f"{v}" for v in kw.values()))
def test_no_events_on_thrust_free_trials(tmp_path_factory, kw):
    _, t, x, lo, hi, W = identified(tmp_path_factory, **kw)
    assert detect_thrusts(t, x, lo, hi, weight_N=W) == ()


def _truth_rows(opts, *, half=(25.0, 10.0), seed=0):
    """The simulated truth as estimates: noise of sd 3 N (N m) and synthetic
    bands of fixed half-width (forces, torques) on every quantity but the
    measured footrest force F_aN (sd 1.3 N, band +-2.5 N, as identify gives)."""
    sim = simulate(opts)
    rng = np.random.default_rng(seed)
    x = np.stack([sim.truth[q] for q in QUANTITIES], 1)
    w = np.array([half[1] if q.startswith("tau") else half[0] for q in QUANTITIES])
    sd = np.full(len(QUANTITIES), 3.0)
    sd[0], w[0] = 1.3, 2.5
    x = x + rng.normal(0, 1, x.shape) * sd
    return sim.truth["time"], x, x - w, x + w, weight_of(opts.body)


@pytest.mark.parametrize("kw", [dict(kind="thrust", seed=5), dict(kind="rocking", seed=6),
                                dict(kind="long", seed=7, duration=30.0),
                                dict(kind="long", seed=8, duration=30.0, fps=30.0)])
def test_thrusts_of_the_truth_with_synthetic_bands(kw):
    opts = SimOptions(**kw)
    t, x, lo, hi, W = _truth_rows(opts)
    got, err = _matched(detect_thrusts(t, x, lo, hi, weight_N=W), true_onsets(opts))
    assert err is not None and np.abs(err).max() <= TOL_S, (got, true_onsets(opts))


def test_the_bands_decide_a_rise_they_cannot_explain():
    """The same motion, detected with tight bands and not with bands so wide
    that the rise lies inside them: the rule reads the bands, not only the point."""
    opts = SimOptions(kind="thrust", seed=5)
    t, x, lo, hi, W = _truth_rows(opts)
    assert len(detect_thrusts(t, x, lo, hi, weight_N=W)) == 1
    t, x, lo, hi, W = _truth_rows(opts, half=(200.0, 60.0))
    assert detect_thrusts(t, x, lo, hi, weight_N=W) == ()


def test_quiet_truth_and_a_heavier_person():
    """No events on the still truth; the thresholds scale with the weight: the
    same loads are no thrust for a person twice as heavy."""
    t, x, lo, hi, W = _truth_rows(SimOptions(kind="quiet", seed=2))
    assert detect_thrusts(t, x, lo, hi, weight_N=W) == ()
    t, x, lo, hi, W = _truth_rows(SimOptions(kind="thrust", seed=5))
    assert len(detect_thrusts(t, x, lo, hi, weight_N=W)) == 1
    assert detect_thrusts(t, x, lo, hi, weight_N=4.0 * W) == ()


def test_one_event_with_hysteresis_through_a_dip():
    """A thrust whose seat-back load dips to just above the exit level for a
    moment stays one event; a dip below it longer than min_gap_s makes two."""
    opts = SimOptions(kind="thrust", seed=5, duration=10.5)        # extended and held from 3.9 s to 5.1 s
    t, x, lo, hi, W = _truth_rows(opts)
    k, h = QUANTITIES.index("F_CN"), QUANTITIES.index("tau_h")
    base = np.median(x[t < 1.0, k]), np.median(x[t < 1.0, h])
    o = ThrustOptions()

    def dip(depth_F, depth_h, t0, t1):
        xx, ll, hh = x.copy(), lo.copy(), hi.copy()
        m = (t >= t0) & (t < t1)
        for a in (xx, ll, hh):
            a[m, k] += base[0] + depth_F * W - x[m, k]
            a[m, h] += base[1] - depth_h * W - x[m, h]
        return detect_thrusts(t, xx, ll, hh, weight_N=W, options=o)
    assert len(dip(1.5 * o.exit_F_CN, 1.5 * o.exit_hip, 4.0, 4.8)) == 1        # above the exit level
    assert len(dip(0.0, 0.0, 4.0, 4.0 + 0.6 * o.min_gap_s)) == 1                 # below, but briefly
    assert len(dip(0.0, 0.0, 4.0, 4.0 + 3.0 * o.min_gap_s)) == 2                 # below for long: two thrusts


def test_a_thrust_still_open_at_the_end_is_incomplete():
    opts = SimOptions(kind="thrust", seed=5)
    t, x, lo, hi, W = _truth_rows(opts)
    keep = t < 1.6
    (ev,) = detect_thrusts(t[keep], x[keep], lo[keep], hi[keep], weight_N=W)
    assert not ev.complete and ev.end_s == t[keep][-1]
    assert abs(ev.onset_s - true_onsets(opts)[0]) <= TOL_S


def test_point_estimates_without_bands():
    opts = SimOptions(kind="thrust", seed=5)
    t, x, _, _, W = _truth_rows(opts)
    (ev,) = detect_thrusts(t, x, weight_N=W)
    assert abs(ev.onset_s - true_onsets(opts)[0]) <= TOL_S and ev.peak_F_CN_lo == ev.peak_F_CN


def _blocks(n, sizes):
    i, k = 0, 0
    while i < n:
        j = min(n, i + sizes[k % len(sizes)])
        yield slice(i, j)
        i, k = j, k + 1


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(1, 40), min_size=1, max_size=12),
       holes=st.lists(st.integers(0, 959), max_size=30))
def test_online_equals_offline_for_any_blocks(tmp_path_factory, sizes, holes):
    """Rows fed in blocks of any sizes (rows without forces among them, as in
    live mode) give the same events as the whole-trial function on the same
    rows; each onset is reported once, at its confirmation row, each end once."""
    _, t, x, lo, hi, W = identified(tmp_path_factory, kind="long", seed=0, duration=20.0)
    t, x, lo, hi = t[:960], x[:960].copy(), lo[:960], hi[:960]       # 16 s: 4 thrusts
    x[np.array(holes, int), QUANTITIES.index("F_CN")] = np.nan
    offline = detect_thrusts(t, x, lo, hi, weight_N=W)
    det = ThrustDetector(weight_N=W)
    onsets, ends, active = [], [], []
    for s in _blocks(t.size, sizes):
        up = det.update(t[s], x[s], lo[s], hi[s])
        assert up.onset_row.sum() == len(up.onsets) and up.end_row.sum() == len(up.events)
        assert [o.detected_s for o in up.onsets] == list(t[s][up.onset_row])
        assert [e.closed_s for e in up.events] == list(t[s][up.end_row])
        onsets += up.onsets
        ends += up.events
        active.append(up.active)
    assert det.finish() == offline == tuple(ends)
    assert [(o.onset_s, o.detected_s) for o in onsets] == [(e.onset_s, e.detected_s) for e in offline]
    active = np.concatenate(active)
    for e in offline:            # active from the confirmation row up to the row before the end is known
        assert active[(t >= e.detected_s) & (t < e.closed_s)].all()
    assert not active[t < offline[0].detected_s].any()


def test_events_table_columns(tmp_path_factory):
    _, t, x, lo, hi, W = identified(tmp_path_factory, kind="long", seed=0, duration=20.0)
    events = detect_thrusts(t, x, lo, hi, weight_N=W)
    tab = events_table(events)
    assert tuple(tab) == COLUMNS
    for c in ("onset_s", "peak_s", "end_s", "duration_s", "peak_F_BN", "peak_F_BN_lo", "peak_F_BN_hi",
              "peak_F_CN", "peak_F_CN_lo", "peak_F_CN_hi", "peak_tau_h", "peak_tau_h_lo", "peak_tau_h_hi"):
        assert tab[c].shape == (len(events),) and np.isfinite(tab[c]).all(), c
    np.testing.assert_allclose(tab["duration_s"], tab["end_s"] - tab["onset_s"])
    assert (tab["peak_F_CN_lo"] <= tab["peak_F_CN"]).all() and (tab["peak_F_CN"] <= tab["peak_F_CN_hi"]).all()
    assert all(v.size == 0 for v in events_table(()).values())


def test_plot_shades_each_event(tmp_path_factory):
    pytest.importorskip("matplotlib")
    _, t, x, lo, hi, W = identified(tmp_path_factory, kind="long", seed=0, duration=20.0)
    events = detect_thrusts(t, x, lo, hi, weight_N=W)
    fig = plot_thrusts(t, x, lo, hi, events, quantities=("F_CN", "tau_h"))
    axes = fig.get_axes()
    assert len(axes) == 2 and axes[0].get_ylabel() == "F_CN (N)" and axes[1].get_ylabel() == "tau_h (N m)"
    assert len(axes[0].patches) == len(events) > 0          # one shaded span per thrust
    with pytest.raises(ValueError, match="unknown quantities"):
        plot_thrusts(t, x, lo, hi, events, quantities=("F_XX",))


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="weight_N"):
        ThrustDetector(weight_N=0.0)
    with pytest.raises(ValueError, match="exit levels"):
        ThrustOptions(exit_F_CN=0.5)
    with pytest.raises(ValueError, match="positive"):
        ThrustOptions(min_gap_s=-1.0)
    det = ThrustDetector(weight_N=600.0)
    x = np.zeros((3, 12))
    with pytest.raises(ValueError, match="shape"):
        det.update(np.arange(3.0), x[:, :5])
    det.update(np.arange(3.0), x)
    with pytest.raises(ValueError, match="increase"):
        det.update(np.array([1.5]), x[:1])
    assert math.isfinite(weight_of(SimOptions().body))
