"""The independent physics bench (issue 20): seated trials simulated by MuJoCo
(:func:`seatforce.sim.simulate_mujoco`: compliant contacts, elliptic friction
cones, true static friction), identified with the default estimator with
F_aN only, with F_aT too, with the paper's method, and with a seat-back load
cell too (F_aN+F_aT+F_CN: what one more sensor sees); beside the project's
own calibration family (the friction benchmark's trials from
:func:`seatforce.sim.simulate`, true mu drawn from the declared prior).

Each MuJoCo trial is drawn at random (fixed seed) over what a held-out set
varies:

- the kind: thrust, push, rocking, lift-off in turn;
- the body: de Leva from mass 50..110 kg, height 1.55..1.95 m, sex;
- the chair, built around a rest posture drawn for that body: shank 75..85
  deg, thigh 0.5..4 deg from horizontal, B at 0.5..0.75 of the thigh, torso
  55..75 deg, C at 0.5..0.9 of the torso, seat back 80..100 deg, footrest
  10..25 deg (redrawn until the whole motion closes physically);
- the extension 12..22 deg; the true mu_B, mu_C 0.2..0.45 (trial.toml keeps
  0.3 +- 0.1); the person's lean on a sticking contact 0..0.9 of its cone;
- the contact model: edge radius 0.5..2 mm, solref time constant 4..12 ms,
  solimp dmax 0.9..0.99 and width 0.5..2 mm, impratio 10, 30 or 100; PD gains;
- markers (2 mm) in one trial in three, else angles (0.5 deg); F_aN with 5 N.

Printed: median and worst nRMSE (RMSE over the truth's range, mean over the
quantities), pooled 95 % band coverage, negative normal forces, the error
split into frames where both contacts stick and frames where one slides, the
part of the error no equation or sensor sees (``unseen``: :func:`unseen_error`),
and the contact facts (penetration, creep while sticking, contact losses).
Then what the misses are made of: the default estimator again on the same
trials with the true mu in trial.toml ("mu given"), and on the same draw with
nothing leaning on a sticking contact ("no lean": the engine alone decides
the static friction).

    python benchmarks/physics.py [-n 16] [--seed 2020] [--calibration 12]
    python benchmarks/run.py --only physics
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import coverage, negative_normals, nrmse  # noqa: E402
from seatforce import QUANTITIES  # noqa: E402
from seatforce import load_trial  # noqa: E402
from seatforce.errors import TrialError  # noqa: E402
from seatforce.model.anthropometry import body_from_subject  # noqa: E402
from seatforce.model.body import Chair  # noqa: E402
from seatforce.model.chain import chain_state, valid_closure  # noqa: E402
from seatforce.model.dynamics import IDX, equations_of_motion  # noqa: E402
from seatforce import identify  # noqa: E402
from seatforce.sim import ContactParams, EngineOptions, SimOptions, simulate, simulate_mujoco, write_trial  # noqa: E402

KINDS = ("thrust", "push", "rocking", "liftoff")
RUNS = (("default, F_aN", "qp", "kalman", ()), ("default, F_aN+F_aT", "qp", "kalman", ("F_aT",)),
        ("paper: exact+poly4", "exact", "poly4", ()),
        ("default, F_aN+F_aT+F_CN", "qp", "kalman", ("F_aT", "F_CN")))
"""(name, method, smoother, the measured quantities beside F_aN) of each identification; the last
one, with a seat-back load cell too, shows what one more sensor sees."""


def _chair_for(body, rng):
    """A chair built around a rest posture drawn for the body (module docstring);
    returns the chair (prior mu 0.3 +- 0.1) and the rest shank angle (deg)."""
    th1, th2, th3 = (math.radians(rng.uniform(*r)) for r in ((75, 85), (0.5, 4.0), (55, 75)))
    L1, L2, L3 = body.L
    s_B = rng.uniform(0.5, 0.75) * L2
    K = -s_B * np.array([math.cos(th2), math.sin(th2)])
    A = K - L1 * np.array([math.cos(th1), math.sin(th1)])
    H = K + L2 * np.array([math.cos(th2), math.sin(th2)])
    C = H + rng.uniform(0.5, 0.9) * L3 * np.array([math.cos(th3), math.sin(th3)])
    back = math.radians(rng.uniform(80, 100))
    D2 = rng.uniform(0.0, 0.04)
    L_gamma = C[1] / math.sin(back)
    chair = Chair(float(-A[0]), D2, float(-A[1] + D2), float(C[0] - L_gamma * math.cos(back)), float(L_gamma),
                  back, math.radians(rng.uniform(10, 25)), 0.3, 0.3, 0.1)
    return chair, math.degrees(th1)


def _closes(body, chair, rest_deg: float, amp_deg: float, kind: str) -> bool:
    """Whether the whole reference motion closes physically, B 3 cm clear of knee and hip."""
    lo, hi = {"rocking": (rest_deg - 1.3 * amp_deg, rest_deg), "liftoff": (rest_deg - 6 - 0.6 * amp_deg,
              rest_deg - 6)}.get(kind, (rest_deg - amp_deg, rest_deg))
    g = np.radians(np.linspace(lo, hi, 60))[:, None]
    st = chain_state(g, np.zeros_like(g), np.zeros_like(g), body, chair)
    ok = valid_closure(st, body) & (st.s_B > 0.03) & (st.s_B < body.L[1] - 0.03)
    return bool(ok.all() and np.all(np.abs(np.degrees(st.theta[:, 1])) < 45))


def _contact(rng) -> ContactParams:
    """A contact model drawn over the module docstring's ranges (dmin 0: no chatter, docs/physics.md)."""
    return ContactParams(edge_radius_m=rng.uniform(0.5e-3, 2e-3), timeconst_s=rng.uniform(0.004, 0.012),
                         solimp=(0.0, rng.uniform(0.9, 0.99), rng.uniform(0.5e-3, 2e-3), 0.5, 2.0),
                         impratio=float(rng.choice([10.0, 30.0, 100.0])))


def draw_cases(n: int, *, seed: int = 2020) -> list[EngineOptions]:
    """n MuJoCo trials drawn over the module docstring's ranges, F_aT and F_CN
    measured too (each run keeps what it measures: :func:`measuring`)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        kind = KINDS[i % len(KINDS)]
        while True:
            body = body_from_subject(rng.uniform(50, 110), rng.uniform(1.55, 1.95),
                                     str(rng.choice(["male", "female"])))
            chair, rest = _chair_for(body, rng)
            amp = rng.uniform(12, 22)
            if _closes(body, chair, rest, amp, kind):
                break
        mu = rng.uniform(0.2, 0.45, 2)
        kp = rng.uniform(500, 1200)
        so = SimOptions(kind=kind, seed=seed + i, body=body, chair=chair, rest_theta1_deg=round(rest, 3),
                        amplitude_deg=round(amp, 2), mu_offset=(float(mu[0] - 0.3), float(mu[1] - 0.3)),
                        markers=bool(rng.random() < 1 / 3), measure=("F_aT", "F_CN"), name=f"physics{i:02d}_{kind}")
        out.append(EngineOptions(sim=so, contact=_contact(rng), kp=(kp, kp), kd=(kp / 20, kp / 20),
                                 shear=float(rng.uniform(0.0, 0.9))))
    return out


@dataclass(frozen=True)
class Row:
    """One identification of one trial: nRMSE overall and over the frames where
    both contacts stick / one slides; pooled coverage and its frame count."""

    nrmse: float
    stick: float
    slide: float
    cov: float
    frames: int
    neg: int
    secs: float
    cov_stick: tuple[int, int] = (0, 0)     # (inside, all) over (frame, quantity) while sticking
    cov_slide: tuple[int, int] = (0, 0)
    mu_estimated: tuple[bool, bool] = (False, False)    # mu_B, mu_C from the data (else the prior)
    mu_error: tuple[float, float] = (float("nan"), float("nan"))
    stick_time_s: float = float("nan")                 # static friction's persistence the estimate used
    seat_mismatch: int = 0                              # frames whose seat contact differs from the engine's
    unseen: float = float("nan")                        # nRMSE of the error's part no equation or sensor sees


def _split_nrmse(x, truth, time, mask_truth) -> float:
    """nRMSE (module docstring) over the output rows whose truth frame is in the mask."""
    idx = np.searchsorted(truth["time"], time - 1e-9)
    sel = mask_truth[idx]
    if not sel.any():
        return float("nan")
    vals = []
    for k, q in enumerate(QUANTITIES):
        rng = np.ptp(truth[q])
        if rng < 1.0:
            continue
        e = x[sel, k] - truth[q][idx][sel]
        vals.append(np.sqrt(np.mean(np.where(np.isfinite(e), e, rng) ** 2)) / rng)
    return float(np.mean(vals))


def _split_coverage(lo, hi, truth, time, mask_truth) -> tuple[int, int]:
    """(inside, all) of the (row, quantity) pairs whose truth frame is in the mask."""
    if lo is None:
        return (0, 0)
    idx = np.searchsorted(truth["time"], time - 1e-9)
    sel = mask_truth[idx]
    inside = total = 0
    for k, q in enumerate(QUANTITIES):
        if np.ptp(truth[q]) < 1.0:
            continue
        tr = truth[q][idx][sel]
        inside += int(np.sum((tr >= lo[sel, k] - 1e-9) & (tr <= hi[sel, k] + 1e-9)))
        total += tr.size
    return inside, total


def _phases(truth):
    """Frames where every contact in touch sticks, and frames where one slides."""
    if "stick_B" not in truth:                  # the calibration family: slip speeds only
        v = 0.02
        stick = (np.abs(truth["dsB"]) < v) & (np.abs(truth["dsC"]) < v)
        return stick, ~stick
    on_B = truth["contact_B"] > 0
    stick = (truth["stick_C"] > 0) & (~on_B | (truth["stick_B"] > 0))
    return stick, ~stick


def unseen_error(ident, sim) -> float:
    """nRMSE (module docstring) of the part of the error that lies in the null space,
    frame by frame, of the equations of motion at the true kinematics together
    with the measured forces (and F_BN = F_BT = 0 where the estimate has the seat
    contact off): the error no equation and no sensor of the trial sees, which
    only the priors (the friction law, its persistence, mu's prior) decide.  In
    range-normalised coordinates, the projection of each frame's error on that
    null space, over the rows with an estimate (nRMSE counts a row without one
    as an error of the whole range; none of the bench's trials has one)."""
    tr = sim.truth
    idx = np.searchsorted(tr["time"], ident.time - 1e-9)
    ang = [np.stack([tr[f"{d}theta{j}"][idx] for j in (1, 2, 3)], 1) for d in ("", "d", "dd")]
    st = chain_state(*ang, sim.options.body, sim.options.chair, close_torso=False)
    M, _ = equations_of_motion(st, sim.options.body, sim.options.chair)
    X = np.stack([tr[q][idx] for q in QUANTITIES], 1)
    rng = np.array([np.ptp(tr[q]) for q in QUANTITIES])
    use = rng >= 1.0
    scale = np.where(use, rng, 1.0)
    measured = [IDX["F_aN"]] + [IDX[q] for q in sim.extra]
    rows = np.isfinite(ident.x).all(1)
    E = (ident.x - X)[rows] / scale
    M = M[rows]
    seat_on = np.asarray(ident.seat_on, bool)[rows]
    eye = np.eye(len(QUANTITIES))
    part = np.zeros_like(E)
    for k in range(E.shape[0]):
        pinned = measured + ([] if seat_on[k] else [IDX["F_BN"], IDX["F_BT"]])
        _, sv, Vt = np.linalg.svd(np.vstack([M[k], eye[pinned]]) * scale[None, :])
        N = Vt[int(np.sum(sv > 1e-9 * sv[0])):]
        part[k] = N.T @ (N @ E[k])
    return float(np.mean(np.sqrt(np.mean(part[:, use] ** 2, 0))))


def identify_row(sim, d: Path, method: str, smoother: str) -> Row | str:
    """Write, load and identify one trial; a Row, or the refusal's text."""
    write_trial(sim, d)
    t0 = time.perf_counter()
    try:
        ident = identify(load_trial(d), method=method, smoother=smoother)
    except TrialError as exc:
        return f"refused: {exc.problem[:40]}"
    secs = time.perf_counter() - t0
    tr = sim.truth
    e, _ = nrmse(ident.x, tr, tr["time"], ident.time)
    stick, slide = _phases(tr)
    c = coverage(ident.lo, ident.hi, tr, tr["time"], ident.time)[0] if ident.lo is not None else float("nan")
    f = ident.report.friction
    idx = np.searchsorted(tr["time"], ident.time - 1e-9)
    on = tr["contact_B"][idx] > 0 if "contact_B" in tr else np.ones(idx.size, bool)
    return Row(e, _split_nrmse(ident.x, tr, ident.time, stick), _split_nrmse(ident.x, tr, ident.time, slide), c,
               ident.time.size, negative_normals(ident.x), secs,
               _split_coverage(ident.lo, ident.hi, tr, ident.time, stick),
               _split_coverage(ident.lo, ident.hi, tr, ident.time, slide),
               (f.source_B == "estimated", f.source_C == "estimated"),
               (f.mu_B - sim.mu_true[0], f.mu_C - sim.mu_true[1]), getattr(f, "stick_time_s", float("nan")),
               int(np.sum(ident.seat_on != on)), unseen_error(ident, sim))


def measuring(sim, extras=()):
    """The same trial with F_aN and only the extra quantities ``extras`` measured (each has a
    noise stream of its own: the others are unchanged)."""
    extras = tuple(extras)
    return replace(sim, extra={q: sim.extra[q] for q in extras}, options=replace(sim.options, measure=extras))


def _without_aT(sim):
    """The same trial with F_aN only."""
    return measuring(sim)


def run_family(sims, root: Path, label: str, runs=RUNS) -> dict:
    """Identify every trial of a family with each of ``runs``; prints one row per trial."""
    rows = {name: [] for name, *_ in runs}
    for i, sim in enumerate(sims):
        cells = []
        for j, (name, method, smoother, extras) in enumerate(runs):
            s = measuring(sim, [q for q in extras if q in sim.extra])
            r = identify_row(s, root / f"{label}{i:02d}_{j}", method, smoother)
            rows[name].append(r)
            cells.append(r if isinstance(r, str) else f"{r.nrmse:.3f} ({r.stick:.3f}/{r.slide:.3f})")
        print(f"  {sim.options.name:22s} mu {sim.mu_true[0]:.2f}/{sim.mu_true[1]:.2f}  " +
              "  ".join(f"{c:>24s}" for c in cells), flush=True)
    return rows


def _pooled(rows: list[Row], key: str) -> float:
    """Pooled coverage over the (row, quantity) pairs of one phase (NaN without bands)."""
    inside, total = (sum(getattr(r, key)[j] for r in rows) for j in (0, 1))
    return inside / total if total else float("nan")


def _median(values) -> float:
    """Median ignoring NaN (NaN when all are)."""
    a = np.array(values, float)
    return float(np.nanmedian(a)) if np.isfinite(a).any() else float("nan")


def summarise(rows: dict, label: str) -> None:
    """Median and worst nRMSE, the medians over sticking and sliding frames, pooled
    coverage (all, sticking, sliding), negative normal forces, refusals, seconds, and the
    median nRMSE of the error's part no equation or sensor sees (:func:`unseen_error`)."""
    print(f"{label}: {'':21s}{'median':>8s}{'worst':>8s}{'stick med':>10s}{'slide med':>10s}"
          f"{'coverage':>10s}{'stick':>7s}{'slide':>7s}{'neg':>5s}{'refused':>8s}{'s/trial':>8s}{'unseen':>8s}")
    for name, rs in rows.items():
        ok = [r for r in rs if isinstance(r, Row)]
        e = np.array([r.nrmse for r in ok])
        frames = sum(r.frames for r in ok if np.isfinite(r.cov))
        cov = sum(r.cov * r.frames for r in ok if np.isfinite(r.cov)) / frames if frames else float("nan")
        print(f"  {name:28s}{np.median(e):8.3f}{e.max():8.3f}{_median([r.stick for r in ok]):10.3f}"
              f"{_median([r.slide for r in ok]):10.3f}{cov:10.3f}{_pooled(ok, 'cov_stick'):7.3f}"
              f"{_pooled(ok, 'cov_slide'):7.3f}{sum(r.neg for r in ok):5d}{len(rs) - len(ok):8d}"
              f"{np.mean([r.secs for r in ok]):8.2f}{_median([r.unseen for r in ok]):8.3f}")


def friction_summary(rows: dict) -> None:
    """Per run: the coefficients estimated from the data (and their largest error), the persistence of
    static friction each recording chose, and the frames whose seat contact the rule got wrong."""
    for name, method, *_ in RUNS:
        ok = [r for r in rows.get(name, []) if isinstance(r, Row)]
        if method != "qp" or not ok:
            continue
        est = [abs(r.mu_error[j]) for r in ok for j in range(2) if r.mu_estimated[j]]
        taus = {}
        for r in ok:
            if np.isfinite(r.stick_time_s):         # (an estimator without the persistence: none)
                taus[r.stick_time_s] = taus.get(r.stick_time_s, 0) + 1
        print(f"  {name:28s} mu from the data: B {sum(r.mu_estimated[0] for r in ok)}/{len(ok)}, C "
              f"{sum(r.mu_estimated[1] for r in ok)}/{len(ok)}" + (f" (|error| max {max(est):.3f})" if est else "")
              + "; persistence " + (", ".join(f"{t:g} s x{k}" for t, k in sorted(taus.items())) or "-")
              + f"; seat-contact frames wrong {sum(r.seat_mismatch for r in ok)}")


def contact_summary(sims) -> None:
    """The engine's contact facts over the MuJoCo trials (docs/physics.md)."""
    f = [s.config["facts"][k] for s in sims for k in ("B", "C")]
    losses = sum(x["contact_losses"] for s in sims for k, x in s.config["facts"].items()
                 if not (k == "B" and s.options.kind == "liftoff"))
    stick = [100 * s.config["facts"][k]["stick_share_in_contact"] for s in sims if s.options.kind == "thrust"
             for k in ("B", "C")]
    print(f"contacts: penetration max {max(x['penetration_max_mm'] for x in f):.3f} mm, lever off the line max "
          f"{max(x['lever_max_mm'] for x in f):.2f} mm; creep while sticking RMS median "
          f"{_median([x['stick_slip_rms_mm_s'] for x in f]):.3f} mm/s (largest "
          f"{np.nanmax([x['stick_slip_max_mm_s'] for x in f]):.1f}); contact losses outside lift-off {losses}; "
          f"chatter index max {max(x['chatter_N'] for x in f):.2f} N; sticking in thrusts "
          f"{min(stick, default=np.nan):.0f}..{max(stick, default=np.nan):.0f} % of the contact time")


def _mu_given(sim):
    """The same trial with trial.toml's prior at the true coefficients (sd 0.005): the oracle
    that shows what mu's identifiability costs with F_aN alone."""
    c = replace(sim.options.chair, mu_B=float(sim.mu_true[0]), mu_C=float(sim.mu_true[1]), mu_sd=0.005)
    return replace(sim, options=replace(sim.options, chair=c, mu_offset=(0.0, 0.0)))


def bench_physics(n: int = 16, *, seed: int = 2020, calibration: int = 12) -> dict:
    """Simulate, identify and print (module docstring); returns the rows per family and run."""
    from friction import friction_suite
    root = Path(tempfile.mkdtemp(prefix="seatforce-physics-"))
    print(f"\n== physics: {n} MuJoCo trials ({', '.join(KINDS)} in turn; bodies, chairs, mu 0.2..0.45, contact "
          f"parameters drawn, seed {seed}) beside {calibration} of the calibration family (simulate, mu from the "
          "prior) ==")
    print("  nRMSE per trial (sticking frames / sliding frames):", "  ".join(f"{name:>24s}" for name, *_ in RUNS))
    t0 = time.perf_counter()
    sims = [simulate_mujoco(o) for o in draw_cases(n, seed=seed)]
    t_sim = (time.perf_counter() - t0) / max(n, 1)
    mj = run_family(sims, root, "mujoco")
    cal = {}
    if calibration > 0:
        print("  -- calibration family --")
        cal = run_family([simulate(replace(o, measure=("F_aT", "F_CN"))) for o in friction_suite(calibration)],
                         root, "cal")
    summarise(mj, "MuJoCo")
    friction_summary(mj)
    if cal:
        summarise(cal, "calibration family")
        friction_summary(cal)
    contact_summary(sims)
    print("  -- what the misses are made of (the default estimator) --")
    defaults = RUNS[:2]
    print("  the true mu in trial.toml (sd 0.005):")
    given = run_family([_mu_given(s) for s in sims], root, "mugiven", defaults)
    print("  the engine's own static friction (no lean on a sticking contact, shear 0):")
    free = run_family([simulate_mujoco(replace(o, shear=0.0)) for o in draw_cases(n, seed=seed)], root, "nolean",
                      defaults)
    summarise(given, "MuJoCo, mu given")
    summarise(free, "MuJoCo, no lean")
    print(f"MuJoCo: {t_sim:.2f} s per trial to simulate; before issue 20's estimator (options.LEGACY) this "
          "bench gave 0.091 / 0.237 / coverage 0.903 with F_aN only, 0.023 / 0.043 / 0.932 with F_aT, calibration "
          "family 0.085 / 0.014")
    return {"mujoco": mj, "calibration": cal, "mu_given": given, "no_lean": free}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("-n", type=int, default=16)
    ap.add_argument("--seed", type=int, default=2020)
    ap.add_argument("--calibration", type=int, default=12)
    a = ap.parse_args(argv)
    bench_physics(a.n, seed=a.seed, calibration=a.calibration)


if __name__ == "__main__":
    main()
