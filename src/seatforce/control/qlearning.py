"""The paper's controller: tabular Q-learning (Watkins) of the sit-to-stand.

As in the paper's Table 1: states are the discretised posture (phi1, phi2,
phi3) on a grid through the initial and the target posture (a few steps of
margin on either side); actions raise, lower or keep each angle by one grid
step (27 actions), one action per time step dt; an episode runs from the
initial posture until the target posture (a goal state) is reached, or is
cut after ``max_steps_factor`` times the shortest path.  Reward: the
negative of the cost J of FORMATS.md: each step costs 1/2 sum r_i T_i^2 dt,
with the torques of the corrected model for that step's motion (constant
rates over the step, at its mid posture: a state of angles alone carries no
acceleration); an episode cut short adds 1/2 sum (phi_i - phi_i^des)^2.
dt is the trial's duration over the number of steps of the longest joint's
path times ``slack``; if the greedy motion arrives earlier it holds the
posture to the end of the trial.

Learning: epsilon-greedy with a decaying epsilon, learning rate alpha, no
discount (the episode ends), Q initialised at zero (optimistic: every reward
is negative).  ``batch`` episodes run side by side on the table (numpy); the
update rule is Watkins'.  Seeded and reproducible.

The greedy motion is smoothed (a clamped cubic spline through its postures)
and re-scored with the full inverse dynamics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.sts import StsBody, inverse_dynamics, min_torque_support
from .optimal import score, spline_motion

ACTIONS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)])


@dataclass(frozen=True)
class QLearningOptions:
    step_deg: float = 4.0          # grid resolution
    margin: int = 2                # grid steps beyond start and target
    slack: float = 2.0             # time steps = slack x the longest joint's path
    max_steps_factor: float = 3.0  # episodes are cut after this many times the time steps
    episodes: int = 40000
    batch: int = 64
    alpha: float = 0.5
    alpha_final: float = 0.05
    epsilon: float = 0.3
    epsilon_final: float = 0.005
    seed: int = 0
    smooth_nodes: int = 8          # the greedy staircase is fitted by a clamped spline with this many nodes


def smooth_path(tk, postures, t_eval, *, nodes: int = 10):
    """Least-squares fit of a clamped cubic spline (zero rates at both ends,
    the first node at the initial posture) to the grid postures of the greedy
    motion: a motion a body can make, for re-scoring."""
    tn = np.linspace(tk[0], tk[-1], nodes)
    # the spline is linear in its node values: its basis at tk and t_eval
    eye = np.eye(nodes)
    Bk = np.stack([spline_motion(tn, np.repeat(e[:, None], 3, 1), tk)[0][:, 0] for e in eye], 1)
    vals = np.empty((nodes, 3))
    vals[0] = postures[0]
    for i in range(3):
        rhs = postures[:, i] - Bk[:, 0] * postures[0, i]
        vals[1:, i] = np.linalg.lstsq(Bk[:, 1:], rhs, rcond=None)[0]
    return spline_motion(tn, vals, t_eval)


class Grid:
    def __init__(self, phi0, target, step, margin):
        phi0 = np.asarray(phi0, float); target = np.asarray(target, float)
        span = target - phi0
        self.n_path = np.maximum(1, np.round(np.abs(span) / step).astype(int))
        self.delta = np.where(self.n_path > 0, span / self.n_path, step)
        self.margin = margin
        self.size = self.n_path + 2 * margin + 1
        self.start = np.full(3, margin)
        self.target = self.start + self.n_path
        self.phi0 = phi0

    def angles(self, idx):
        return self.phi0 + (np.asarray(idx) - self.margin) * self.delta

    def flat(self, idx):
        return np.ravel_multi_index(tuple(np.asarray(idx).T), tuple(self.size))


def step_costs(grid: Grid, dt, body: StsBody, r, support=None):
    """cost[s, a]: 1/2 sum r T^2 dt of moving from grid state s by action a
    (inf where it leaves the grid)."""
    S = int(np.prod(grid.size))
    idx = np.stack(np.unravel_index(np.arange(S), tuple(grid.size)), 1)          # (S, 3)
    nxt = idx[:, None, :] + ACTIONS[None, :, :]                                   # (S, 27, 3)
    inside = np.all((nxt >= 0) & (nxt < grid.size), axis=2)
    p0 = grid.angles(idx)[:, None, :].repeat(27, 1)
    p1 = grid.angles(nxt)
    mid = 0.5 * (p0 + p1).reshape(-1, 3)
    vel = ((p1 - p0) / dt).reshape(-1, 3)
    if support is None:
        T = inverse_dynamics(mid, vel, np.zeros_like(vel), body)
    else:
        _, T = min_torque_support(mid, vel, np.zeros_like(vel), body, support, r)
    c = 0.5 * np.sum(np.asarray(r) * T**2, 1).reshape(S, 27) * dt
    c[~inside] = np.inf
    nxt_flat = np.where(inside, np.ravel_multi_index(tuple(np.clip(nxt, 0, grid.size - 1).transpose(2, 0, 1)),
                                                     tuple(grid.size)), -1)
    return c, nxt_flat


@dataclass(frozen=True)
class Discrete:
    """The discrete problem Q-learning solves: the grid, its K steps of dt,
    the step costs and next states (state, action), the final cost per state,
    the goal and start states, the moves allowed from each state and the
    longest episode."""

    grid: Grid
    K: int
    dt: float
    cost: np.ndarray
    nxt: np.ndarray
    final: np.ndarray
    goal: int
    start: int
    valid: list
    max_steps: int


def discrete_problem(phi0, target, t_f, body: StsBody, r, support, opts: "QLearningOptions") -> Discrete:
    grid = Grid(phi0, target, np.radians(opts.step_deg), opts.margin)
    K = int(np.ceil(opts.slack * grid.n_path.max()))
    dt = t_f / K
    cost, nxt = step_costs(grid, dt, body, r, support)
    S = cost.shape[0]
    final = 0.5 * np.sum((grid.angles(np.stack(np.unravel_index(np.arange(S), tuple(grid.size)), 1))
                          - np.asarray(target)) ** 2, 1)
    valid = [np.flatnonzero(np.isfinite(cost[s_])) for s_ in range(S)]
    return Discrete(grid, K, dt, cost, nxt, final, int(grid.flat(grid.target)), int(grid.flat(grid.start)), valid,
                    int(np.ceil(opts.max_steps_factor * K)))


def _batch(Q, d: Discrete, B: int, eps: float, alpha: float, rng) -> tuple[float, float]:
    """One batch of B episodes from the start, Q updated in place (Watkins: Q(s,a) <- Q(s,a) +
    alpha (r + max_a' Q(s',a') - Q(s,a)), duplicates averaged); (mean return, share that reached the goal)."""
    S = d.cost.shape[0]
    s = np.full(B, d.start)
    alive = np.ones(B, bool)
    ret = np.zeros(B)
    for k in range(d.max_steps):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        ss = s[idx]
        q = Q[ss]
        a = np.argmax(q + 1e-12 * rng.random(q.shape), axis=1)       # greedy, random tie-break
        for j in np.flatnonzero(rng.random(idx.size) < eps):
            v = d.valid[ss[j]]
            a[j] = v[rng.integers(v.size)]
        s2 = d.nxt[ss, a]
        rwd = -d.cost[ss, a]
        at_goal = s2 == d.goal
        boot = np.where(at_goal, 0.0, np.max(Q[s2], axis=1))
        if k == d.max_steps - 1:
            rwd = np.where(at_goal, rwd, rwd - d.final[s2])
            boot = np.zeros_like(boot)
        flat = ss * 27 + a
        cnt = np.bincount(flat, minlength=S * 27)[flat]
        np.add.at(Q, (ss, a), alpha * (rwd + boot - Q[ss, a]) / cnt)
        ret[idx] += rwd
        s[idx] = s2
        alive[idx] = ~at_goal
    return float(ret.mean()), float(np.mean(~alive))


def _greedy(Q, d: Discrete):
    """The greedy path from the start (held at its end until K steps): (path, its discrete cost, steps, last state)."""
    s = d.start
    path = [np.array(d.grid.start)]
    greedy_cost = 0.0
    for _ in range(d.max_steps):
        if s == d.goal:
            break
        a = int(np.argmax(Q[s]))
        greedy_cost += float(d.cost[s, a])
        s = int(d.nxt[s, a])
        path.append(np.array(np.unravel_index(s, tuple(d.grid.size))))
    if s != d.goal:
        greedy_cost += float(d.final[s])
    steps = len(path) - 1
    while len(path) < d.K + 1:
        path.append(path[-1])
    return np.array(path), greedy_cost, steps, s


def learn(phi0, target, t_f, body: StsBody, r, *, support=None, opts: QLearningOptions = QLearningOptions(),
          progress=None):
    """Q-learning; returns (Motion re-scored, report, (Q, cost, next, final, grid, K))."""
    d = discrete_problem(phi0, target, t_f, body, r, support, opts)
    rng = np.random.default_rng(opts.seed)
    Q = np.zeros((d.cost.shape[0], 27))
    Q[~np.isfinite(d.cost)] = -np.inf           # moves off the grid are never taken
    Q[d.goal] = 0.0
    B = opts.batch
    n_iter = max(1, opts.episodes // B)
    returns, reached = [], []
    for it in range(n_iter):
        frac = it / max(n_iter - 1, 1)
        ret, got = _batch(Q, d, B, opts.epsilon * (opts.epsilon_final / opts.epsilon) ** frac,
                          opts.alpha * (opts.alpha_final / opts.alpha) ** frac, rng)
        returns.append(ret)
        reached.append(got)
        if progress is not None:
            progress(B)
    path, greedy_cost, steps, s = _greedy(Q, d)
    postures = d.grid.angles(path)
    tk = np.arange(len(path)) * d.dt
    tf_ = np.linspace(0.0, tk[-1], 241)
    p, v, a_ = smooth_path(tk, postures, tf_, nodes=opts.smooth_nodes)
    motion = score(tf_, p, v, a_, body, target, r, support)
    report = {"grid_steps_deg": [float(np.degrees(x)) for x in d.grid.delta],
              "grid_size": [int(x) for x in d.grid.size], "time_step_s": d.dt, "greedy_steps": steps,
              "reached_goal": bool(s == d.goal), "episodes": n_iter * B, "alpha": [opts.alpha, opts.alpha_final],
              "epsilon": [opts.epsilon, opts.epsilon_final], "seed": opts.seed,
              "learning_curve_mean_return": returns[:: max(1, len(returns) // 50)],
              "learning_curve_goal_rate": reached[:: max(1, len(reached) // 50)],
              "greedy_postures_rad": postures.tolist(), "greedy_value": float(Q[d.start].max()),
              "greedy_cost_discrete": greedy_cost}
    return motion, report, (Q, d.cost, d.nxt, d.final, d.grid, d.K)


def dynamic_programming(cost, nxt, final, goal, max_steps):
    """The exact optimum of the same discrete problem by backward induction
    over the episode's steps (the check that Q-learning converges towards it).
    Returns the optimal value (a cost) of every state."""
    V = final.copy()
    V[goal] = 0.0
    for _ in range(max_steps):
        nv = np.where(nxt >= 0, V[np.clip(nxt, 0, None)], np.inf)
        cand = np.where(nxt == goal, cost, cost + nv)
        V = np.minimum(np.min(cand, axis=1), np.inf)
        V[goal] = 0.0
    return V
