"""The paper's case 2 swept over what a held-out set of one-angle trials varies.

Each trial measures one angle (theta2, the paper's Fig. 9, or theta1) of a
seated thrust, rocking or push, with the thigh 0..3 deg from horizontal at
rest; drawn at random (fixed seed) over

- the measured angle: theta2 (2 in 3) or theta1;
- the thigh length 0.40..0.45 m (with the seat edge B nearer the hip or the
  knee: the mirror image of the rest posture across the horizontal thigh is a
  physical posture or not);
- the seat height L_alpha 0.45..0.47 m (the knee's highest point level with
  B, above it or below: the thigh's most level posture is 0 deg, below 0 or
  above it);
- the thigh's angle at rest 0..3 deg (the rest shank angle solved for it, on
  the extending side of the most level posture; at most that level);
- the angle noise 0.3..1.0 deg, given in trial.toml (5 in 6) or estimated;
- the kind (thrust, rocking, push), the extension amplitude 10..25 deg, the seed.

Both ``seatforce identify`` defaults and ``--method exact --smoother poly4``
run on each: refusals, nRMSE, band coverage, whether poly4 reports where the
angle lay beyond the physical postures.

    python benchmarks/case2.py [-n 240] [--csv OUT.csv]
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import coverage, nrmse  # noqa: E402
from seatforce import load_trial  # noqa: E402
from seatforce.errors import TrialError  # noqa: E402
from seatforce.model.chain import chain_state, physical_intervals  # noqa: E402
from seatforce import identify  # noqa: E402
from seatforce.sim import DEFAULT_BODY, DEFAULT_CHAIR, SimOptions, simulate, write_trial  # noqa: E402

NRMSE_MAX = 0.12
COVERAGE_MIN = 0.85


@dataclass(frozen=True)
class Case:
    """One drawn trial of the sweep."""

    one: str
    thigh_m: float
    L_alpha_m: float
    rest_thigh_deg: float
    sd_deg: float
    sd_given: bool
    kind: str
    amplitude_deg: float
    seed: int

    def geometry(self):
        body = replace(DEFAULT_BODY, thigh=replace(DEFAULT_BODY.thigh, length_m=self.thigh_m))
        chair = replace(DEFAULT_CHAIR, L_alpha=self.L_alpha_m)
        return body, chair

    def rest_theta1_deg(self) -> float:
        """The rest shank angle (deg) whose thigh angle is rest_thigh_deg, on the
        extending side (theta1 below the most level posture), or the most level
        posture when the chain never gets that level."""
        body, chair = self.geometry()
        iv = physical_intervals(body, chair)
        g = np.radians(np.linspace(60.0, 100.0, 4001))
        g = g[(g > iv[0, 0]) & (g < iv[0, 1])]
        th2 = np.degrees(chain_state(g[:, None], np.zeros((g.size, 1)), np.zeros((g.size, 1)),
                                     body, chair).theta[:, 1])
        k = int(np.argmin(th2))                      # the most level posture
        side, vals = g[: k + 1], th2[: k + 1]        # theta2 falls as theta1 rises towards it
        if self.rest_thigh_deg <= vals[-1]:
            return float(np.degrees(side[-1]))
        return float(np.degrees(np.interp(self.rest_thigh_deg, vals[::-1], side[::-1])))

    def options(self) -> SimOptions:
        body, chair = self.geometry()
        return SimOptions(kind=self.kind, seed=self.seed, one_angle=self.one, body=body, chair=chair,
                          rest_theta1_deg=self.rest_theta1_deg(), angle_sd_deg=self.sd_deg,
                          amplitude_deg=self.amplitude_deg)


def draw_cases(n: int, *, seed: int = 2026) -> list[Case]:
    """n trials drawn at random over the sweep's ranges (module docstring)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        out.append(Case(one="theta1" if rng.random() < 1 / 3 else "theta2",
                        thigh_m=round(float(rng.uniform(0.40, 0.45)), 3),
                        L_alpha_m=round(float(rng.choice([0.45, 0.46, 0.46, 0.47])), 3),
                        rest_thigh_deg=round(float(rng.uniform(0.0, 3.0)), 2),
                        sd_deg=round(float(rng.uniform(0.3, 1.0)), 2),
                        sd_given=bool(rng.random() < 5 / 6),
                        kind=str(rng.choice(["thrust", "rocking", "push"])),
                        amplitude_deg=round(float(rng.uniform(10.0, 25.0)), 1),
                        seed=1000 + i))
    return out


@dataclass(frozen=True)
class Outcome:
    case: Case
    refused: str | None          # the default's refusal, if any
    nrmse: float
    coverage: float
    theta1_err_deg: float        # largest |theta1 - truth| of the default
    poly4_refused: str | None
    poly4_beyond: bool           # poly4 reported where the angle lay beyond the physical postures

    @property
    def miss(self) -> bool:
        return self.refused is not None or not (self.nrmse <= NRMSE_MAX and self.coverage >= COVERAGE_MIN)


def run_case(case: Case, root: Path) -> Outcome:
    sim = simulate(case.options())
    d = root / f"case{case.seed}"
    write_trial(sim, d)
    if not case.sd_given:
        toml = d / "trial.toml"
        toml.write_text("".join(ln for ln in toml.read_text().splitlines(True) if not ln.startswith("angle_sd_deg")))
    tr = load_trial(d)
    truth, tt = sim.truth, sim.truth["time"]
    refused, e, c, err = None, math.nan, math.nan, math.nan
    try:
        ident = identify(tr)
        e, _ = nrmse(ident.x, truth, tt, ident.time)
        c = coverage(ident.lo, ident.hi, truth, tt, ident.time)[0]
        idx = np.searchsorted(tt, ident.time - 1e-9)
        err = float(np.degrees(np.max(np.abs(ident.state.theta[:, 0] - truth["theta1"][idx]))))
    except TrialError as exc:
        refused = exc.problem
    p_ref, beyond = None, False
    try:
        paper = identify(tr, method="exact", smoother="poly4")
        beyond = any("beyond every physical posture" in w for w in paper.report.warnings)
    except TrialError as exc:
        p_ref = exc.problem
    return Outcome(case, refused, e, c, err, p_ref, beyond)


def run_sweep(cases, *, progress: bool = True) -> list[Outcome]:
    root = Path(tempfile.mkdtemp(prefix="seatforce-case2-"))
    it = cases
    if progress:
        from tqdm import tqdm
        it = tqdm(cases, desc="case-2 sweep", file=sys.stderr)
    return [run_case(c, root) for c in it]


BINS = {
    "measured": lambda c: c.one,
    "kind": lambda c: c.kind,
    "thigh length": lambda c: "0.40-0.42 m" if c.thigh_m < 0.42 else "0.42-0.45 m",
    "seat height": lambda c: f"L_alpha {c.L_alpha_m:.2f} m",
    "thigh at rest": lambda c: ("0-0.5 deg" if c.rest_thigh_deg < 0.5 else
                                "0.5-1.5 deg" if c.rest_thigh_deg < 1.5 else "1.5-3 deg"),
    "noise": lambda c: ("0.3-0.5 deg" if c.sd_deg < 0.5 else "0.5-0.75 deg" if c.sd_deg < 0.75 else
                        "0.75-1 deg"),
    "noise level": lambda c: "given" if c.sd_given else "estimated",
    "amplitude": lambda c: "10-17 deg" if c.amplitude_deg < 17.5 else "17-25 deg",
}


def table(outcomes) -> str:
    """Counts per setting: trials, default refused, nRMSE > 0.12, coverage < 0.85,
    poly4 refused, poly4 reporting the angle beyond the physical postures; and
    the medians."""
    head = (f"{'setting':28s}{'n':>5s}{'refused':>9s}{'nRMSE>':>8s}{'cov<':>6s}{'miss':>6s}"
            f"{'poly4 ref':>10s}{'p4 beyond':>10s}{'med nRMSE':>10s}{'med cov':>8s}")
    lines = [head]

    def row(label, group):
        ok = [o for o in group if o.refused is None]
        lines.append(f"{label:28s}{len(group):5d}{sum(o.refused is not None for o in group):9d}"
                     f"{sum(o.nrmse > NRMSE_MAX for o in ok):8d}{sum(o.coverage < COVERAGE_MIN for o in ok):6d}"
                     f"{sum(o.miss for o in group):6d}{sum(o.poly4_refused is not None for o in group):10d}"
                     f"{sum(o.poly4_beyond for o in group):10d}"
                     f"{np.median([o.nrmse for o in ok]) if ok else math.nan:10.3f}"
                     f"{np.median([o.coverage for o in ok]) if ok else math.nan:8.2f}")
    row("all", outcomes)
    for name, key in BINS.items():
        for val in sorted({key(o.case) for o in outcomes}):
            row(f"{name}: {val}", [o for o in outcomes if key(o.case) == val])
    return "\n".join(lines)


def misses(outcomes) -> str:
    lines = []
    for o in outcomes:
        if o.miss or o.poly4_refused:
            c = o.case
            what = (f"refused: {o.refused}" if o.refused else
                    f"nRMSE {o.nrmse:.3f} cov {o.coverage:.2f} theta1 err {o.theta1_err_deg:.1f} deg")
            lines.append(f"  seed {c.seed} {c.one} {c.kind} L2 {c.thigh_m} La {c.L_alpha_m} rest thigh "
                         f"{c.rest_thigh_deg} deg (theta1 {c.rest_theta1_deg():.1f}) sd {c.sd_deg}"
                         f"{'' if c.sd_given else ' (est)'} amp {c.amplitude_deg}: {what}"
                         + (f"; poly4 refused: {o.poly4_refused}" if o.poly4_refused else ""))
    return "\n".join(lines)


def write_csv(outcomes, path) -> None:
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(list(Case.__dataclass_fields__) + ["rest_theta1_deg", "refused", "nrmse", "coverage",
                                                       "theta1_err_deg", "poly4_refused", "poly4_beyond"])
        for o in outcomes:
            c = o.case
            w.writerow([getattr(c, f) for f in Case.__dataclass_fields__] +
                       [round(c.rest_theta1_deg(), 3), o.refused or "", o.nrmse, o.coverage, o.theta1_err_deg,
                        o.poly4_refused or "", o.poly4_beyond])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("-n", type=int, default=240, help="trials drawn")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--csv", default=None)
    args = p.parse_args(argv)
    out = run_sweep(draw_cases(args.n, seed=args.seed))
    print(f"\n== case 2 sweep: {args.n} one-angle trials (seed {args.seed}); default = qp + kalman ==")
    print(table(out))
    print("misses of the default (refused, nRMSE > 0.12 or coverage < 0.85) and poly4 refusals:")
    print(misses(out) or "  none")
    if args.csv:
        write_csv(out, args.csv)
    return out


if __name__ == "__main__":
    main()
