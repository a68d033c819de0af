"""The contact forces of the seated model as vectors at their points of
application (MODEL.md section 1), for tools that take loads in a fixed frame
(OpenSim's external loads).

F_a acts on the shank at the ankle A; F_B on the thigh and F_C on the torso,
each where the segment's line meets the edge's normal: K + s_B u2 and
H + s_C u3 (B and C themselves while the chain is closed).  These are the
points whose moments eq. (1) uses: (s_B - l2) F_BN about the thigh's centre
of mass, (s_C - l3) F_CN about the torso's.
"""
from __future__ import annotations

import numpy as np

from .body import Chair
from .chain import ChainState
from .dynamics import IDX


def contact_loads(x, state: ChainState, chair: Chair) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Contact forces on the body in the chair frame.

    Parameters
    ----------
    x : (n, 12) the twelve quantities (N, N m), order of seatforce.QUANTITIES.
    state : the chain's kinematics at the same n samples.

    Returns
    -------
    {"F_a": (force, point), "F_B": ..., "F_C": ...}: force (n, 2) N and point
    of application (n, 2) m, chair frame (origin B, +x towards the seat back).
    """
    x = np.asarray(x, float)
    th = state.theta
    n = th.shape[0]
    sf, cf = np.sin(chair.footrest), np.cos(chair.footrest)
    FaN, FaT = x[:, IDX["F_aN"]], x[:, IDX["F_aT"]]
    F_a = np.stack([FaN * sf + FaT * cf, FaN * cf - FaT * sf], 1)
    out = {"F_a": (F_a, np.broadcast_to(chair.A, (n, 2)).copy())}
    for name, k, base, s in (("F_B", 1, state.knee, state.s_B), ("F_C", 2, state.hip, state.s_C)):
        u = np.stack([np.cos(th[:, k]), np.sin(th[:, k])], 1)
        nrm = np.stack([-u[:, 1], u[:, 0]], 1)
        FN, FT = x[:, IDX[f"{name}N"]], x[:, IDX[f"{name}T"]]
        out[name] = (FN[:, None] * nrm - FT[:, None] * u, base + s[:, None] * u)
    return out
