"""The MuJoCo bench (seatforce.sim.engine): its truth is physics the model can
be checked against, and its trials are ordinary trial folders."""
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="mujoco is not installed (the [sim] extra)")

from seatforce import QUANTITIES  # noqa: E402
from seatforce.estimation.exact import solve_tied  # noqa: E402
from seatforce import load_trial  # noqa: E402
from seatforce.model import chain_state, equations_of_motion  # noqa: E402
from seatforce import identify  # noqa: E402
from seatforce.sim import ContactParams, EngineOptions, SimOptions, simulate_mujoco, write_trial  # noqa: E402
from seatforce.sim.engine import run_engine  # noqa: E402

THRUST = EngineOptions(sim=SimOptions(kind="thrust", seed=7, mu_offset=(0.12, -0.08), measure=("F_aT",)),
                       shear=0.6)
LIFTOFF = EngineOptions(sim=SimOptions(kind="liftoff", seed=8, markers=True))


@pytest.fixture(scope="module")
def thrust():
    return simulate_mujoco(THRUST)


@pytest.fixture(scope="module")
def liftoff():
    return simulate_mujoco(LIFTOFF)


def _eq1(sim):
    """M x - rhs of eq. (1) with the engine's own kinematics and forces."""
    tr, o = sim.truth, sim.options
    th, dth, ddth = (np.stack([tr[f"{p}{k}"] for k in (1, 2, 3)], 1) for p in ("theta", "dtheta", "ddtheta"))
    st = chain_state(th, dth, ddth, o.body, o.chair, close_torso=False)
    M, rhs = equations_of_motion(st, o.body, o.chair)
    x = np.stack([tr[q] for q in QUANTITIES], 1)
    return M, rhs, x, np.einsum("nij,nj->ni", M, x) - rhs


@pytest.mark.parametrize("name", ["thrust", "liftoff"])
def test_truth_satisfies_eq1_with_the_engines_accelerations(name, request):
    """Force rows exactly; moment rows up to the tangential force's lever off the
    segment line (edge radius + penetration), which eq. (1) does not carry."""
    sim = request.getfixturevalue(name)
    tr = sim.truth
    _, _, _, res = _eq1(sim)
    force_rows = [0, 1, 3, 4, 6, 7]
    assert np.abs(res[:, force_rows]).max() < 1e-9     # N
    assert np.abs(res[:, 2]).max() < 1e-9              # N m; the shank has no contact of its own
    r = sim.config["contact"]["edge_radius_m"]
    pen = max(f["penetration_max_mm"] for f in sim.config["facts"].values()) * 1e-3
    lever = r + pen
    assert np.all(np.abs(res[:, 5]) <= lever * np.abs(tr["F_BT"]) + 1e-6)
    assert np.all(np.abs(res[:, 8]) <= lever * np.abs(tr["F_CT"]) + 1e-6)
    assert np.abs(res[:, 8]).max() > 0.1 * lever * np.abs(tr["F_CT"]).max()   # the lever is real, the bound tight


def test_joint_reactions_and_slip_agree_with_independent_readings():
    """cfrc_int's moments at the joints are the motor torques (and nothing at the
    ankle pin); the engine's slip velocity at the contacts is MODEL.md's ds/dt."""
    opts = replace(THRUST, sim=replace(THRUST.sim, duration=2.0))
    _, rec, _, _, _ = run_engine(opts, (0.4, 0.25))
    assert np.abs(rec.M_joint[:, 0]).max() < 1e-8
    np.testing.assert_allclose(rec.M_joint[:, 1:], rec.tau, atol=1e-8)
    st = chain_state(rec.theta, rec.dtheta, rec.ddtheta, opts.sim.body, opts.sim.chair, close_torso=False)
    for slip, ds in ((rec.slip_B, st.ds_B), (rec.slip_C, st.ds_C)):
        on = np.isfinite(slip)
        assert on.mean() > 0.99
        assert np.abs(slip[on] - ds[on]).max() < 2e-3        # m/s; the contact point moves with the penetration


def test_exact_solve_on_true_kinematics_reproduces_the_truth_while_sliding(thrust):
    """Where the model's assumptions hold (both contacts sliding: F_T = -mu F_N
    sign(ds)), the paper's G2 solve with the true F_aN gives the engine's forces."""
    tr = thrust.truth
    M, rhs, x, _ = _eq1(thrust)
    mu_B, mu_C = thrust.mu_true
    xs, _ = solve_tied(M, rhs, c_B=-mu_B * np.sign(tr["dsB"]), c_C=-mu_C * np.sign(tr["dsC"]),
                       known={"F_aN": tr["F_aN"]})
    slide = (tr["stick_B"] == 0) & (tr["stick_C"] == 0) & (tr["contact_B"] == 1)
    assert slide.sum() > 40
    err = np.abs(xs - x)[slide].max(0) / np.ptp(x, 0)
    assert err.max() < 0.01, dict(zip(QUANTITIES, err.round(4)))
    stick = tr["stick_B"] == 1
    assert np.all(np.abs(tr["F_BT"][stick]) < mu_B * tr["F_BN"][stick])   # there the tie would be wrong


def test_contacts_stick_inside_the_cone_slide_on_its_edge_and_do_not_chatter(thrust):
    tr = thrust.truth
    mu_B, mu_C = thrust.mu_true
    for k, mu in (("B", mu_B), ("C", mu_C)):
        f = thrust.config["facts"][k]
        assert f["contact_share"] == 1.0 and f["contact_losses"] == 0
        assert f["stick_share"] > 0.4                        # rests and the hold
        assert f["stick_slip_switches"] <= 6                 # stick, slide, stick, slide, stick: no rattling
        assert f["chatter_N"] < 1.0
        assert f["penetration_max_mm"] < 1.0
        assert f["stick_slip_rms_mm_s"] < 0.5                # creep while sticking
        ratio = np.abs(tr[f"F_{k}T"]) / (mu * tr[f"F_{k}N"])
        sliding = tr[f"stick_{k}"] == 0
        np.testing.assert_allclose(ratio[sliding], 1.0, atol=2e-3)
        assert np.all(np.sign(tr[f"F_{k}T"][sliding]) == -np.sign(tr[f"ds{k}"][sliding]))
        assert np.abs(tr[f"ds{k}"][~sliding]).max() < 5e-3


@pytest.mark.parametrize("name", ["thrust", "liftoff"])
def test_no_negative_normal_force_and_friction_inside_the_cone(name, request):
    sim = request.getfixturevalue(name)
    tr = sim.truth
    for q in ("F_aN", "F_BN", "F_CN"):
        assert tr[q].min() >= 0.0, q
    for k, mu in zip("BC", sim.mu_true):
        assert np.all(np.abs(tr[f"F_{k}T"]) <= mu * tr[f"F_{k}N"] * (1 + 1e-6) + 1e-9)


def test_liftoff_clears_the_seat_edge_and_comes_back(liftoff):
    tr = liftoff.truth
    off = tr["contact_B"] == 0
    assert 0.2 < off.mean() < 0.8
    assert np.sum(np.diff(off.astype(int)) != 0) == 2         # lifts once, lands once
    assert tr["gap_B"].max() > 0.01
    assert np.all(tr["F_BN"][off] == 0.0) and np.all(tr["F_BT"][off] == 0.0)
    assert liftoff.config["facts"]["C"]["contact_losses"] == 0


def test_deterministic_for_a_seed():
    o = EngineOptions(sim=SimOptions(kind="rocking", seed=3, duration=1.5, gaps=1, outliers=1), shear=0.5)
    a, b = simulate_mujoco(o), simulate_mujoco(o)
    np.testing.assert_array_equal(a.angles, b.angles)
    np.testing.assert_array_equal(a.force, b.force)
    for k in a.truth:
        np.testing.assert_array_equal(a.truth[k], b.truth[k])
    c = simulate_mujoco(replace(o, sim=replace(o.sim, seed=4)))
    assert not np.array_equal(a.force, c.force)


def test_written_folder_loads_and_identifies(thrust, liftoff, tmp_path):
    """trial.toml keeps the declared prior mu while the truth differs; the folder
    identifies with the default estimator (F_aN and F_aT measured)."""
    for name, sim in (("thrust", thrust), ("liftoff", liftoff)):
        d = tmp_path / name
        write_trial(sim, d)
        text = (d / "trial.toml").read_text()
        assert "mu_B = 0.3" in text and 'mode = "' + ("auto" if name == "liftoff" else "on") + '"' in text
        assert (d / ("markers.csv" if name == "liftoff" else "angles.csv")).is_file()
        ident = identify(load_trial(d))
        idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
        err = [np.sqrt(np.mean((ident.x[:, k] - sim.truth[q][idx]) ** 2)) / np.ptp(sim.truth[q])
               for k, q in enumerate(QUANTITIES) if np.ptp(sim.truth[q]) > 1.0]
        assert np.mean(err) < (0.05 if name == "thrust" else 0.1), (name, np.mean(err))
    assert thrust.mu_true != (0.3, 0.3)
    assert "F_aT" in (tmp_path / "thrust" / "footrest.csv").read_text().splitlines()[0]


@pytest.mark.parametrize("change, words", [
    (dict(sim=SimOptions(kind="walk")), "unknown kind"),
    (dict(sim=SimOptions(measure=("F_kx",))), "cannot measure F_kx"),
    (dict(shear=1.2), "shear"),
    (dict(contact=ContactParams(timestep_s=0.004)), "timestep_s"),
])
def test_bad_options_are_refused_by_name(change, words):
    with pytest.raises(ValueError, match=words):
        simulate_mujoco(replace(EngineOptions(), **change))


def test_importing_seatforce_sim_does_not_import_mujoco():
    code = "import sys, seatforce, seatforce.sim; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_benchmarks_unseen_error_is_the_part_no_equation_or_sensor_sees(thrust):
    """benchmarks/physics.py's unseen_error: an error along each frame's null space
    of eq. (1) and the measured forces counts whole; one the equations see counts nothing."""
    from pathlib import Path
    from types import SimpleNamespace
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from physics import unseen_error
    from common import nrmse
    M, _, x, _ = _eq1(thrust)
    tr = thrust.truth
    rng = np.where(np.array([np.ptp(tr[q]) for q in QUANTITIES]) >= 1.0,
                   np.array([np.ptp(tr[q]) for q in QUANTITIES]), 1.0)
    eye = np.eye(len(QUANTITIES))
    free, seen = np.zeros_like(x), np.zeros_like(x)
    g = np.random.default_rng(3)
    for k in range(x.shape[0]):
        A = np.vstack([M[k], eye[[0, 1]]]) * rng[None, :]         # F_aN, F_aT measured
        _, sv, Vt = np.linalg.svd(A)
        r = int(np.sum(sv > 1e-9 * sv[0]))
        free[k] = rng * (Vt[r:].T @ g.normal(size=Vt.shape[0] - r)) * 0.05
        seen[k] = rng * (Vt[:r].T @ g.normal(size=r)) * 0.05
    on = np.ones(x.shape[0], bool)
    for delta, expect in ((free, nrmse(x + free, tr, tr["time"], tr["time"])[0]), (seen, 0.0)):
        ident = SimpleNamespace(time=tr["time"], x=x + delta, seat_on=on)
        assert unseen_error(ident, thrust) == pytest.approx(expect, abs=1e-9)
