"""Issue 20's second half: the estimator where contacts stick.

- the slip law's stick probability against its definition (a Bayes factor,
  integrated numerically) and its limits;
- the lift-off rule against a numerically integrated posterior, and on the
  MuJoCo lift-off, where the thigh hovers a few mm above B;
- the persistence's log-evidence against a dense Gaussian evidence, and a
  windowed recording chooses what the whole one chooses;
- a few short MuJoCo trials (true static friction) with the accuracy the
  default now has, with margin;
- ``seatforce simulate --engine mujoco``: a folder that identifies, the one
  line without the [sim] extra, and the engine's refusal as a one-line error.
"""
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from seatforce import QUANTITIES, identify
from seatforce.cli.main import main
from seatforce.estimation.motion import lift_probability
from seatforce.estimation.options import EstimationOptions
from seatforce.estimation.slip import slip_moments, stick_probability, tanh_moments
from helpers.dense import block_tridiagonal

OPTS = EstimationOptions()


# ---- the slip law --------------------------------------------------------------------------------------

def _stick_by_quadrature(m, sd, opts):
    """P(stick | smoothed slip m) from the definition: prior pi on ds = 0, 1 - pi on ds ~ N(0, S^2),
    the smoothed slip N(ds, sd^2); the sliding marginal integrated on a grid."""
    S = opts.slide_speed_m_s
    ds = np.linspace(-8 * S, 8 * S, 400001)
    lik = np.exp(-0.5 * ((m - ds) / sd) ** 2) / (np.sqrt(2 * np.pi) * sd)
    prior = np.exp(-0.5 * (ds / S) ** 2) / (np.sqrt(2 * np.pi) * S)
    slide = np.trapezoid(lik * prior, ds)
    stick = np.exp(-0.5 * (m / sd) ** 2) / (np.sqrt(2 * np.pi) * sd)
    pi = opts.stick_prior
    return pi * stick / (pi * stick + (1 - pi) * slide)


@pytest.mark.parametrize("m, sd", [(0.0, 0.005), (0.01, 0.005), (0.02, 0.005), (0.05, 0.02), (-0.012, 0.003)])
def test_stick_probability_is_the_bayes_factor(m, sd):
    p = stick_probability(np.array([m]), np.array([sd]), OPTS)[0]
    assert p == pytest.approx(_stick_by_quadrature(m, sd, OPTS), abs=1e-6)


def test_stick_or_slip_scales_with_the_slip_speeds_uncertainty():
    """A precise slip of 2 cm/s slides; the same speed 4 times less certain may well stick; at rest
    a contact sticks; fast, it slides on the cone's edge (e1 -> sign(ds))."""
    p = stick_probability(np.array([0.02, 0.02, 0.0]), np.array([0.003, 0.012, 0.003]), OPTS)
    assert p[0] < 0.01 and p[1] > 0.3 and p[2] > 0.9
    m = slip_moments(np.array([0.3, -0.3]), np.array([0.005, 0.005]), OPTS)
    np.testing.assert_allclose(m.e1, [1.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(m.p_stick, 0.0, atol=1e-12)


def test_a_slip_far_beyond_its_uncertainty_slides_even_where_both_densities_underflow():
    """4 m/s known to 1 mm/s (a polynomial's end, in an angles file with one angle negated): both
    likelihoods underflow to 0 in linear terms; the probability is 0, not 0/0 (which reached the
    banded Cholesky as NaN: an internal error, issue 23), alone and in the two-state chain."""
    mean, sd = np.array([4.0, -6.0, 0.0]), np.array([1e-3, 1e-3, 1e-3])
    for opts in (OPTS, replace(OPTS, stick_dwell_s=0.2)):
        p = stick_probability(mean, sd, opts, dt=np.full(2, 1 / 60))
        assert np.isfinite(p).all() and p[0] == pytest.approx(0.0, abs=1e-300) and p[1] < 1e-12
    assert stick_probability(mean, sd, OPTS)[2] > 0.9


@settings(max_examples=200, deadline=None)
@given(m=st.floats(-0.5, 0.5), sd=st.floats(1e-4, 0.05))
def test_slip_moments_are_those_of_a_ratio_inside_the_cone(m, sd):
    """Whatever the slip: a probability, |E tanh| <= E tanh^2 <= 1 - p_stick (a ratio in [-1, 1] mu)."""
    mo = slip_moments(np.array([m]), np.array([sd]), OPTS)
    p, e1, e2 = mo.p_stick[0], mo.e1[0], mo.e2[0]
    assert 0.0 <= p <= 1.0
    assert e1**2 <= e2 * (1 - p) + 1e-12 and e2 <= 1 - p + 1e-12


def test_the_regularised_law_is_the_earlier_one():
    m, sd = np.array([0.0, 0.01, -0.05]), np.array([0.004, 0.004, 0.01])
    mo = slip_moments(m, sd, replace(OPTS, slip_model="regularised", v_slip=0.02))
    np.testing.assert_array_equal(np.stack(mo), np.stack(tanh_moments(m, sd, 0.02)))


# ---- lift-off ------------------------------------------------------------------------------------------

def _lift_by_quadrature(gap, sd, contact_sd=0.0005, hover=0.01):
    g = np.linspace(0, 0.3, 600001)
    off = np.trapezoid(np.exp(-g / hover) / hover * np.exp(-0.5 * ((gap - g) / sd) ** 2) / (np.sqrt(2 * np.pi) * sd), g)
    v = sd**2 + contact_sd**2
    on = np.exp(-0.5 * gap**2 / v) / np.sqrt(2 * np.pi * v)
    return off / (off + on)


@pytest.mark.parametrize("gap, sd", [(0.0, 0.0003), (0.001, 0.0003), (0.002, 0.0005), (0.003, 0.001),
                                     (-0.0005, 0.0004), (0.01, 0.003)])
def test_lift_probability_is_the_posterior(gap, sd):
    assert lift_probability(np.array([gap]), np.array([sd]))[0] == pytest.approx(_lift_by_quadrature(gap, sd),
                                                                                 abs=1e-6)


def test_a_thigh_hovering_2_mm_above_b_is_off_when_the_gap_is_known_to_half_a_mm():
    p = lift_probability(np.array([0.002, 0.002, 0.0004]), np.array([0.0003, 0.003, 0.0003]))
    assert p[0] > 0.9 and p[1] < 0.5 and p[2] < 0.5


# ---- the persistence's evidence ------------------------------------------------------------------------

def test_log_evidence_equals_the_dense_gaussian_evidence():
    """Differences of log Z between persistences equal those of the dense Gaussian evidence
    -1/2 x*^T H x* ... written out: 1/2 g^T H^-1 g - 1/2 log det H + 1/2 log det Q(tau)."""
    from seatforce.sim import SimOptions, simulate
    from seatforce.sim.simulate import sim_to_trial
    from seatforce.estimation.estimator import Estimator
    from seatforce.estimation.constrained import _pin
    from seatforce.estimation.qp import hessian_blocks, friction_precision
    trial = sim_to_trial(simulate(SimOptions(kind="thrust", seed=3, duration=2.0)))
    est = Estimator.for_config(trial.config)
    meas = trial.measurements
    mot = est.motion(meas, meas.output_rows())
    est = est.with_noise_from(meas.forces)
    sp = est.span_problem(est.span(mot, est.measure(mot.t, meas.forces)))
    taus = (0.1, 1.0, 10.0)
    z = sp.log_evidence((0.3, 0.3), taus)
    dense = []
    for tau in taus:
        T = sp.terms_at(0.3, 0.3, tau)
        D, B, g = hessian_blocks(T)
        D = _pin(D, sp.seat_on)
        H = block_tridiagonal(D, B)
        ldQ = 0.0
        for _, _, v, rho in T.friction():
            ok = np.isfinite(v)
            q0, q1 = friction_precision(v[ok], None if rho is None else rho[ok[:-1] & ok[1:]])
            Q = np.diag(q0) + np.diag(q1, 1) + np.diag(q1, -1)
            ldQ += np.linalg.slogdet(Q)[1] + np.sum(np.log(v[ok]))     # the tau-dependent part of log det Q
        dense.append(0.5 * g.ravel() @ np.linalg.solve(H, g.ravel()) - 0.5 * np.linalg.slogdet(H)[1] + 0.5 * ldQ)
    np.testing.assert_allclose(np.diff(z), np.diff(dense), rtol=1e-6, atol=1e-5)


def test_windows_choose_the_persistence_of_the_whole_recording():
    from seatforce import Windows
    from seatforce.sim import SimOptions, simulate
    from seatforce.sim.simulate import sim_to_trial
    trial = sim_to_trial(simulate(SimOptions(kind="long", duration=8.0, fps=50.0, seed=4)))
    whole = identify(trial).report.friction
    win = identify(trial, window=Windows(frames=120, margin=80, workers=1)).report.friction
    assert whole.stick_time_source == win.stick_time_source == "estimated"
    assert whole.stick_time_s == win.stick_time_s
    z0, z1 = np.array(whole.log_evidence), np.array(win.log_evidence)
    np.testing.assert_allclose(z1 - z1.max(), z0 - z0.max(), atol=0.05)


# ---- the MuJoCo family ---------------------------------------------------------------------------------

mujoco_cases = [("thrust", 21, 0.6), ("rocking", 22, 0.3), ("liftoff", 23, 0.0)]


@pytest.fixture(scope="module", params=mujoco_cases, ids=[c[0] for c in mujoco_cases])
def mujoco_trial(request):
    pytest.importorskip("mujoco", reason="mujoco is not installed (the [sim] extra)")
    from seatforce.sim import EngineOptions, SimOptions, simulate_mujoco
    kind, seed, shear = request.param
    return simulate_mujoco(EngineOptions(sim=SimOptions(kind=kind, seed=seed, measure=("F_aT",),
                                                        mu_offset=(0.05, -0.05)), shear=shear))


def _scores(sim, ident):
    tr = sim.truth
    idx = np.searchsorted(tr["time"], ident.time - 1e-9)
    e, inside = [], []
    for k, q in enumerate(QUANTITIES):
        rng = np.ptp(tr[q])
        if rng < 1.0:
            continue
        e.append(np.sqrt(np.mean((ident.x[:, k] - tr[q][idx]) ** 2)) / rng)
        inside.append((tr[q][idx] >= ident.lo[:, k] - 1e-9) & (tr[q][idx] <= ident.hi[:, k] + 1e-9))
    return float(np.mean(e)), float(np.mean(inside))


def test_mujoco_trials_with_static_friction(mujoco_trial):
    """F_aN alone and with F_aT, on trials whose contacts truly stick: the errors and coverage the
    default reaches, with margin (measured nRMSE thrust 0.066 / 0.014, rocking 0.057 / 0.015,
    lift-off 0.041 / 0.036, coverage 0.94-0.99; the earlier model (options.LEGACY): 0.076 / 0.015,
    0.060 / 0.015, 0.066 / 0.026), never a negative normal force; on the lift-off, F_aN alone
    identifies mu_C from the frames with the seat contact lost."""
    from seatforce.sim.simulate import sim_to_trial
    sim = mujoco_trial
    aN = replace(sim, extra={}, options=replace(sim.options, measure=()))
    for s, bound in ((aN, 0.10), (sim, 0.05)):
        ident = identify(sim_to_trial(s))
        e, cover = _scores(s, ident)
        assert e < bound, (s.options.kind, e)
        assert 0.9 < cover <= 1.0, (s.options.kind, cover)
        assert (ident.x[:, [0, 6, 8]] >= -1e-6).all()
    if sim.options.kind == "liftoff":       # F_aN alone: mu_C from the frames with the seat contact lost
        f = identify(sim_to_trial(aN)).report.friction
        assert f.source_C == "estimated" and abs(f.mu_C - sim.mu_true[1]) < 0.03


# ---- seatforce simulate --engine mujoco ----------------------------------------------------------------

def test_simulate_with_the_mujoco_engine_writes_a_trial_that_identifies(tmp_path, capsys):
    pytest.importorskip("mujoco", reason="mujoco is not installed (the [sim] extra)")
    from seatforce import load_trial
    d = tmp_path / "t"
    assert main(["simulate", str(d), "--engine", "mujoco", "--kind", "thrust", "--duration", "1.5",
                 "--seed", "2", "--measure", "F_aT"]) == 0
    assert "MuJoCo" in capsys.readouterr().err
    truth = np.genfromtxt(d / "truth.csv", delimiter=",", names=True)
    assert {"stick_B", "stick_C", "mu_B"} <= set(truth.dtype.names)
    ident = identify(load_trial(d))
    assert ident.report.friction.source == "estimated"


def test_simulate_without_the_sim_extra_names_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "mujoco", None)      # import mujoco now fails
    assert main(["simulate", str(tmp_path / "t"), "--engine", "mujoco"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install "seatforce[sim]"' in err[0]


def test_simulate_engine_refusal_is_one_line(tmp_path, capsys):
    pytest.importorskip("mujoco", reason="mujoco is not installed (the [sim] extra)")
    assert main(["simulate", str(tmp_path / "t"), "--engine", "mujoco", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("seatforce: error: simulate --engine mujoco:") and "20" in err[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_two_state_smoother_equals_the_sum_over_every_state_sequence(seed):
    """Posterior of each frame's state against the brute-force sum over all 2^n sequences of the
    chain P = e I + (1 - e) 1 prior^T; decay 0 gives independent frames (the per-frame Bayes factor)."""
    import itertools
    from seatforce.estimation.slip import two_state_smoother
    rng = np.random.default_rng(seed)
    n = 7
    lik = rng.uniform(0.01, 1.0, (n, 2))
    prior = np.array([0.3, 0.7])
    decay = rng.uniform(0.0, 1.0, n - 1)
    post = np.zeros((n, 2))
    for seq in itertools.product((0, 1), repeat=n):
        w = prior[seq[0]] * lik[0, seq[0]]
        for k in range(1, n):
            e = decay[k - 1]
            w *= (e * (seq[k] == seq[k - 1]) + (1 - e) * prior[seq[k]]) * lik[k, seq[k]]
        for k in range(n):
            post[k, seq[k]] += w
    post /= post.sum(1, keepdims=True)
    np.testing.assert_allclose(two_state_smoother(lik, prior, decay), post, rtol=1e-10)
    alone = lik * prior
    np.testing.assert_allclose(two_state_smoother(lik, prior, np.zeros(n - 1)), alone / alone.sum(1, keepdims=True),
                               rtol=1e-12)


def test_an_uncertain_frame_takes_the_state_of_its_neighbours():
    """A push's first frames: the slip is uncertain there (the smoother's end), its neighbours
    clearly slide: with the states' persistence they slide too, on their own they may stick."""
    m = np.array([-0.015, -0.03, -0.05, -0.07, -0.09, -0.1])
    sd = np.array([0.02, 0.01, 0.004, 0.003, 0.003, 0.003])
    alone = stick_probability(m, sd, OPTS, dt=np.full(5, 1 / 60))          # the default: frame by frame
    chain = stick_probability(m, sd, replace(OPTS, stick_dwell_s=0.3), dt=np.full(5, 1 / 60))
    assert alone[0] > 0.7 and chain[0] < 0.25          # measured 0.80 and 0.19
