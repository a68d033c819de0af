"""Seated trials from an independent physics engine (MuJoCo), issue 20.

:func:`simulate_mujoco` makes the same :class:`~seatforce.sim.simulate.SimTrial`
as :func:`~seatforce.sim.simulate.simulate`, so that
:func:`~seatforce.sim.simulate.write_trial` writes it as a trial folder, but
its forces come from MuJoCo (:mod:`seatforce.sim.mujoco_rig`): compliant
contacts at the seat edge B and the seat-back edge C with elliptic friction
cones and true static friction, instead of eq. (1) solved under the
estimator's own regularised Coulomb law.

The person is a torque controller at the knee and the hip: each motor
applies a feed-forward torque plus PD feedback on its joint angle
(:class:`Controller`).  The reference is the motion ``simulate`` prescribes
(the shank angle of a thrust, push, rocking or long recording, closed
through B and C; for ``liftoff`` the thigh also rises off B and comes back),
and the feed-forward torques are what eq. (1) asks of that motion with
``simulate``'s seat load F_BN; they only choose what the person intends.
What happens (how far the chain really moves, which contact sticks, how the
load shares between B, C and the footrest) is the engine's: the truth is
read from it, rotated into MODEL.md's frames (:func:`engine_truth`).

Measurements are made as ``simulate`` makes them: angles (or markers) at the
camera rate with noise, gaps and glitches, the footrest force F_aN at the
force-plate rate with noise, the extra sensors of ``measure``.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import NamedTuple

import numpy as np

from ..quantities import QUANTITIES
from ..model.body import Body, Chair
from ..model.chain import ChainState, chain_state
from ..model.dynamics import G, V_SLIP, equations_of_motion
from ..estimation.exact import solve_tied
from .motion import Profile
from .mujoco_rig import ContactParams, RigRecord, build_rig, run_rig
from .simulate import MEASURABLE, SimOptions, SimTrial, _profile, degrade, true_friction

ENGINE_KINDS = ("push", "thrust", "rocking", "liftoff", "long")
"""Motions of :func:`simulate_mujoco`; ``liftoff``: the thigh rests on B, rises
clear of it while the legs extend, and comes back (seat contact "auto")."""


@dataclass(frozen=True)
class EngineOptions:
    """What to simulate in MuJoCo.

    Attributes
    ----------
    sim : SimOptions
        The trial as :func:`~seatforce.sim.simulate.simulate` reads it: kind,
        duration, rates, noise, gaps, body, chair (its mu_B, mu_C are the
        declared prior written to trial.toml), ``mu_offset`` /
        ``mu_from_prior`` for the true coefficients, ``measure``, markers.
    contact : ContactParams
        The engine's contact model.
    kp, kd : (knee, hip) PD gains, N m/rad and N m s/rad.
    settle_s : float
        Time (s) the rig holds its first posture before time zero, so that the
        contacts have loaded and settled when the recording starts.
    lift_deg : float
        ``liftoff``: how far (deg) the thigh rises above the closed chain.
    stick_tol : float
        A contact counts as sticking while |F_T| < (1 - stick_tol) mu F_N.
    shear : float
        How hard the person means to lean along a contact that stays put, as a
        share of its friction cone (0 to 0.95): the feed-forward's friction
        ratio is -mu tanh(ds/V_SLIP + a(t)) with a(t) a smooth random level
        within +-atanh(shear) (:func:`intended_shear`); 0 leans on nothing.
        What the contact then carries is the engine's.
    """

    sim: SimOptions = SimOptions()
    contact: ContactParams = ContactParams()
    kp: tuple[float, float] = (800.0, 800.0)
    kd: tuple[float, float] = (40.0, 40.0)
    settle_s: float = 0.6
    lift_deg: float = 6.0
    stick_tol: float = 0.01
    shear: float = 0.0


@dataclass(frozen=True)
class Reference:
    """The intended motion on the engine's time grid (n samples).

    theta, dtheta, ddtheta : (n, 3) absolute angles (rad) with rates and
    accelerations; seat_on : (n,) bool, the thigh meant to rest on B;
    F_BN : (n,) intended seat load (N); tau_ff : (n, 2) feed-forward tau_k,
    tau_h (N m) from eq. (1).
    """

    theta: np.ndarray
    dtheta: np.ndarray
    ddtheta: np.ndarray
    seat_on: np.ndarray
    F_BN: np.ndarray
    tau_ff: np.ndarray


def _liftoff_profile(T: float, rest: float, A: float, lift: float):
    """theta1 profile (from rest - 6 deg, ``simulate``'s 74 deg at the default
    rest, extending by 0.6 A), thigh lift profile (rad above the closed chain)
    and seat-load profile (1 at rest, 0 before the thigh lifts) of a lift-off."""
    s = T / 2.8
    th1 = Profile(rest - math.radians(6.0)).step(0.5 * s, 1.4 * s, 0.6 * A).step(1.8 * s, 2.6 * s, -0.6 * A)
    up = Profile(0.0).step(0.85 * s, 1.5 * s, lift).step(1.8 * s, 2.35 * s, -lift)
    load = Profile(1.0).step(0.45 * s, 0.85 * s, -1.0).step(2.35 * s, 2.65 * s, 1.0)
    return th1, up, load


def reference(t: np.ndarray, opts: EngineOptions, chair_true: Chair, rng) -> tuple[Reference, float]:
    """The intended motion and torques at times t, and the trial's duration T (s).

    The shank's profile is ``simulate``'s (``_profile``) for push, thrust,
    rocking and long; the closed chain gives theta2, theta3; the seat load is
    ``simulate``'s F_BN = 0.57 W (1 - 0.85 progress).  ``liftoff`` unloads B,
    raises the thigh ``lift_deg`` off it and lowers it again.
    """
    o = opts.sim
    body = o.body
    W = body.m.sum() * G
    if o.kind == "liftoff":
        T = o.duration or 2.8
        th1, up, load = _liftoff_profile(T, math.radians(o.rest_theta1_deg), -math.radians(o.amplitude_deg),
                                         math.radians(opts.lift_deg))
        q, dq, ddq = th1(t)
        lq, ldq, lddq = up(t)
        F_BN = 0.57 * W * load(t)[0]
    elif o.kind in ENGINE_KINDS:
        prof, full, T = _profile(o, rng)
        q, dq, ddq = prof(t)
        lq = ldq = lddq = np.zeros(t.size)
        F_BN = 0.57 * W * (1.0 - 0.85 * prof.progress(t, full))
    else:
        raise ValueError(f"unknown kind {o.kind!r}; one of {ENGINE_KINDS}")
    closed = chain_state(q[:, None], dq[:, None], ddq[:, None], body, chair_true)
    q2 = np.stack([q, closed.theta[:, 1] + lq], 1)
    dq2 = np.stack([dq, closed.dtheta[:, 1] + ldq], 1)
    ddq2 = np.stack([ddq, closed.ddtheta[:, 1] + lddq], 1)
    st = chain_state(q2, dq2, ddq2, body, chair_true, seat_on=False)
    seat_on = lq <= 1e-9
    F_BN = np.where(seat_on, np.maximum(F_BN, 0.0), 0.0)
    M, rhs = equations_of_motion(st, body, chair_true)
    a_B, a_C = intended_shear(t, T, opts.shear, np.random.default_rng([o.seed, 20]))
    c_B = -chair_true.mu_B * np.tanh(st.ds_B / V_SLIP + a_B)
    c_C = -chair_true.mu_C * np.tanh(st.ds_C / V_SLIP + a_C)
    x, _ = solve_tied(M, rhs, c_B=np.where(seat_on, c_B, 0.0), c_C=c_C, known={"F_BN": F_BN})
    tau = x[:, [QUANTITIES.index("tau_k"), QUANTITIES.index("tau_h")]]
    return Reference(st.theta, st.dtheta, st.ddtheta, seat_on, F_BN, tau), T


def intended_shear(t: np.ndarray, T: float, shear: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Offsets a_B(t), a_C(t) of the person's intended friction ratios (in
    units of V_SLIP; see :attr:`EngineOptions.shear`): each a level drawn
    within +-atanh(shear) that moves to three new random levels by smooth
    steps (0.3 to 0.8 s) at random times of the trial; zeros for shear 0."""
    if shear <= 0.0:
        return np.zeros(t.size), np.zeros(t.size)
    amp = math.atanh(min(shear, 0.95))
    out = []
    for _ in range(2):
        level = rng.uniform(-amp, amp)
        p = Profile(level)
        for t0 in np.sort(rng.uniform(0.0, T, 3)):
            new = rng.uniform(-amp, amp)
            p.step(t0, t0 + rng.uniform(0.3, 0.8), new - level)
            level = new
        out.append(p(t)[0])
    return out[0], out[1]


@dataclass(frozen=True)
class Controller:
    """The person: feed-forward plus PD at the knee and the hip.

    tau_j = tau_ff_j + kp_j (q_ref_j - q_j) + kd_j (dq_ref_j - dq_j), with q the
    relative joint angles (theta2 - theta1, theta3 - theta2), N m; q_ref,
    dq_ref, tau_ff : (n, 2) on the engine's grid; kp, kd : (2,).
    """

    q_ref: np.ndarray
    dq_ref: np.ndarray
    tau_ff: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    @classmethod
    def tracking(cls, ref: Reference, kp, kd) -> "Controller":
        """The controller that tracks ``ref`` with gains kp, kd (knee, hip)."""
        return cls(np.diff(ref.theta, axis=1), np.diff(ref.dtheta, axis=1), ref.tau_ff,
                   np.asarray(kp, float), np.asarray(kd, float))

    def __call__(self, i: int, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        return self.tau_ff[i] + self.kp * (self.q_ref[i] - qpos[1:]) + self.kd * (self.dq_ref[i] - qvel[1:])


def time_grid(T: float, opts: EngineOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The engine's grid (s): settling steps before zero, then every step of at
    most ``timestep_s`` with every camera frame and force-plate sample on it.

    Returns grid, the grid indices of the frames, of the force samples.
    """
    o, h = opts.sim, opts.contact.timestep_s
    n = int(math.floor(T * o.fps + 1e-9))
    nf = int(round(T * o.force_rate))
    frames = np.arange(n) / o.fps
    force = np.arange(nf) / o.force_rate
    steps = np.arange(-int(round(opts.settle_s / h)), int(math.ceil(T / h)) + 1) * h
    grid = np.unique(np.round(np.concatenate([steps, frames, force]), 10))
    return grid, np.searchsorted(grid, np.round(frames, 10)), np.searchsorted(grid, np.round(force, 10))


class EngineRun(NamedTuple):
    """One run of the rig: the intended motion and the engine's record on the
    grid, the grid indices of the camera frames and of the force-plate
    samples, and the trial's duration T (s)."""

    ref: Reference
    rec: RigRecord
    i_frames: np.ndarray
    i_force: np.ndarray
    T: float


def check_options(opts: EngineOptions) -> None:
    """ValueError naming the first option out of range."""
    o, c = opts.sim, opts.contact
    if o.kind not in ENGINE_KINDS:
        raise ValueError(f"unknown kind {o.kind!r}; one of {ENGINE_KINDS}")
    bad_q = [q for q in o.measure if q not in MEASURABLE]
    if bad_q:
        raise ValueError(f"cannot measure {', '.join(bad_q)}: one of {', '.join(MEASURABLE)}")
    checks = (("shear", 0.0 <= opts.shear <= 0.95, "within 0..0.95"),
              ("settle_s", opts.settle_s >= 0.0, ">= 0"),
              ("timestep_s", 0.0 < c.timestep_s <= 0.5 * c.timeconst_s, "positive and <= timeconst_s / 2"),
              ("edge_radius_m", c.edge_radius_m > 0.0, "positive"),
              ("impratio", c.impratio >= 1.0, ">= 1"),
              ("kp, kd", min(opts.kp + opts.kd) >= 0.0, "non-negative"))
    for name, ok, what in checks:
        if not ok:
            raise ValueError(f"{name} must be {what}")


def run_engine(opts: EngineOptions, mu: tuple[float, float]) -> EngineRun:
    """Run the rig for a trial with true coefficients mu = (mu_B, mu_C)."""
    check_options(opts)
    o = opts.sim
    chair_true = replace(o.chair, mu_B=mu[0], mu_C=mu[1])
    T = _duration(opts)
    grid, i_frames, i_force = time_grid(T, opts)
    ref, _ = reference(grid, opts, chair_true, np.random.default_rng(o.seed))
    model, data = build_rig(o.body, chair_true, mu, opts.contact)
    q0 = np.array([ref.theta[0, 0], ref.theta[0, 1] - ref.theta[0, 0], ref.theta[0, 2] - ref.theta[0, 1]])
    ctl = Controller.tracking(ref, opts.kp, opts.kd)
    rec = run_rig(model, data, grid, q0, ctl)
    return EngineRun(ref, rec, i_frames, i_force, T)


def _duration(opts: EngineOptions) -> float:
    """The trial's duration (s), as ``simulate`` has it for the kind."""
    o = opts.sim
    if o.kind == "liftoff":
        return o.duration or 2.8
    return _profile(o, np.random.default_rng(o.seed))[2]


def engine_state(rec: RigRecord, idx, body: Body, chair: Chair) -> ChainState:
    """ChainState of the engine's own kinematics at grid indices idx (all three
    angles as the engine has them, not closed by the model)."""
    return chain_state(rec.theta[idx], rec.dtheta[idx], rec.ddtheta[idx], body, chair, close_torso=False)


def engine_truth(rec: RigRecord, idx, body: Body, chair: Chair, mu: tuple[float, float],
                 stick_tol: float = 0.01) -> dict:
    """The twelve quantities and the contact facts at grid indices idx, in
    MODEL.md's frames and signs.

    F_aN, F_aT: the ankle pin's reaction on the shank in the footrest frame
    (F_aN = F_ax sin th_f + F_ay cos th_f, F_aT = F_ax cos th_f - F_ay sin th_f);
    F_k (F_h): force on the thigh (torso) at the knee (hip); F_BN = F_B . n_B,
    F_BT = F_B . t_B with n_B = (-sin th2, cos th2), t_B = -u2 (same at C with
    th3); tau_k, tau_h the motor torques on the thigh and the torso.  Also
    dsB, dsC (MODEL.md's slip speeds from the engine's kinematics, 0 out of
    contact), contact_B/C (1 in contact), stick_B/C (1 while strictly inside
    the friction cone, |F_T| < (1 - stick_tol) mu F_N), gap_B/C (m, distance of
    the edge from the segment line, positive apart: minus the penetration in
    contact).
    """
    st = engine_state(rec, idx, body, chair)
    th = st.theta
    sf, cf = math.sin(chair.footrest), math.cos(chair.footrest)
    Fa = rec.F_a[idx]
    out = {"F_aN": Fa[:, 0] * sf + Fa[:, 1] * cf, "F_aT": Fa[:, 0] * cf - Fa[:, 1] * sf,
           "F_kx": rec.F_k[idx, 0], "F_ky": rec.F_k[idx, 1], "F_hx": rec.F_h[idx, 0], "F_hy": rec.F_h[idx, 1]}
    for key, j, m, ds in (("B", 1, mu[0], st.ds_B), ("C", 2, mu[1], st.ds_C)):
        F = getattr(rec, f"F_{key}")[idx]
        n_ = np.stack([-np.sin(th[:, j]), np.cos(th[:, j])], 1)
        t_ = -np.stack([np.cos(th[:, j]), np.sin(th[:, j])], 1)
        FN, FT = np.sum(F * n_, 1), np.sum(F * t_, 1)
        on = getattr(rec, f"pen_{key}")[idx] > 0
        out[f"F_{key}N"], out[f"F_{key}T"] = FN, FT
        out[f"ds{key}"] = np.where(on, ds, 0.0)
        out[f"contact_{key}"] = on.astype(float)
        out[f"stick_{key}"] = (on & (np.abs(FT) < (1.0 - stick_tol) * m * FN)).astype(float)
        out[f"gap_{key}"] = getattr(st, f"gap_{key}")
    out["tau_k"], out["tau_h"] = rec.tau[idx, 0], rec.tau[idx, 1]
    return out


def _measure_kinematics(st: ChainState, body: Body, o: SimOptions, rng):
    """Noisy angles and markers at the frames, with gaps, glitches and one-angle
    trials as ``simulate`` makes them; also the true marker positions."""
    n = st.theta.shape[0]
    angles = st.theta + rng.normal(0, math.radians(o.angle_sd_deg), st.theta.shape)
    S = st.hip + body.L[2] * np.stack([np.cos(st.theta[:, 2]), np.sin(st.theta[:, 2])], 1)
    true_pts = {"knee": st.knee, "hip": st.hip, "shoulder": S}
    markers = {k: v + rng.normal(0, o.marker_sd_m, v.shape) for k, v in true_pts.items()}
    if o.outliers > n // 4 or o.gaps > n // 16 or o.outliers < 0 or o.gaps < 0:
        raise ValueError(f"--outliers {o.outliers} / --gaps {o.gaps} for {n} frames: at most {n // 4} "
                         f"glitches and {n // 16} gaps")
    degrade(angles, markers, rng, o)
    return angles, markers, true_pts


def _truth_columns(rec: RigRecord, idx, st: ChainState, opts: EngineOptions, mu, true_pts) -> dict:
    """truth.csv's columns at the frames: simulate's, plus the contact facts."""
    o = opts.sim
    tr = engine_truth(rec, idx, o.body, replace(o.chair, mu_B=mu[0], mu_C=mu[1]), mu, opts.stick_tol)
    n = idx.size
    truth = {"time": rec.t[idx]}
    for pre, arr in (("theta", st.theta), ("dtheta", st.dtheta), ("ddtheta", st.ddtheta)):
        for k in range(3):
            truth[f"{pre}{k + 1}"] = arr[:, k]
    truth["dsB"], truth["dsC"] = tr["dsB"], tr["dsC"]
    for q in QUANTITIES:
        truth[q] = tr[q]
    for nm, v in true_pts.items():
        truth[f"{nm}_x"], truth[f"{nm}_y"] = v[:, 0], v[:, 1]
    truth["mu_B"], truth["mu_C"] = np.full(n, mu[0]), np.full(n, mu[1])
    for k in ("contact_B", "contact_C", "stick_B", "stick_C", "gap_B", "gap_C"):
        truth[k] = tr[k]
    return truth


def simulate_mujoco(opts: EngineOptions = EngineOptions()) -> SimTrial:
    """Simulate a seated trial in MuJoCo; see :class:`EngineOptions`.

    Deterministic for a seed.  The returned trial's ``options`` is the
    SimOptions (with ``seat_mode`` "auto" for lift-off unless given, and the
    name ``mujoco_<kind>``), so :func:`~seatforce.sim.simulate.write_trial`
    writes it with the declared prior mu in trial.toml; ``mu_true`` and the
    truth's ``mu_B``, ``mu_C`` columns hold the engine's coefficients;
    ``config`` records the engine, its contact model and the contact facts
    measured over the trial (:func:`contact_facts`).
    """
    o = opts.sim
    check_options(opts)
    mu = true_friction(o)
    rng = np.random.default_rng(o.seed)
    ref, rec, i_frames, i_force, T = run_engine(opts, mu)
    if i_frames.size < 20:
        raise ValueError(f"{T:g} s at {o.fps:g} fps gives {i_frames.size} frames; a trial needs at least 20")
    st = engine_state(rec, i_frames, o.body, o.chair)
    angles, markers, true_pts = _measure_kinematics(st, o.body, o, rng)
    truth = _truth_columns(rec, i_frames, st, opts, mu, true_pts)
    chair_true = replace(o.chair, mu_B=mu[0], mu_C=mu[1])
    xf = engine_truth(rec, i_force, o.body, chair_true, mu, opts.stick_tol)
    force = xf["F_aN"] + rng.normal(0, o.force_sd_N, i_force.size)
    rng_extra = np.random.default_rng([o.seed, 14])
    extra = {q: xf[q] + rng_extra.normal(0, o.force_sd_N, i_force.size) for q in o.measure}
    sim_opts = replace(o, seat_mode=o.seat_mode or ("auto" if o.kind == "liftoff" else None),
                       name=o.name or f"mujoco_{o.kind}")
    config = {"engine": "mujoco", "contact": asdict(opts.contact), "kp": opts.kp, "kd": opts.kd,
              "facts": contact_facts(rec, rec.t >= 0, mu, opts.stick_tol)}
    return SimTrial(sim_opts, rec.t[i_frames], angles, markers, rec.t[i_force], force, truth,
                    config=config, extra=extra, mu_true=mu)


def contact_facts(rec: RigRecord, keep, mu: tuple[float, float], stick_tol: float = 0.01) -> dict:
    """What the contacts did over the grid samples ``keep`` (bool mask).

    Per contact (B, C): the share of samples in contact and sticking, the
    largest penetration (mm), the largest lever of the contact point off the
    segment line (mm), the engine's slip speed while sticking (RMS, 95th
    percentile and largest, mm/s), the number of contact losses and stick/slip switches, and
    the chatter index: the RMS of the normal force's second difference over
    the grid (N), which stays small when the normal force is smooth.
    """
    out = {}
    for key, m in (("B", mu[0]), ("C", mu[1])):
        F = getattr(rec, f"F_{key}")[keep]
        on = getattr(rec, f"pen_{key}")[keep] > 0
        FN = np.hypot(F[:, 0], F[:, 1])
        # |F_T| / (mu F_N) from the force's direction against the segment's normal
        slip = getattr(rec, f"slip_{key}")[keep]
        th = rec.theta[keep][:, 1 if key == "B" else 2]
        n_ = np.stack([-np.sin(th), np.cos(th)], 1)
        Fn = np.sum(F * n_, 1)
        Ft = np.sqrt(np.maximum(FN**2 - Fn**2, 0.0))
        stick = on & (Ft < (1.0 - stick_tol) * m * Fn)
        out[key] = {
            "contact_share": float(on.mean()), "stick_share": float(stick.mean()),
            "stick_share_in_contact": float(stick.sum() / max(on.sum(), 1)),
            "penetration_max_mm": float(1e3 * getattr(rec, f"pen_{key}")[keep].max()),
            "lever_max_mm": float(1e3 * np.nanmax(np.where(on, getattr(rec, f"lever_{key}")[keep], np.nan)))
            if on.any() else float("nan"),
            "stick_slip_rms_mm_s": float(1e3 * np.sqrt(np.mean(slip[stick] ** 2))) if stick.any() else float("nan"),
            "stick_slip_p95_mm_s": float(1e3 * np.percentile(np.abs(slip[stick]), 95)) if stick.any() else float("nan"),
            "stick_slip_max_mm_s": float(1e3 * np.abs(slip[stick]).max()) if stick.any() else float("nan"),
            "contact_losses": int(np.sum(on[:-1] & ~on[1:])),
            "stick_slip_switches": int(np.sum(stick[:-1] != stick[1:])),
            "chatter_N": float(np.sqrt(np.mean(np.diff(Fn, 2) ** 2))) if Fn.size > 2 else 0.0,
        }
    return out
