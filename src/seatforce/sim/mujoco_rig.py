"""The seated rig as a MuJoCo model, stepped and read out in MODEL.md's frames.

An independent physics bench (issue 20): the three links of seed 000 as a
kinematic tree in MuJoCo (the ``mujoco`` package, imported inside the
functions), planar in the chair's x-y plane with every hinge about z and
gravity along -y:

- the shank pinned at the ankle A on the footrest (a torque-free hinge to
  the world), the thigh hinged to it at the knee K, the torso at the hip H,
  with a torque motor at the knee and one at the hip;
- the seat edge B and the seat-back edge C are small spheres of radius r
  fixed in the world at B and C; the thigh and the torso each carry a thin
  box whose face towards the edge lies r off the segment line (on the side of
  the contact normal n_B = (-sin th2, cos th2), n_C likewise).  The sphere
  touches that face when B (C) lies on the segment line, so in contact the
  thigh line passes through B, and the torso line through C, to within the
  penetration (a few micrometres), and the contact normal is exactly n_B
  (n_C).  The tangential force acts r + penetration/2 off the line: a moment
  of at most (r + penetration) |F_T| that eq. (1) does not carry.
- compliant contacts (``solref``, ``solimp``), elliptic friction cones,
  condim 3, friction coefficients mu_B, mu_C: a contact sticks while its
  force is strictly inside the cone and slides on its edge.

:func:`run_rig` steps the model on a given time grid (variable steps, so that
camera frames and force-plate samples both fall on engine states) with a
torque controller, and records at every grid time the state, the engine's
accelerations, the contact forces (``mj_contactForce``) and the joint
reactions (``cfrc_int``, which ``mj_step2`` computes before it integrates
because the model carries a torque sensor), all in world
(chair) coordinates: :class:`RigRecord`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model.body import Body, Chair
from ..model.chain import HEAD_TOP_FACTOR

BOX_THICKNESS_M = 0.04
"""Thickness of the thigh's and torso's contact boxes (m): thin, so the face is a line."""


@dataclass(frozen=True)
class ContactParams:
    """Contact model of the seat edge B and the seat-back edge C.

    Attributes
    ----------
    edge_radius_m : float
        Radius r (m) of the spheres at B and C; the segments' contact faces sit
        r off their lines, so that the lines pass through B and C in contact.
        The tangential force acts about r off the line (module docstring).
    timeconst_s : float
        ``solref[0]``: time constant (s) of the contact's soft constraint;
        smaller is stiffer (MuJoCo keeps it >= 2 timesteps).
    dampratio : float
        ``solref[1]``: damping ratio (1 = critical).
    solimp : tuple of 5 floats
        ``solimp`` (dmin, dmax, width_m, midpoint, power): impedance d, from
        dmin at zero penetration to dmax at ``width_m``; the regulariser is
        (1 - d)/d, the share of the constraint that stays soft.
    impratio : float
        Ratio of the frictional to the normal impedance (elliptic cones): the
        friction constraint is impratio times harder than the normal one, so
        the creep of a sticking contact is impratio times slower.
    noslip_iterations : int
        MuJoCo's post-processing of frictional slip (0 = off).
    timestep_s : float
        The largest engine step (s); steps are shortened to land on the
        camera frames and force-plate samples.
    """

    edge_radius_m: float = 0.001
    timeconst_s: float = 0.005
    dampratio: float = 1.0
    solimp: tuple[float, float, float, float, float] = (0.0, 0.95, 0.001, 0.5, 2.0)
    impratio: float = 50.0
    noslip_iterations: int = 0
    timestep_s: float = 0.001


def _inertial(seg) -> str:
    """MJCF inertial of a segment: mass, CoM on the segment line from its lower joint, inertia."""
    I = seg.inertia_kgm2  # noqa: E741 - the paper's symbol; only Izz acts in the plane
    return f'<inertial pos="{seg.com_m!r} 0 0" mass="{seg.mass_kg!r}" diaginertia="{I!r} {I!r} {I!r}"/>'


def _box(name: str, length: float, r: float) -> str:
    """A contact box from the segment's lower joint along its line, its lower face r above the line."""
    h = BOX_THICKNESS_M
    return (f'<geom name="{name}" type="box" size="{length / 2!r} {h / 2!r} 0.1" '
            f'pos="{length / 2!r} {r + h / 2!r} 0" contype="0" conaffinity="0"/>')


def rig_xml(body: Body, chair: Chair, mu: tuple[float, float], contact: ContactParams) -> str:
    """MJCF text of the rig (module docstring).

    Parameters
    ----------
    body, chair : segment parameters and chair geometry (MODEL.md section 1).
    mu : (mu_B, mu_C), the true friction coefficients of the two contacts.
    contact : the contact model.

    Joint coordinates: qpos = (theta1, theta2 - theta1, theta3 - theta2) (rad),
    the motors' torques act on the thigh (knee) and the torso (hip), CCW
    positive: tau_k and tau_h of MODEL.md.
    """
    A, C = [float(v) for v in chair.A], [float(v) for v in chair.C]
    r = contact.edge_radius_m
    tc, dr = contact.timeconst_s, contact.dampratio
    si = " ".join(repr(float(v)) for v in contact.solimp)
    L1, L2, L3 = (float(v) for v in body.L)
    pair = ('<pair geom1="{e}" geom2="{s}" condim="3" friction="{m!r} {m!r} 0.001 0.0001 0.0001" '
            f'solref="{tc!r} {dr!r}" solimp="{si}"/>')
    return f"""<mujoco model="seatforce-rig">
  <compiler angle="radian"/>
  <option timestep="{contact.timestep_s!r}" gravity="0 -9.81 0" cone="elliptic" impratio="{contact.impratio!r}"
          noslip_iterations="{contact.noslip_iterations}" integrator="Euler" solver="Newton"
          iterations="200" tolerance="1e-12"/>
  <worldbody>
    <geom name="edge_B" type="sphere" size="{r!r}" pos="0 0 0" contype="0" conaffinity="0"/>
    <geom name="edge_C" type="sphere" size="{r!r}" pos="{C[0]!r} {C[1]!r} 0" contype="0" conaffinity="0"/>
    <body name="shank" pos="{A[0]!r} {A[1]!r} 0">
      <joint name="ankle" type="hinge" axis="0 0 1"/>
      {_inertial(body.shank)}
      <body name="thigh" pos="{L1!r} 0 0">
        <joint name="knee" type="hinge" axis="0 0 1"/>
        {_inertial(body.thigh)}
        {_box("thigh_face", L2, r)}
        <site name="knee"/>
        <body name="torso" pos="{L2!r} 0 0">
          <joint name="hip" type="hinge" axis="0 0 1"/>
          {_inertial(body.torso)}
          {_box("torso_face", HEAD_TOP_FACTOR * L3, r)}
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    {pair.format(e="edge_B", s="thigh_face", m=float(mu[0]))}
    {pair.format(e="edge_C", s="torso_face", m=float(mu[1]))}
  </contact>
  <actuator>
    <motor name="knee_motor" joint="knee"/>
    <motor name="hip_motor" joint="hip"/>
  </actuator>
  <sensor>
    <torque name="knee_torque" site="knee"/>
  </sensor>
</mujoco>
"""


def build_rig(body: Body, chair: Chair, mu: tuple[float, float], contact: ContactParams):
    """The compiled ``mujoco.MjModel`` and a fresh ``MjData`` of :func:`rig_xml`."""
    import mujoco
    model = mujoco.MjModel.from_xml_string(rig_xml(body, chair, mu, contact))
    return model, mujoco.MjData(model)


@dataclass(frozen=True)
class RigRecord:
    """What the engine did, at each of n grid times (chair frame, SI units).

    t : (n,) s.  qpos, qvel, qacc : (n, 3) joint coordinates (theta1, theta2 -
    theta1, theta3 - theta2) with the engine's rates and accelerations.
    F_B, F_C : (n, 2) contact force of the edge on the thigh (torso), N, zero
    out of contact.  pen_B, pen_C : (n,) penetration (m, >= 0; 0 out of
    contact).  lever_B, lever_C : (n,) distance (m) of the contact point from
    the segment line.  slip_B, slip_C : (n,) velocity (m/s) of the segment's
    material point at the contact along t_B = -u2 (t_C = -u3), the engine's
    own slip speed (= ds_B/dt of MODEL.md); NaN out of contact.
    F_a, F_k, F_h : (n, 2) force of the footrest on the shank at A, of the
    shank on the thigh at K, of the thigh on the torso at H (N), from
    ``cfrc_int``.  M_joint : (n, 3) the z moments (N m) that the same
    ``cfrc_int`` carries about A, K and H (the ankle's is zero, a pin).
    tau : (n, 2) motor torques tau_k, tau_h (N m).  ncon : (n,) contacts.
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    F_B: np.ndarray
    F_C: np.ndarray
    pen_B: np.ndarray
    pen_C: np.ndarray
    lever_B: np.ndarray
    lever_C: np.ndarray
    slip_B: np.ndarray
    slip_C: np.ndarray
    F_a: np.ndarray
    F_k: np.ndarray
    F_h: np.ndarray
    M_joint: np.ndarray
    tau: np.ndarray
    ncon: np.ndarray

    @property
    def theta(self) -> np.ndarray:
        """(n, 3) absolute segment angles (rad)."""
        return np.cumsum(self.qpos, axis=1)

    @property
    def dtheta(self) -> np.ndarray:
        """(n, 3) absolute angular rates (rad/s)."""
        return np.cumsum(self.qvel, axis=1)

    @property
    def ddtheta(self) -> np.ndarray:
        """(n, 3) absolute angular accelerations (rad/s^2), the engine's."""
        return np.cumsum(self.qacc, axis=1)


_RAW = {"qpos": (3,), "qvel": (3,), "qacc": (3,), "tau": (2,), "cfrc": (3, 6), "xpos": (3, 3),
        "xmat": (2, 3, 3), "com": (3,), "ncon": (), "on": (2,), "frame": (2, 3, 3), "f": (2, 3),
        "dist": (2,), "pos": (2, 3), "vel": (2, 3)}
"""Per-step copies of the engine's arrays (slot 0 of the contact fields: B, slot 1: C)."""


def _copy_contacts(model, data, faces: tuple[int, int], raw: dict, i: int, res: np.ndarray) -> None:
    """The contacts of step i as MuJoCo has them: frame, force in the contact
    frame (``mj_contactForce``), distance, point and velocity in the frame
    (``efc_vel``), in the slot of the segment face they touch.  The force and
    velocity are geom2's relative to geom1; slots touched on geom1 are negated."""
    import mujoco
    c = data.contact
    for k in range(data.ncon):
        g1, g2 = int(c.geom1[k]), int(c.geom2[k])
        slot = 0 if faces[0] in (g1, g2) else 1
        sign = 1.0 if g2 == faces[slot] else -1.0
        mujoco.mj_contactForce(model, data, k, res)
        adr = int(c.efc_address[k])
        raw["on"][i, slot] = 1.0
        raw["frame"][i, slot] = c.frame[k].reshape(3, 3)
        raw["f"][i, slot] = sign * res[:3]
        raw["vel"][i, slot] = sign * data.efc_vel[adr:adr + 3]
        raw["dist"][i, slot] = c.dist[k]
        raw["pos"][i, slot] = c.pos[k]


def _record(raw: dict, times: np.ndarray) -> RigRecord:
    """RigRecord from the per-step copies (vectorised over the steps)."""
    on = raw["on"] > 0
    F = np.einsum("nsji,nsj->nsi", raw["frame"], raw["f"])       # world force on the segment
    v = np.einsum("nsji,nsj->nsi", raw["frame"][:, :, 1:], raw["vel"][:, :, 1:])   # tangential velocity
    u = raw["xmat"][:, :, :, 0]                                   # segment axes u2, u3 (world)
    nrm = raw["xmat"][:, :, :, 1]                                 # n_B, n_C
    rel = raw["pos"] - raw["xpos"][:, 1:]
    lever = np.where(on, np.einsum("nsi,nsi->ns", rel, nrm), 0.0)
    slip = np.where(on, -np.einsum("nsi,nsi->ns", v, u), np.nan)  # along t = -u
    pen = np.where(on, np.maximum(-raw["dist"], 0.0), 0.0)
    f_int, t_int = raw["cfrc"][:, :, 3:], raw["cfrc"][:, :, :3]
    arm = raw["com"][:, None, :] - raw["xpos"]                    # joint -> reference point of cfrc_int
    M = t_int[:, :, 2] + arm[:, :, 0] * f_int[:, :, 1] - arm[:, :, 1] * f_int[:, :, 0]
    return RigRecord(t=np.asarray(times, float), qpos=raw["qpos"], qvel=raw["qvel"], qacc=raw["qacc"],
                     F_B=F[:, 0, :2], F_C=F[:, 1, :2], pen_B=pen[:, 0], pen_C=pen[:, 1],
                     lever_B=lever[:, 0], lever_C=lever[:, 1], slip_B=slip[:, 0], slip_C=slip[:, 1],
                     F_a=f_int[:, 0, :2], F_k=f_int[:, 1, :2], F_h=f_int[:, 2, :2], M_joint=M,
                     tau=raw["tau"], ncon=raw["ncon"])


def run_rig(model, data, times: np.ndarray, q0: np.ndarray,
            control: Callable[[int, np.ndarray, np.ndarray], np.ndarray]) -> RigRecord:
    """Step the rig through ``times`` and record each state before its step.

    Parameters
    ----------
    model, data : from :func:`build_rig`.
    times : (n,) increasing grid (s); the step from times[i] to times[i + 1]
        is that difference (the last one repeats the one before).
    q0 : (3,) initial joint coordinates (rad); the rig starts at rest.
    control : ``control(i, qpos, qvel) -> (tau_k, tau_h)`` in N m, called once
        per step with the state at times[i].

    Returns
    -------
    RigRecord at the n grid times.
    """
    import mujoco
    n = times.size
    body = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, nm) for nm in ("shank", "thigh", "torso")]
    faces = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, nm) for nm in ("thigh_face", "torso_face"))
    root = int(model.body_rootid[body[0]])
    raw = {k: np.zeros((n, *shape)) for k, shape in _RAW.items()}
    res = np.zeros(6)
    dts = np.diff(times)
    dts = np.append(dts, dts[-1] if dts.size else model.opt.timestep)
    mujoco.mj_resetData(model, data)
    data.qpos[:] = q0
    data.time = float(times[0])
    for i in range(n):
        model.opt.timestep = float(dts[i])
        mujoco.mj_step1(model, data)          # positions, velocities, contacts of this state
        raw["qpos"][i], raw["qvel"][i] = data.qpos, data.qvel
        data.ctrl[:] = control(i, raw["qpos"][i], raw["qvel"][i])
        # forces, accelerations and (for the torque sensor) cfrc_int of this state, then the
        # Euler step, which leaves all of them as they were
        mujoco.mj_step2(model, data)
        raw["qacc"][i], raw["tau"][i], raw["ncon"][i] = data.qacc, data.actuator_force[:2], data.ncon
        raw["cfrc"][i], raw["xpos"][i] = data.cfrc_int[body], data.xpos[body]
        raw["xmat"][i] = data.xmat[body[1:]].reshape(2, 3, 3)
        raw["com"][i] = data.subtree_com[root]
        _copy_contacts(model, data, faces, raw, i, res)
    return _record(raw, times)
