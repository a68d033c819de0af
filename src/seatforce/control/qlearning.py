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


def learn(phi0, target, t_f, body: StsBody, r, *, support=None, opts: QLearningOptions = QLearningOptions(),
          progress=None):
    """Q-learning; returns (Motion re-scored, report, (Q, cost, next, final, grid, K))."""
    grid = Grid(phi0, target, np.radians(opts.step_deg), opts.margin)
    K = int(np.ceil(opts.slack * grid.n_path.max()))
    dt = t_f / K
    cost, nxt = step_costs(grid, dt, body, r, support)
    S = cost.shape[0]
    final = 0.5 * np.sum((grid.angles(np.stack(np.unravel_index(np.arange(S), tuple(grid.size)), 1))
                          - np.asarray(target)) ** 2, 1)
    goal = int(grid.flat(grid.target))
    rng = np.random.default_rng(opts.seed)
    Q = np.zeros((S, 27))
    Q[~np.isfinite(cost)] = -np.inf           # moves off the grid are never taken
    Q[goal] = 0.0
    valid_lists = [np.flatnonzero(np.isfinite(cost[s_])) for s_ in range(S)]
    s_start = int(grid.flat(grid.start))
    max_steps = int(np.ceil(opts.max_steps_factor * K))
    B = opts.batch
    n_iter = max(1, opts.episodes // B)
    returns, reached = [], []
    for it in range(n_iter):
        frac = it / max(n_iter - 1, 1)
        eps = opts.epsilon * (opts.epsilon_final / opts.epsilon) ** frac
        alpha = opts.alpha * (opts.alpha_final / opts.alpha) ** frac
        s = np.full(B, s_start)
        alive = np.ones(B, bool)
        ret = np.zeros(B)
        for k in range(max_steps):
            idx = np.flatnonzero(alive)
            if idx.size == 0:
                break
            ss = s[idx]
            q = Q[ss]
            greedy = np.argmax(q + 1e-12 * rng.random(q.shape), axis=1)       # random tie-break
            explore = rng.random(idx.size) < eps
            a = greedy.copy()
            for j in np.flatnonzero(explore):
                v = valid_lists[ss[j]]
                a[j] = v[rng.integers(v.size)]
            s2 = nxt[ss, a]
            rwd = -cost[ss, a]
            at_goal = s2 == goal
            last = k == max_steps - 1
            boot = np.where(at_goal, 0.0, np.max(Q[s2], axis=1))
            if last:
                rwd = np.where(at_goal, rwd, rwd - final[s2])
                boot = np.zeros_like(boot)
            target_q = rwd + boot
            # Watkins: Q(s,a) <- Q(s,a) + alpha (r + max_a' Q(s',a') - Q(s,a)), duplicates averaged
            flat = ss * 27 + a
            cnt = np.bincount(flat, minlength=S * 27)[flat]
            np.add.at(Q, (ss, a), alpha * (target_q - Q[ss, a]) / cnt)
            ret[idx] += rwd
            s[idx] = s2
            alive[idx] = ~at_goal
        returns.append(float(ret.mean()))
        reached.append(float(np.mean(~alive)))
        if progress is not None:
            progress(B)
    # the greedy motion, held at its end until t_f
    s = s_start
    path = [np.array(grid.start)]
    greedy_cost = 0.0
    for k in range(max_steps):
        if s == goal:
            break
        a = int(np.argmax(Q[s]))
        greedy_cost += float(cost[s, a])
        s = int(nxt[s, a])
        path.append(np.array(np.unravel_index(s, tuple(grid.size))))
    if s != goal:
        greedy_cost += float(final[s])
    steps = len(path) - 1
    while len(path) < K + 1:
        path.append(path[-1])
    postures = grid.angles(np.array(path))
    tk = np.arange(len(path)) * dt
    tf_ = np.linspace(0.0, tk[-1], 241)
    p, v, a_ = smooth_path(tk, postures, tf_, nodes=opts.smooth_nodes)
    motion = score(tf_, p, v, a_, body, target, r, support)
    report = {"grid_steps_deg": [float(np.degrees(d)) for d in grid.delta], "grid_size": [int(x) for x in grid.size],
              "time_step_s": dt, "greedy_steps": steps, "reached_goal": bool(s == goal),
              "episodes": n_iter * B, "alpha": [opts.alpha, opts.alpha_final],
              "epsilon": [opts.epsilon, opts.epsilon_final], "seed": opts.seed,
              "learning_curve_mean_return": returns[:: max(1, len(returns) // 50)],
              "learning_curve_goal_rate": reached[:: max(1, len(reached) // 50)],
              "greedy_postures_rad": postures.tolist(), "greedy_value": float(Q[s_start].max()),
              "greedy_cost_discrete": greedy_cost}
    return motion, report, (Q, cost, nxt, final, grid, K)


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
