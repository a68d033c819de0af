"""Friction coefficients from more sensors: identify on simulated trials whose
true mu_B, mu_C are drawn from the prior trial.toml declares (0.3 +- 0.1),
with F_aN alone and with the footrest's shear F_aT and/or the seat back's
normal force F_CN measured (5 N noise each).

    python benchmarks/run.py --only friction
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common import coverage, nrmse
from seatforce import load_trial

from seatforce import identify
from seatforce.sim import SimOptions, simulate, write_trial

SENSORS = ((), ("F_aT",), ("F_CN",), ("F_aT", "F_CN"))
KINDS = ("thrust", "push", "rocking")
SLIDE_FRACTION = 0.25     # a contact "slides" in a trial when it does for at least this share of its frames
MU_TOL = 0.05


def friction_suite(n: int = 20):
    """n trial options (kinds in turn), each with its own true coefficients from the prior."""
    return [SimOptions(kind=KINDS[i % len(KINDS)], seed=700 + i, mu_from_prior=800 + i, name=f"friction{i:02d}")
            for i in range(n)]


def _slides(sim):
    v = 0.02
    return (float(np.mean(np.abs(sim.truth["dsB"]) > v)), float(np.mean(np.abs(sim.truth["dsC"]) > v)))


def run_case(opts, root: Path):
    sim = simulate(opts)
    d = root / f"{opts.name}_{'_'.join(opts.measure) or 'F_aN'}"
    write_trial(sim, d)
    t0 = time.perf_counter()
    ident = identify(load_trial(d))
    secs = time.perf_counter() - t0
    e, _ = nrmse(ident.x, sim.truth, sim.truth["time"], ident.time)
    c, _ = coverage(ident.lo, ident.hi, sim.truth, sim.truth["time"], ident.time)
    fr = ident.report.friction
    err = (fr.mu_B - sim.mu_true[0], fr.mu_C - sim.mu_true[1])
    return dict(nrmse=e, cov=c, frames=ident.time.size, err=err, sd=(fr.sd_B, fr.sd_C),
                src=(fr.source_B, fr.source_C), source=fr.source, note=fr.note, slides=_slides(sim), secs=secs,
                mu_true=sim.mu_true,
                fallback=bool(ident.report.solver.fallback))


def bench_friction(n: int = 20):
    suite = friction_suite(n)
    root = Path(tempfile.mkdtemp(prefix="seatforce-friction-"))
    print(f"\n== friction: {n} simulated trials ({', '.join(KINDS)} in turn), true mu_B, mu_C drawn from the "
          "declared prior 0.3 +- 0.1; 5 N noise on every measured force ==")
    rows = {}
    with tqdm(total=n * len(SENSORS), desc="identify", unit="trial", leave=False) as bar:
        for sensors in SENSORS:
            res = []
            for o in suite:
                res.append(run_case(replace(o, measure=sensors), root))
                bar.update(1)
            rows[sensors] = res
    head = (f"{'measured':18s}{'nRMSE med':>10s}{'worst':>7s}{'cov pooled':>11s}{'lowest':>7s}"
            f"{'|err mu_B| med':>15s}{'max':>6s}{'|err mu_C| med':>15s}{'max':>6s}{'z rms':>7s}"
            f"{'sliding: trials':>16s}{'estimated':>10s}{'fallbacks':>10s}{'s/trial':>8s}")
    print(head)
    for sensors, res in rows.items():
        e = np.array([r["nrmse"] for r in res])
        cov = sum(r["cov"] * r["frames"] for r in res) / sum(r["frames"] for r in res)
        low = min(r["cov"] for r in res)
        err = np.abs(np.array([r["err"] for r in res]))
        est = [(r["src"][j] == "estimated") for r in res for j in range(2)]
        z = [r["err"][j] / r["sd"][j] for r in res for j in range(2) if r["src"][j] == "estimated"]
        # trials whose contacts slide for >= 1/4 of the trial: every such contact's mu within 0.05
        ok = [all(abs(r["err"][j]) <= MU_TOL for j in range(2) if r["slides"][j] >= SLIDE_FRACTION)
              for r in res if max(r["slides"]) >= SLIDE_FRACTION]
        label = "+".join(("F_aN",) + sensors)
        zr = f"{np.sqrt(np.mean(np.square(z))):.2f}" if z else "-"
        print(f"{label:18s}{np.median(e):10.3f}{e.max():7.3f}{cov:11.3f}{low:7.3f}"
              f"{np.median(err[:, 0]):15.3f}{err[:, 0].max():6.3f}{np.median(err[:, 1]):15.3f}{err[:, 1].max():6.3f}"
              f"{zr:>7s}{f'{sum(ok)}/{len(ok)}':>16s}{f'{sum(est)}/{len(est)}':>10s}"
              f"{sum(r['fallback'] for r in res):10d}{np.mean([r['secs'] for r in res]):8.2f}")
    first = rows[()][0]
    print(f"F_aN alone, the report says: source {first['source']!r}: {first['note']}")
    print("z rms: root mean square of (estimate - truth) / posterior sd over the estimated coefficients "
          "(1 = honest sd);\nsliding: of the trials whose contacts slide >= 1/4 of the trial, those with every such "
          "contact's mu within 0.05 of the truth; estimated: coefficients estimated from the data / all")
    fig = plot_friction(rows, root / "friction.png")
    print(f"figure: {fig}")
    compare_methods(suite[:6], root)
    return rows


def plot_friction(rows, path: Path) -> Path:
    """The coefficients used against the true ones (95 % bars), per sensor set."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(13, 3.6))
    axes = fig.subplots(1, len(SENSORS))
    for ax, (sensors, res) in zip(axes, rows.items()):
        mu_true = np.array([r["mu_true"] for r in res])
        for j, (name, mk) in enumerate((("mu_B", "o"), ("mu_C", "s"))):
            est = mu_true[:, j] + np.array([r["err"][j] for r in res])
            sd = np.array([r["sd"][j] for r in res])
            ax.errorbar(mu_true[:, j], est, yerr=1.96 * sd, fmt=mk, ms=3, lw=0.8, capsize=2, label=name)
        ax.plot([0.0, 0.6], [0.0, 0.6], "k-", lw=0.6)
        e = np.median([r["nrmse"] for r in res])
        ax.set_title(f"{'+'.join(('F_aN',) + sensors)}: nRMSE median {e:.3f}", fontsize=9)
        ax.set_xlabel("true mu"); ax.set_xlim(0.0, 0.6); ax.set_ylim(0.0, 0.6)
    axes[0].set_ylabel("mu used (95 % band)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def compare_methods(suite, root: Path):
    """Gauss-Newton on the profile posterior against alternating minimisation
    (forces with mu fixed, mu with the forces fixed), F_aN + F_aT measured."""
    import re
    from seatforce.estimation.constrained import EstimationOptions
    print(f"\n-- how to find mu ({len(suite)} trials, F_aN+F_aT): steps to |step| < 1e-4 without the bounds "
          "(block-tridiagonal solves) and with them (one QP each), seconds, largest |mu error| --")
    for method, iters in (("gauss-newton", 12), ("alternating", 100)):
        opts = replace(EstimationOptions(), mu_method=method, mu_max_iter=iters)
        free, qps, secs, errs, unconv = [], [], [], [], 0
        for o in suite:
            sim = simulate(replace(o, measure=("F_aT",)))
            d = root / f"{o.name}_method"
            write_trial(sim, d)
            trial = load_trial(d)
            t0 = time.perf_counter()
            fr = identify(trial, options=opts).report.friction
            secs.append(time.perf_counter() - t0)
            m = re.search(r"(\d+) steps without the bounds, (\d+) with them", fr.note)
            free.append(int(m[1])); qps.append(int(m[2]))
            unconv += "not converged" in fr.note
            errs.append(max(abs(fr.mu_B - sim.mu_true[0]), abs(fr.mu_C - sim.mu_true[1])))
        print(f"{method:14s} steps without bounds median {np.median(free):.0f} (max {max(free)}), QP steps median "
              f"{np.median(qps):.0f} (max {max(qps)}), not converged {unconv}, {np.mean(secs):.2f} s/trial "
              f"(identify), |mu error| max {max(errs):.3f}")
