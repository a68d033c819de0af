"""Synthetic trials with known truth.

Prescribe a smooth motion (the shank angle theta1; with the seat contact off
also the thigh angle) and one force (the seat normal force F_BN, or F_BN = 0
with the seat contact off), and solve eq. (1) for the rest with friction
opposing slip (the regularised Coulomb law of
:func:`seatforce.model.friction_ratio_slip`).  Then sample as the rig does:
angles or markers at the camera rate with noise, gaps and tracking glitches;
the footrest force at the force-plate rate with noise.

The true friction coefficients may differ from the ones written to
trial.toml (``mu_offset``, or drawn from the declared prior with
``mu_from_prior``), as they do in life.  ``measure`` adds sensors beside the
footrest's normal force: the plate's shear F_aT (footrest.csv), a load cell
behind the seat back F_CN (seatback.csv) or under the seat F_BN (seat.csv),
sampled at the force-plate rate with noise ``force_sd_N`` (from a random
stream of their own: the default trial stays bit-identical).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..quantities import QUANTITIES

from ..writers.csv import write_table

from ..model.body import Body, Chair, Segment
from ..model.chain import chain_state
from ..model.dynamics import G, equations_of_motion, friction_ratio_slip
from ..estimation.exact import solve_tied
from .motion import Profile

DEFAULT_BODY = Body(Segment(6.2, 0.43, 0.24, 0.09), Segment(17.5, 0.40, 0.22, 0.27),
                    Segment(38.9, 0.50, 0.29, 1.70))
DEFAULT_CHAIR = Chair(0.34, 0.03, 0.46, 0.40, 0.44, math.radians(85.0), math.radians(20.0), 0.3, 0.3, 0.1)
KINDS = ("push", "thrust", "rocking", "liftoff", "long", "quiet", "sway")
MEASURABLE = ("F_aT", "F_CN", "F_BN")
"""Extra sensors ``simulate`` can add (beside F_aN), and the files that carry them."""
SENSOR_FILES = {"F_aT": "footrest.csv", "F_CN": "seatback.csv", "F_BN": "seat.csv"}


@dataclass(frozen=True)
class SimOptions:
    """What to simulate.

    kind : "push" (one extension, sliding throughout, the paper's setting),
        "thrust" (extension, hold, return), "rocking" (extension with rocking),
        "liftoff" (seat contact off), "long" (a sequence of thrusts and rocking);
        thrust-free: "quiet" (sitting still at the rest posture, only sensor
        noise) and "sway" (slow rocking about the rest posture: a sine of a
        quarter of ``amplitude_deg`` at 0.4 Hz, faded in and out).
    """

    kind: str = "thrust"
    duration: float | None = None
    fps: float = 60.0
    force_rate: float = 1000.0
    seed: int = 0
    angle_sd_deg: float = 0.5
    marker_sd_m: float = 0.002
    force_sd_N: float = 5.0
    gaps: int = 0
    gap_frames: tuple[int, int] = (4, 12)
    outliers: int = 0
    outlier_deg: tuple[float, float] = (3.0, 8.0)
    one_angle: bool | str = False          # True or "theta2": only theta2 measured; "theta1": only theta1
    markers: bool = False
    body: Body = DEFAULT_BODY
    chair: Chair = DEFAULT_CHAIR
    mu_offset: tuple[float, float] = (0.0, 0.0)
    mu_from_prior: int | None = None      # seed: true mu_B, mu_C ~ N(declared, mu_sd^2) (floored at 0.02)
    measure: tuple[str, ...] = ()          # extra measured quantities, of MEASURABLE
    amplitude_deg: float = 18.0
    rest_theta1_deg: float = 80.0          # shank angle at rest (80 deg: the thigh 1.4 deg from horizontal)
    seat_mode: str | None = None          # written to trial.toml; default from kind
    name: str | None = None


@dataclass(frozen=True)
class SimTrial:
    options: SimOptions
    t_frames: np.ndarray
    angles: np.ndarray             # (n, 3) measured, NaN = missing
    markers: dict                  # name -> (n, 2) measured positions
    t_force: np.ndarray
    force: np.ndarray              # measured F_aN at the force-plate rate
    truth: dict                    # column -> (n,) at the frames
    config: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)   # quantity -> measured values at t_force (opts.measure)
    mu_true: tuple[float, float] = (0.0, 0.0)


def true_friction(opts: SimOptions) -> tuple[float, float]:
    """The true mu_B, mu_C of a simulated trial: declared + mu_offset, plus a
    draw from the declared prior N(0, mu_sd^2) when ``mu_from_prior`` is set."""
    mu = np.array([opts.chair.mu_B + opts.mu_offset[0], opts.chair.mu_C + opts.mu_offset[1]])
    if opts.mu_from_prior is not None:
        mu = np.maximum(mu + np.random.default_rng(opts.mu_from_prior).normal(0.0, opts.chair.mu_sd, 2), 0.02)
    return float(mu[0]), float(mu[1])


def _profile(opts: SimOptions, rng):
    """theta1 profile, its extension amplitude (rad, negative), duration, thigh lift."""
    th1_0 = math.radians(opts.rest_theta1_deg)
    A = -math.radians(opts.amplitude_deg)
    k = opts.kind
    if k == "push":
        T = opts.duration or 1.2
        p = Profile(th1_0).step(-0.15, T + 0.15, A)
    elif k == "thrust":
        T = opts.duration or 3.5
        s = T / 3.5
        p = Profile(th1_0).step(0.4 * s, 1.3 * s, A).step(1.7 * s, 2.8 * s, -A)
    elif k == "rocking":
        T = opts.duration or 4.0
        s = T / 4.0
        p = (Profile(th1_0).step(0.3 * s, 1.1 * s, A).sine(1.1 * s, 3.0 * s, 0.25 * A, 1.2 / s)
             .step(3.0 * s, 3.8 * s, -A))
    elif k == "liftoff":
        T = opts.duration or 2.8
        s = T / 2.8
        p = Profile(math.radians(74.0)).step(0.5 * s, 1.4 * s, 0.6 * A).step(1.8 * s, 2.6 * s, -0.6 * A)
    elif k == "long":
        T = opts.duration or 60.0
        p = Profile(th1_0)
        t = 0.5
        while t < T - 4.0:
            amp = A * rng.uniform(0.5, 1.0)
            up = rng.uniform(0.6, 1.2); hold = rng.uniform(0.0, 1.5); down = rng.uniform(0.7, 1.4)
            p.step(t, t + up, amp)
            if rng.random() < 0.4:
                p.sine(t + up, t + up + hold + 1.0, 0.2 * amp, rng.uniform(0.8, 1.6))
                hold += 1.0
            p.step(t + up + hold, t + up + hold + down, -amp)
            t += up + hold + down + rng.uniform(0.5, 2.5)
    elif k == "quiet":
        T = opts.duration or 10.0
        p = Profile(th1_0)
    elif k == "sway":
        T = opts.duration or 12.0
        p = Profile(th1_0).sine(0.5, T - 0.5, 0.25 * A, 0.4)
    else:
        raise ValueError(f"unknown kind {k!r}; one of {KINDS}")
    return p, A if k != "liftoff" else 0.6 * A, T


def _truth_at(t, opts: SimOptions, prof, full, chair_true: Chair, T: float):
    body = opts.body
    q, dq, ddq = prof(t)
    seat_on = opts.kind != "liftoff"
    if seat_on:
        st = chain_state(q[:, None], dq[:, None], ddq[:, None], body, chair_true)
    else:
        closed = chain_state(q[:, None], dq[:, None], ddq[:, None], body, chair_true)
        sc = T / 2.8   # the thigh stays clear of B, lifting further while extended
        lift = (Profile(math.radians(5.0)).step(0.5 * sc, 1.4 * sc, math.radians(6.0))
                .step(1.8 * sc, 2.6 * sc, -math.radians(6.0)))
        lq, ldq, lddq = lift(t)
        q2 = np.stack([q, closed.theta[:, 1] + lq], 1)
        dq2 = np.stack([dq, closed.dtheta[:, 1] + ldq], 1)
        ddq2 = np.stack([ddq, closed.ddtheta[:, 1] + lddq], 1)
        st = chain_state(q2, dq2, ddq2, body, chair_true, seat_on=False)
    M, rhs = equations_of_motion(st, body, chair_true)
    c_B, c_C = friction_ratio_slip(st, chair_true)
    if seat_on:
        W = body.m.sum() * G
        F_BN = 0.57 * W * (1.0 - 0.85 * prof.progress(t, full))
    else:
        F_BN = np.zeros(t.size)
    x, _ = solve_tied(M, rhs, c_B=c_B if seat_on else np.zeros(t.size), c_C=c_C, known={"F_BN": F_BN})
    return st, x


def simulate(opts: SimOptions = SimOptions()) -> SimTrial:
    """Simulate a trial; see :class:`SimOptions`.  Deterministic for a seed."""
    bad_q = [q for q in opts.measure if q not in MEASURABLE]
    if bad_q:
        raise ValueError(f"cannot measure {', '.join(bad_q)}: one of {', '.join(MEASURABLE)}")
    rng = np.random.default_rng(opts.seed)
    prof, full, T = _profile(opts, rng)
    mu_B, mu_C = true_friction(opts)
    chair_true = replace(opts.chair, mu_B=mu_B, mu_C=mu_C)
    n = int(math.floor(T * opts.fps + 1e-9))
    if n < 20:
        raise ValueError(f"{T:g} s at {opts.fps:g} fps gives {n} frames; a trial needs at least 20")
    if opts.outliers > n // 4 or opts.gaps > n // 16 or opts.outliers < 0 or opts.gaps < 0:
        raise ValueError(f"--outliers {opts.outliers} / --gaps {opts.gaps} for {n} frames: at most {n // 4} "
                         f"glitches and {n // 16} gaps")
    t = np.arange(n) / opts.fps
    st, x = _truth_at(t, opts, prof, full, chair_true, T)
    nf = int(round(T * opts.force_rate))
    tf = np.arange(nf) / opts.force_rate
    _, xf = _truth_at(tf, opts, prof, full, chair_true, T)
    force = xf[:, 0] + rng.normal(0, opts.force_sd_N, nf)
    rng_extra = np.random.default_rng([opts.seed, 14])
    extra = {q: xf[:, QUANTITIES.index(q)] + rng_extra.normal(0, opts.force_sd_N, nf) for q in opts.measure}

    sd = math.radians(opts.angle_sd_deg)
    angles = st.theta + rng.normal(0, sd, st.theta.shape)
    body = opts.body
    S = st.hip + body.L[2] * np.stack([np.cos(st.theta[:, 2]), np.sin(st.theta[:, 2])], 1)
    true_pts = {"knee": st.knee, "hip": st.hip, "shoulder": S}
    markers = {k: v + rng.normal(0, opts.marker_sd_m, v.shape) for k, v in true_pts.items()}
    degrade(angles, markers, rng, opts)

    truth = _truth_columns(t, st, x, true_pts, opts, (mu_B, mu_C))
    return SimTrial(opts, t, angles, markers, tf, force, truth, extra=extra, mu_true=(mu_B, mu_C))


def _truth_columns(t, st, x, true_pts, opts: SimOptions, mu) -> dict:
    """truth.csv's columns: the chain's kinematics, the slip speeds, the twelve
    quantities, the true marker positions (and mu where it differs from trial.toml's)."""
    n = t.size
    truth = {"time": t}
    for name, arr in (("theta", st.theta), ("dtheta", st.dtheta), ("ddtheta", st.ddtheta)):
        for k in range(3):
            truth[f"{name}{k + 1}"] = arr[:, k]
    truth["dsB"] = st.ds_B if opts.kind != "liftoff" else np.zeros(n)
    truth["dsC"] = st.ds_C
    for k, q in enumerate(QUANTITIES):
        truth[q] = x[:, k]
    for nm, v in true_pts.items():
        truth[f"{nm}_x"], truth[f"{nm}_y"] = v[:, 0], v[:, 1]
    if opts.measure or opts.mu_from_prior is not None:
        truth["mu_B"], truth["mu_C"] = np.full(n, mu[0]), np.full(n, mu[1])
    return truth


def degrade(angles: np.ndarray, markers: dict, rng: np.random.Generator, opts: SimOptions) -> None:
    """The measurement faults of ``opts``, in place: glitches (``outliers``) in
    angles and markers, gaps (``gaps``, all channels NaN) and, for a one-angle
    trial, every other angle missing. Shared by both engines, so a seed gives
    the same faults at the same frames whichever made the motion."""
    n = angles.shape[0]
    for _ in range(opts.outliers):
        i = int(rng.integers(5, n - 8)); w = int(rng.integers(1, 4)); j = int(rng.integers(0, 3))
        mag = math.radians(rng.uniform(*opts.outlier_deg)) * rng.choice([-1, 1])
        angles[i:i + w, j] += mag
        markers[("knee", "hip", "shoulder")[j]][i:i + w] += rng.choice([-1, 1], 2) * 0.3 * abs(mag)
    bad = np.zeros(n, bool)
    for _ in range(opts.gaps):
        w = int(rng.integers(opts.gap_frames[0], opts.gap_frames[1] + 1))
        i = int(rng.integers(3, max(4, n - w - 3)))
        bad[i:i + w] = True
    angles[bad] = np.nan
    for v in markers.values():
        v[bad] = np.nan
    if opts.one_angle:
        keep = _one_angle_index(opts.one_angle)
        angles[:, [k for k in range(3) if k != keep]] = np.nan


def _one_angle_index(one_angle) -> int:
    """Which angle a one-angle trial measures: True = theta2 (the paper's Fig. 9)."""
    if one_angle is True:
        return 1
    names = ("theta1", "theta2", "theta3")
    if one_angle not in names:
        raise ValueError(f"one_angle must be True or one of {names}, not {one_angle!r}")
    return names.index(one_angle)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def trial_toml(sim: SimTrial) -> str:
    o = sim.options
    b, c = o.body, o.chair
    seg = lambda s: (f"{{ mass_kg = {s.mass_kg!r}, length_m = {s.length_m!r}, com_m = {s.com_m!r}, "
                     f"inertia_kgm2 = {s.inertia_kgm2!r} }}")
    mode = o.seat_mode or ("off" if o.kind == "liftoff" else "on")
    lines = ['format = "seatforce-trial/1"', f'name = "{o.name or ("sim_" + o.kind)}"', "",
             "[segments]", f"shank = {seg(b.shank)}", f"thigh = {seg(b.thigh)}", f"torso = {seg(b.torso)}", "",
             "[chair]", f"D1_m = {c.D1!r}", f"D2_m = {c.D2!r}", f"L_alpha_m = {c.L_alpha!r}",
             f"L_beta_m = {c.L_beta!r}", f"L_gamma_m = {c.L_gamma!r}",
             f"seat_back_deg = {round(math.degrees(c.seat_back), 9)!r}",
             f"footrest_deg = {round(math.degrees(c.footrest), 9)!r}",
             f"mu_B = {c.mu_B!r}", f"mu_C = {c.mu_C!r}", f"mu_sd = {c.mu_sd!r}", "",
             "[seat_contact]", f'mode = "{mode}"', "",
             "[noise]", f"angle_sd_deg = {o.angle_sd_deg!r}", f"marker_sd_m = {o.marker_sd_m!r}",
             f"force_sd_N = {o.force_sd_N!r}", ""]
    return "\n".join(lines) + "\n"


def write_trial(sim: SimTrial, directory) -> None:
    """Write trial.toml, angles.csv (or markers.csv), footrest.csv (with F_aT
    if measured), seatback.csv / seat.csv if F_CN / F_BN are measured, and truth.csv."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / "trial.toml").write_text(trial_toml(sim))
    if sim.options.markers:
        cols = {"time": sim.t_frames}
        for nm, v in sim.markers.items():
            cols[f"{nm}_x"], cols[f"{nm}_y"] = v[:, 0], v[:, 1]
        write_table(d / "markers.csv", cols)
    else:
        cols = {"time": sim.t_frames}
        keep = (_one_angle_index(sim.options.one_angle),) if sim.options.one_angle else (0, 1, 2)
        for k in keep:
            cols[f"theta{k + 1}"] = sim.angles[:, k]
        write_table(d / "angles.csv", cols)
    files = {"footrest.csv": {"time": sim.t_force, "F_aN": sim.force}}
    for q, v in sim.extra.items():
        files.setdefault(SENSOR_FILES[q], {"time": sim.t_force})[q] = v
    for name, cols in files.items():
        write_table(d / name, cols)
    write_table(d / "truth.csv", sim.truth)


def sim_to_trial(sim: SimTrial):
    """The trial a simulation writes (:func:`write_trial`), in memory: the same
    trial.toml (parsed by the same parser), the measurements at full precision,
    the truth as ``Trial.truth``."""
    import tomllib
    from ..readers.config import parse_config
    from ..readers.measurements import ForceSamples, from_angles, from_markers
    from ..trial import Trial
    cfg = parse_config(tomllib.loads(trial_toml(sim)), f"simulated trial ({sim.options.kind})")
    forces = [ForceSamples("F_aN", sim.t_force, sim.force)]
    forces += [ForceSamples(q, sim.t_force, v) for q, v in sim.extra.items()]
    if sim.options.markers:
        meas = from_markers(sim.t_frames, sim.markers, cfg.chair, forces)
    else:
        keep = (_one_angle_index(sim.options.one_angle),) if sim.options.one_angle else (0, 1, 2)
        meas = from_angles(sim.t_frames, {f"theta{k + 1}": sim.angles[:, k] for k in keep}, forces)
    return Trial(cfg, meas, truth=dict(sim.truth))
