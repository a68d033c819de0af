"""Friction coefficients from more sensors: recovery on sliding trials, the
posterior's sd against the information the data carry, the profile's
Gauss-Newton algebra against a dense joint solve, existing trials unchanged,
and the readers of the new files and keys."""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from seatforce import QUANTITIES
from seatforce.cli.main import main
from seatforce.estimation import friction as fr
from seatforce.estimation.constrained import EstimationOptions, _terms
from seatforce.estimation.options import LEGACY
from seatforce.estimation.qp import hessian_blocks
from seatforce import load_trial

from seatforce.kinematics.kalman import smooth_chain
from seatforce.kinematics.measurement import AngleMeasurement
from seatforce import identify
from seatforce.sim import DEFAULT_BODY as BODY, DEFAULT_CHAIR as CHAIR, SimOptions, simulate, write_trial
from helpers.dense import block_tridiagonal
from test_cli_errors import _edit, _refused

ROOT = Path(__file__).resolve().parents[1]
IDX = {q: i for i, q in enumerate(QUANTITIES)}


def _trial(tmp_path, name="t", **kw):
    sim = simulate(SimOptions(**kw))
    d = tmp_path / name
    write_trial(sim, d)
    return sim, load_trial(d)


def _nrmse(ident, sim):
    idx = np.searchsorted(sim.truth["time"], ident.time - 1e-9)
    e = [np.sqrt(np.mean((ident.x[:, k] - sim.truth[q][idx]) ** 2)) / np.ptp(sim.truth[q])
         for k, q in enumerate(QUANTITIES) if np.ptp(sim.truth[q]) > 1]
    return float(np.mean(e))


@pytest.mark.parametrize("sensor", ["F_aT", "F_CN"])
def test_a_measured_sensor_recovers_mu_on_a_sliding_trial(sensor, tmp_path):
    # the paper's push slides throughout; the true coefficients are far from the declared 0.3
    kw = dict(kind="push", seed=3, mu_offset=(0.12, -0.1))
    sim, trial = _trial(tmp_path, measure=(sensor,), **kw)
    ident = identify(trial)
    f = ident.report.friction
    assert f.source == "estimated" and (f.source_B, f.source_C) == ("estimated", "estimated")
    assert abs(f.mu_B - 0.42) < 0.03 and abs(f.mu_C - 0.20) < 0.03, f
    assert f.sd_B < 0.03 and f.sd_C < 0.03
    assert ident.report.force(sensor) is not None
    # F_aN alone cannot tell mu: the prior is kept, and the forces are worse
    sim0, trial0 = _trial(tmp_path, "alone", **kw)
    ident0 = identify(trial0)
    assert ident0.report.friction.source == "prior" and "F_aN alone" in ident0.report.friction.note
    assert "do not identify" in ident0.report.friction.note
    assert _nrmse(ident, sim) < 0.5 * _nrmse(ident0, sim0)


def test_posterior_sd_shrinks_with_more_data_and_is_the_prior_without_information(tmp_path):
    # the same thrust over 1.75 s and 7 s: four times the frames (and slower slips)
    sd = {}
    for T in (1.75, 7.0):
        _, trial = _trial(tmp_path, f"T{T:g}", kind="thrust", seed=4, measure=("F_aT",), duration=T)
        f = identify(trial).report.friction
        sd[T] = (f.sd_B, f.sd_C)
    assert sd[7.0][0] < 0.5 * sd[1.75][0] and sd[7.0][1] < 0.5 * sd[1.75][1]
    assert max(sd[1.75]) < 0.5 * CHAIR.mu_sd
    # asked to estimate from F_aN alone: no information, the prior exactly, and the report says so
    _, trial = _trial(tmp_path, "alone", kind="thrust", seed=4)
    on = replace(EstimationOptions(), estimate_mu="on")
    f = identify(trial, options=on).report.friction
    assert f.source == "prior" and "do not identify" in f.note
    assert (f.mu_B, f.mu_C, f.sd_B, f.sd_C) == (CHAIR.mu_B, CHAIR.mu_C, CHAIR.mu_sd, CHAIR.mu_sd)
    # the seat contact off throughout: mu_B has nothing to act on, mu_C is still estimated
    _, trial = _trial(tmp_path, "lift", kind="liftoff", seed=4, measure=("F_aT",))
    f = identify(trial).report.friction
    assert f.source_B == "prior" and f.mu_B == CHAIR.mu_B and f.sd_B == CHAIR.mu_sd
    assert f.source_C == "estimated" and f.sd_C < 0.5 * CHAIR.mu_sd and "mu_B left at the prior" in f.note


def _small_problem(n=24, mu=(0.25, 0.35), kind="push", start=15):
    """A stretch of a trial with F_aN and F_aT measured (a push: sliding; a thrust from
    frame 65: extension, then the hold's sticking): the QP's terms."""
    sim = simulate(SimOptions(kind=kind, seed=9, measure=("F_aT",)))
    est = smooth_chain(sim.t_frames, sim.angles, AngleMeasurement(BODY, CHAIR, columns=(0, 1, 2)),
                       meas_sd=math.radians(0.5))
    sl = slice(start, start + n)
    xt = np.stack([sim.truth[q][sl] for q in QUANTITIES], 1)
    y = np.full((n, 12), np.nan); v = np.full((n, 12), np.inf)
    rng = np.random.default_rng(0)
    for q in ("F_aN", "F_aT"):
        y[:, IDX[q]] = xt[:, IDX[q]] + rng.normal(0, 2.0, n); v[:, IDX[q]] = 4.0
    args = (est.q[sl], est.dq[sl], est.ddq[sl], est.cov[sl], xt, y, v, BODY, CHAIR, np.ones(n, bool), True,
            np.diff(sim.t_frames[sl]), EstimationOptions())
    T, st, ds_var, _, _ = _terms(*args, mu_B=mu[0], mu_C=mu[1])
    th = np.stack([-T.c_B / mu[0], -T.c_C / mu[1]], 1)            # c = -mu th
    return T, th, np.array(mu)


def _ar1_whitened(z, rho):
    """Innovations of a first-order autoregression z (n,) with lag-one correlations rho (n-1,):
    z_0 and (z_k - rho z_(k-1)) / sqrt(1 - rho^2), independent standard normals under the model."""
    return np.concatenate([z[:1], (z[1:] - rho * z[:-1]) / np.sqrt(1.0 - rho**2)])


@pytest.mark.parametrize("kind, start", [("push", 15), ("thrust", 65)])
def test_profile_gradient_and_information_equal_a_dense_joint_gauss_newton(kind, start):
    T, th, mu = _small_problem(kind=kind, start=start)
    if kind == "thrust":                    # the hold: the persisting static friction couples frames
        assert T.rho_B.max() > 0.5 and T.rho_C.max() > 0.5
    n = T.M.shape[0]
    D, B, g = hessian_blocks(T)
    H = block_tridiagonal(D, B)
    x = np.linalg.solve(H, -g.ravel()).reshape(n, 12)      # the minimiser at mu (no bound active)
    wB, wC = 1 / T.v_B, 1 / T.v_C
    Lw = np.linalg.cholesky(T.W)
    has = np.isfinite(T.y)

    def residuals(z):
        """Every whitened residual of the cost, written plainly, at z = (x, mu_B, mu_C)."""
        X = z[:-2].reshape(n, 12); mB, mC = z[-2:]
        r = [np.einsum("nji,nj->ni", Lw, np.einsum("nij,nj->ni", T.M, X) - T.rhs).ravel(),
             ((X - np.where(has, T.y, 0)) / np.sqrt(np.where(has, T.y_var, 1)))[has],
             _ar1_whitened(np.sqrt(wB) * (X[:, 7] + mB * th[:, 0] * X[:, 6]), T.rho_B),
             _ar1_whitened(np.sqrt(wC) * (X[:, 9] + mC * th[:, 1] * X[:, 8]), T.rho_C),
             ((X[1:] - X[:-1]) / np.sqrt(T.rate_var)).ravel()]
        return np.concatenate(r)

    z = np.concatenate([x.ravel(), mu])
    r0 = residuals(z)
    h = 1e-3
    Jr = np.stack([(residuals(z + h * e) - residuals(z - h * e)) / (2 * h) for e in np.eye(z.size)], 1)
    Hj = Jr.T @ Jr                                         # the joint Gauss-Newton Hessian
    grad = Jr.T @ r0
    Dp = D.copy()
    from seatforce.linalg import cholesky
    d = fr.profile_derivatives(T, x, th, np.eye(2), cholesky(Dp, B))
    np.testing.assert_allclose(d.grad, grad[-2:], rtol=1e-6, atol=1e-6 * np.abs(grad[-2:]).max())
    assert np.abs(grad[:-2]).max() < 1e-6 * np.abs(Jr.T @ np.abs(r0)).max()   # x is the minimiser
    # the profile's information: the Schur complement, i.e. the inverse of the joint inverse's mu block
    info_dense = np.linalg.inv(np.linalg.inv(Hj)[-2:, -2:])
    np.testing.assert_allclose(d.info, info_dense, rtol=1e-5)
    if kind == "push":
        assert d.info[0, 0] > 100 / CHAIR.mu_sd**2      # a sliding stretch with F_aT: far more than the prior


def test_existing_trials_give_the_same_results():
    """The stored numbers (identify before friction estimation existed; later solver-path changes
    move them by ~1e-6 N) hold with the model they were made with (options.LEGACY: the regularised
    friction law, no persistence), to the solver's tolerance (1e-3 N); there, with F_aN alone, the
    friction estimate is off: the run equals one with it switched off, to the bit.  The default
    model keeps the prior too (F_aN alone identifies neither coefficient on a thrust)."""
    ref = np.genfromtxt(ROOT / "tests" / "data" / "thrust_reference.csv", delimiter=",", names=True,
                        skip_header=1)
    trial = load_trial(ROOT / "examples" / "thrust")
    ident = identify(trial, options=LEGACY)
    off = identify(trial, options=replace(LEGACY, estimate_mu="off"))
    assert ident.report.friction.source == "prior"
    for a, b in ((ident.x, off.x), (ident.lo, off.lo), (ident.hi, off.hi)):
        np.testing.assert_array_equal(a, b)
    rows = ref["row"].astype(int)
    for k, q in enumerate(QUANTITIES):
        for arr, suffix in ((ident.x, ""), (ident.lo, "_lo"), (ident.hi, "_hi")):
            np.testing.assert_allclose(arr[rows, k], ref[q + suffix], rtol=1e-6, atol=1e-3, err_msg=q + suffix)
    default = identify(trial).report.friction
    assert default.source == "prior" and "do not identify" in default.note and "F_aN alone" in default.note


def test_offset_model_estimates_one_shared_shift(tmp_path):
    _, trial = _trial(tmp_path, kind="push", seed=5, mu_offset=(0.1, 0.1), measure=("F_aT",))
    f = identify(trial, options=replace(EstimationOptions(), mu_model="offset")).report.friction
    assert f.source == "estimated" and abs(f.mu_B - 0.4) < 0.03
    assert f.mu_B - CHAIR.mu_B == pytest.approx(f.mu_C - CHAIR.mu_C) and f.corr_BC == pytest.approx(1.0)


# ---- the new files and keys ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good") / "trial"
    write_trial(simulate(SimOptions(kind="thrust", duration=2.0, seed=1, measure=("F_aT", "F_CN", "F_BN"))), d)
    return d


def test_every_sensor_file_is_read_with_its_own_noise(good, tmp_path):
    import shutil
    d = tmp_path / "trial"
    shutil.copytree(good, d)
    _edit(d / "trial.toml", "force_sd_N = 5.0", "force_sd_N = 5.0\nF_CN_sd_N = 7.5")
    ident = identify(load_trial(d))
    rep = ident.report
    assert [f.quantity for f in rep.forces] == ["F_aN", "F_aT", "F_CN", "F_BN"]
    assert rep.force("F_CN").sd == 7.5 and rep.force("F_aT").sd == 5.0
    assert np.isfinite(ident.measured.column("F_BN")).all()
    assert rep.friction.source == "estimated"


CASES = {
    "footrest unknown column": (lambda d: _edit(d / "footrest.csv", "F_aT", "F_aX"),
                                ("footrest.csv", "row 1", "unknown column 'F_aX'")),
    "seatback wrong column": (lambda d: _edit(d / "seatback.csv", "F_CN", "F_CT"), ("seatback.csv", "row 1", "F_CT")),
    "seat text": (lambda d: _edit(d / "seat.csv", "\n0.003,", "\n0.003,x"), ("seat.csv", "row 5", "F_BN")),
    "seat time": (lambda d: _edit(d / "seat.csv", "\n0.003,", "\n0.001,"), ("seat.csv", "row 5", "increasing")),
    "named seatback missing": (lambda d: _edit(d / "trial.toml", "[noise]", '[data]\nseatback = "back.csv"\n\n[noise]'),
                               ("[data] seatback", "back.csv")),
    "negative sd": (lambda d: _edit(d / "trial.toml", "force_sd_N = 5.0", "force_sd_N = 5.0\nF_aT_sd_N = -1"),
                    ("[noise] F_aT_sd_N", "> 0")),
    "signals unknown quantity": (lambda d: _edit(d / "trial.toml", "[noise]",
                                                 '[forceplate]\nrate_hz = 1000.0\ngain_N_per_count = 0.05\n'
                                                 'offset_counts = 0\nsignals = { F_xx = "ShearStrain" }\n\n[noise]'),
                                 ("[forceplate] signals.F_xx", "unknown quantity")),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_sensor_input_is_one_line(case, good, tmp_path, capsys):
    import shutil
    d = tmp_path / "trial"
    shutil.copytree(good, d)
    CASES[case][0](d)
    _refused(capsys, tmp_path, d, *CASES[case][1])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(["footrest.csv", "seatback.csv", "seat.csv"]), row=st.integers(0, 40),
       col=st.integers(0, 2), junk=st.sampled_from(["", "nan", "x", "1e", "1,2", "inf", "0x10", "1.5.2", " 3 "]))
def test_any_corrupted_sensor_field_is_refused_cleanly_or_read(good, tmp_path_factory, name, row, col, junk):
    import contextlib
    import io
    import shutil
    d = tmp_path_factory.mktemp("fuzz") / "trial"
    shutil.copytree(good, d)
    lines = (d / name).read_text().splitlines()
    fields = lines[row].split(",")
    fields[min(col, len(fields) - 1)] = junk
    lines[row] = ",".join(fields)
    (d / name).write_text("\n".join(lines) + "\n")
    out = d / "forces.csv"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["identify", str(d), "-o", str(out), "--method", "exact", "--smoother", "poly4"])
    assert rc in (0, 2)
    assert (len(err.getvalue().strip().splitlines()) == 1 and not out.exists()) if rc == 2 else out.exists()


def _shear_dbc(tmp_path):
    from seatforce.sim.raw import shear_dbc_text

    p = tmp_path / "shear.dbc"
    p.write_text(shear_dbc_text())
    return p


def test_can_signals_map_to_quantities_with_their_own_gain(tmp_path, capsys):
    import cantools
    from seatforce.readers.config import load_config

    from seatforce.readers.forceplate import decode_forceplate, mapped_quantities

    dbc = _shear_dbc(tmp_path)
    msg = cantools.database.load_file(str(dbc)).get_message_by_name("FootrestForce")
    raw = [(1000 + k, -200 + 3 * k, 1 if k == 4 else 0) for k in range(10)]
    lines = [f"({1734000000 + k / 1000:.6f}) can0 120#"
             + msg.encode({"Counter": k, "RawStrain": a, "ShearStrain": b, "Status": s}).hex().upper()
             for k, (a, b, s) in enumerate(raw) if k != 6]
    log = tmp_path / "forceplate.log"
    log.write_text("\n".join(lines) + "\n")
    toml = tmp_path / "trial.toml"
    toml.write_text((ROOT / "examples" / "thrust" / "trial.toml").read_text()
                    + '\n[forceplate]\nrate_hz = 1000.0\ngain_N_per_count = 0.05\noffset_counts = 1000\n'
                      f'dbc = "{dbc.name}"\nsignals = {{ F_aT = {{ signal = "ShearStrain", gain_N_per_count = 0.1, '
                      'offset_counts = -10 } }\n')
    cfg = load_config(toml)
    plate = decode_forceplate(log, cfg.forceplate, trial_dir=tmp_path)
    F = mapped_quantities(plate, cfg.forceplate)["F_aT"]
    expect = np.array([0.1 * (-200 + 3 * k + 10) for k in range(10)])
    expect[[4, 6]] = np.nan                      # invalid (Status 1) and lost: never filled
    np.testing.assert_allclose(F, expect, equal_nan=True)
    np.testing.assert_allclose(plate.F_aN[:2], [0.0, 0.05])
    # a signal the DBC does not have: one clear line
    toml.write_text(toml.read_text().replace('signal = "ShearStrain"', 'signal = "Shear"'))
    rc = main(["forceplate", str(log), "--config", str(toml), "-o", str(tmp_path / "f.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "signals.F_aT" in err[0] and "'Shear'" in err[0]


def test_simulate_writes_the_extra_sensors_and_keeps_default_trials(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", str(a), "--seed", "2"]) == 0
    write_trial(simulate(SimOptions(seed=2)), b)
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    for p in a.iterdir():
        assert p.read_bytes() == (b / p.name).read_bytes(), p.name
    c = tmp_path / "c"
    assert main(["simulate", str(c), "--seed", "2", "--measure", "F_aT,F_CN", "--mu-from-prior", "7"]) == 0
    assert (c / "footrest.csv").read_text().splitlines()[0] == "time,F_aN,F_aT"
    assert (c / "seatback.csv").read_text().splitlines()[0] == "time,F_CN"
    # the motion's and F_aN's noise are those of the default trial; the true mu come from the prior
    assert (c / "angles.csv").read_bytes() == (a / "angles.csv").read_bytes()
    f_a = np.genfromtxt(a / "footrest.csv", delimiter=",", names=True)
    truth = np.genfromtxt(c / "truth.csv", delimiter=",", names=True)
    assert truth["mu_B"][0] != CHAIR.mu_B and abs(truth["mu_B"][0] - CHAIR.mu_B) < 5 * CHAIR.mu_sd
    assert f_a.size == np.genfromtxt(c / "footrest.csv", delimiter=",", names=True).size
    assert main(["simulate", str(tmp_path / "d"), "--measure", "F_kx"]) == 2
    assert "--measure" in capsys.readouterr().err


def test_batch_and_sensitivity_report_the_coefficients_and_vary_new_noise_keys(good, tmp_path):
    import tomllib
    from seatforce.batch.run import _locate
    from seatforce.batch.tasks import identify_task, sensitivity_task
    row = identify_task(str(good), str(tmp_path / "out"), "qp", "kalman", False)
    assert row["status"] == "ok" and row["mu_source"] == "estimated" and row["mu_B"] != CHAIR.mu_B
    raw = tomllib.loads((good / "trial.toml").read_text())
    assert "F_aT_sd_N" not in raw["noise"]
    rows = []
    for sd in (2.0, 40.0):
        r = {**raw, "noise": dict(raw["noise"])}
        t, key = _locate(r, "F_aT_sd_N", create=True)
        t[key] = sd
        rows.append(sensitivity_task(str(good), r, {"F_aT_sd_N": sd}, "qp", "kalman"))
    assert all(r["status"] == "ok" and r["friction_estimated"] == 1.0 for r in rows)
    # a noisier shear sensor knows mu less well
    assert rows[1]["friction_sd_B"] > rows[0]["friction_sd_B"]
    with pytest.raises(Exception, match="no such key"):
        _locate(raw, "F_xx_sd_N")


def test_given_coefficients_are_used_as_they_are(tmp_path):
    # live mode's windows take a session's estimate instead of estimating from a few frames
    from seatforce.estimation.problem import ForceProblem
    from seatforce.estimation.estimator import Estimator
    _, trial = _trial(tmp_path, kind="push", seed=3, mu_offset=(0.12, -0.1), measure=("F_aT",))
    ident = identify(trial)
    est = ident.estimate.friction
    meas = trial.measurements
    rows = meas.output_rows()
    problem = ForceProblem.from_config(trial.config).with_noise_from(meas.forces)
    kin = Estimator.for_config(trial.config).motion(meas, rows).kinematic_rows()
    t = meas.t[rows]
    again = problem.estimate(t, kin, problem.bin(t, meas.forces), np.ones(rows.size, bool), friction=est)
    assert again.friction is est
    # the same problem: equal within the solver's tolerance (the bounds differ by 2 sd's last change)
    np.testing.assert_allclose(again.x, ident.x, atol=0.01)
    np.testing.assert_allclose(again.hi - again.lo, ident.hi - ident.lo, atol=0.01)
