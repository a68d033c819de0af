"""An OpenSim session of a trial: model (.osim), coordinates (.mot), external
loads (.xml + .mot) and an InverseDynamicsTool setup (.xml), written as
OpenSim 4.x reads them, without needing the ``opensim`` package.

The model is planar in OpenSim's ground x-y plane, z out of the plane
(right-handed): for a seated trial ground is the chair frame of MODEL.md
section 1 (origin B, +x from the footrest towards the seat back, so the model
faces -x in OpenSim's GUI); for a sit-to-stand ground is MODEL.md section 2's
frame (origin at the ankle, the person faces +x).  Every body's frame has its
origin at the segment's lower joint and its x axis along the segment, so the
body's orientation about z is the segment's absolute angle.  Joints are
PinJoints about z with relative coordinates:

====================  ===================  ==================================
coordinate            value                generalized force (ID output)
====================  ===================  ==================================
``ankle_angle``       theta1 (phi1)        0 (seated: a torque-free pin); T1
``knee_angle``        theta2 - theta1      tau_k (seated); T2 (sit-to-stand)
``hip_angle``         theta3 - theta2      tau_h (seated); T3 (sit-to-stand)
====================  ===================  ==================================

A pin's generalized force is the torque its child receives about +z (the
parent the opposite), which is how MODEL.md defines tau_k (on the thigh) and
tau_h (on the torso), and T2, T3: the signs agree, no flip.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.body import Segment
from .csv import write_atomic

from .lab import write_storage

VERSION = "40600"
JOINTS = ("ankle", "knee", "hip")
COORDINATES = tuple(f"{j}_angle" for j in JOINTS)


@dataclass(frozen=True)
class Link:
    """One body of the chain: its name, its segment and its marker at the upper end."""

    name: str
    segment: Segment
    tip_marker: str


@dataclass(frozen=True)
class Load:
    """An external force on one body, in ground: force (n, 2) N, point (n, 2) m."""

    name: str
    body: str
    force: np.ndarray
    point: np.ndarray


def _v(*xs) -> str:
    return " ".join(f"{float(x):.12g}" for x in xs)


def _sub(parent, tag, text=None, **attrs):
    e = ET.SubElement(parent, tag, attrs)
    if text is not None:
        e.text = text
    return e


def _offset(parent, name, frame_path, xy):
    f = _sub(parent, "PhysicalOffsetFrame", name=name)
    _sub(f, "socket_parent", frame_path)
    _sub(f, "translation", _v(xy[0], xy[1], 0.0))
    _sub(f, "orientation", _v(0, 0, 0))
    return f


def model_xml(name: str, links: tuple[Link, Link, Link], ankle_xy, *, q0=(0.0, 0.0, 0.0),
              ground_points: dict[str, tuple[float, float]] | None = None) -> str:
    """The .osim text of a planar three-link chain: ``links`` from the ankle
    up, the first pinned to ground at ``ankle_xy`` (m); ``q0`` default
    coordinate values (rad); ``ground_points``: named frames on ground (the
    chair's A, B, C) for the GUI."""
    doc = ET.Element("OpenSimDocument", Version=VERSION)
    m = _sub(doc, "Model", name=name)
    _sub(m, "credits", "written by seatforce")
    _sub(m, "length_units", "meters")
    _sub(m, "force_units", "N")
    _sub(m, "gravity", _v(0.0, -9.81, 0.0))
    bodies = _sub(_sub(m, "BodySet", name="bodyset"), "objects")
    for lk in links:
        s = lk.segment
        b = _sub(bodies, "Body", name=lk.name)
        _sub(b, "mass", _v(s.mass_kg))
        _sub(b, "mass_center", _v(s.com_m, 0.0, 0.0))
        # planar: I about z is the segment's; about its long axis small, across it the same as z
        small = 1e-3 * s.inertia_kgm2
        _sub(b, "inertia", _v(small, s.inertia_kgm2, s.inertia_kgm2, 0, 0, 0))
    joints = _sub(_sub(m, "JointSet", name="jointset"), "objects")
    parents = [("/ground", ankle_xy)] + [(f"/bodyset/{lk.name}", (lk.segment.length_m, 0.0)) for lk in links[:2]]
    for k, (jn, lk) in enumerate(zip(JOINTS, links)):
        j = _sub(joints, "PinJoint", name=jn)
        pname = "ground" if k == 0 else links[k - 1].name
        _sub(j, "socket_parent_frame", f"{pname}_offset")
        _sub(j, "socket_child_frame", f"{lk.name}_offset")
        c = _sub(_sub(j, "coordinates"), "Coordinate", name=COORDINATES[k])
        _sub(c, "default_value", _v(q0[k]))
        _sub(c, "range", _v(-2 * np.pi, 2 * np.pi))
        _sub(c, "clamped", "false")
        frames = _sub(j, "frames")
        _offset(frames, f"{pname}_offset", parents[k][0], parents[k][1])
        _offset(frames, f"{lk.name}_offset", f"/bodyset/{lk.name}", (0.0, 0.0))
    markers = _sub(_sub(m, "MarkerSet", name="markerset"), "objects")
    for lk in links:
        mk = _sub(markers, "Marker", name=lk.tip_marker)
        _sub(mk, "socket_parent_frame", f"/bodyset/{lk.name}")
        _sub(mk, "location", _v(lk.segment.length_m, 0.0, 0.0))
    if ground_points:
        comps = _sub(m, "components")
        for nm, xy in ground_points.items():
            _offset(comps, nm, "/ground", xy)
    ET.indent(doc, "\t")
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="unicode") + "\n"


def loads_xml(name: str, loads: list[Load], datafile: str) -> str:
    """ExternalLoads: one ExternalForce per load, force and point in ground,
    columns ``<name>_vx, _vy, _vz, <name>_px, _py, _pz`` of ``datafile``."""
    doc = ET.Element("OpenSimDocument", Version=VERSION)
    el = _sub(doc, "ExternalLoads", name=name)
    objs = _sub(el, "objects")
    for ld in loads:
        f = _sub(objs, "ExternalForce", name=ld.name)
        _sub(f, "applied_to_body", ld.body)
        _sub(f, "force_expressed_in_body", "ground")
        _sub(f, "point_expressed_in_body", "ground")
        _sub(f, "force_identifier", f"{ld.name}_v")
        _sub(f, "point_identifier", f"{ld.name}_p")
        _sub(f, "data_source_name", datafile)
    _sub(el, "datafile", datafile)
    ET.indent(doc, "\t")
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="unicode") + "\n"


def setup_xml(name: str, model: str, coordinates: str, loads: str | None, t0: float, t1: float,
              output: str, results: str) -> str:
    """InverseDynamicsTool setup: ``results`` the folder to write into, the
    other names as OpenSim should open them; coordinates not filtered (they
    are smoothed already)."""
    doc = ET.Element("OpenSimDocument", Version=VERSION)
    t = _sub(doc, "InverseDynamicsTool", name=name)
    _sub(t, "results_directory", results)
    _sub(t, "model_file", model)
    _sub(t, "time_range", _v(t0, t1))
    _sub(t, "forces_to_exclude")
    _sub(t, "external_loads_file", loads or "")
    _sub(t, "coordinates_file", coordinates)
    _sub(t, "lowpass_cutoff_frequency_for_coordinates", "-1")
    _sub(t, "output_gen_force_file", output)
    ET.indent(doc, "\t")
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(doc, encoding="unicode") + "\n"


def session_files(directory, name: str, *, loads: bool) -> dict[str, Path]:
    """Every file a session named ``name`` puts in ``directory`` (absolute):
    model, motion, setup, loads and loads_data (with loads), and output, the
    ``<name>_id.sto`` OpenSim's InverseDynamicsTool writes there later."""
    # OpenSim opens a setup's files from the working directory, not the setup's
    # folder: absolute paths make the setup run from anywhere (results into d)
    d = Path(directory).resolve()
    files = {"model": d / f"{name}.osim", "motion": d / f"{name}_motion.mot", "setup": d / f"{name}_id_setup.xml"}
    if loads:
        files |= {"loads": d / f"{name}_loads.xml", "loads_data": d / f"{name}_loads.mot"}
    return files | {"output": d / f"{name}_id.sto"}


def _loads_columns(t, loads: list[Load]) -> dict[str, np.ndarray]:
    cols = {"time": t}
    for ld in loads:
        for k, ax in enumerate("xyz"):
            cols[f"{ld.name}_v{ax}"] = ld.force[:, k] if k < 2 else np.zeros(t.size)
        for k, ax in enumerate("xyz"):
            cols[f"{ld.name}_p{ax}"] = ld.point[:, k] if k < 2 else np.zeros(t.size)
    return cols


def write_session(directory, name: str, links, ankle_xy, t, theta, loads: list[Load] | None, *,
                  ground_points=None, time_range=None) -> dict[str, Path]:
    """Write the session into ``directory`` (:func:`session_files`):
    ``<name>.osim``, ``<name>_motion.mot`` (coordinates, rad),
    ``<name>_loads.xml`` + ``<name>_loads.mot`` (when there are loads) and
    ``<name>_id_setup.xml`` (writes ``<name>_id.sto``), all as one set
    (:class:`~seatforce.writers.atomic.OutputSet`): they appear together or
    not at all, and the folder is made only then.

    Parameters
    ----------
    t : (n,) s; theta : (n, 3) absolute segment angles (rad).
    """
    from .atomic import OutputSet

    d = Path(directory)
    check_folder(d, f"{name}_id_setup.xml")
    theta = np.asarray(theta, float)
    q = np.column_stack([theta[:, 0], theta[:, 1] - theta[:, 0], theta[:, 2] - theta[:, 1]])
    files = session_files(d, name, loads=bool(loads))
    with OutputSet() as out:
        _text(out.path(files["model"]), model_xml(name, links, ankle_xy, q0=q[0], ground_points=ground_points))
        write_storage(out.path(files["motion"]), {"time": t, **{c: q[:, k] for k, c in enumerate(COORDINATES)}},
                      name=f"{name}_motion")
        if loads:
            write_storage(out.path(files["loads_data"]), _loads_columns(t, loads), name=f"{name}_loads")
            _text(out.path(files["loads"]), loads_xml(f"{name}_loads", loads, str(files["loads_data"])))
        _text(out.path(files["setup"]), setup_xml(
            f"{name}_id", str(files["model"]), str(files["motion"]), str(files["loads"]) if loads else None,
            *(time_range or (float(t[0]), float(t[-1]))), files["output"].name, str(files["setup"].parent)))
    return files


MAX_SETUP_BYTES = 10_000_000
"""An .xml file in the export folder larger than this is not read (no setup is that large)."""


def check_folder(d: Path, setup: str) -> None:
    """The folder must not already hold another InverseDynamicsTool setup
    (the session's one is replaced).  Only regular files are read: a FIFO or
    a device named ``*.xml`` is never opened."""
    from ..errors import TrialError

    if d.exists() and not d.is_dir():
        raise TrialError(d, "exists and is not a folder")
    if not d.is_dir():
        return
    for p in sorted(d.glob("*.xml")):
        if p.name == setup or not p.is_file() or p.stat().st_size > MAX_SETUP_BYTES:
            continue
        with open(p, "rb") as fh:
            head = fh.read(MAX_SETUP_BYTES)
        if b"<InverseDynamicsTool" in head:
            raise TrialError(d, f"already holds another InverseDynamicsTool setup ({p.name}); "
                             "export into an empty folder")


def _text(path, text):
    write_atomic(path, [text])


SEATED_LINKS = ("shank", "thigh", "torso")
STS_LINKS = ("shank", "thigh", "hat")
TIP_MARKERS = ("knee", "hip", "shoulder")


def session_name(name: str) -> str:
    s = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in name).strip("_")
    return s or "seatforce"


def export_seated(directory, config, cols) -> dict[str, Path]:
    """The seated session of a trial: ``config`` a TrialConfig; ``cols`` the
    columns of forces.csv (time, theta1..3 and the twelve quantities)."""
    from ..quantities import QUANTITIES

    from ..model.chain import chain_state
    from ..model.contacts import contact_loads
    body, chair = config.body, config.chair
    t = np.asarray(cols["time"], float)
    theta = np.column_stack([cols[f"theta{k}"] for k in (1, 2, 3)])
    zero = np.zeros_like(theta)
    state = chain_state(theta, zero, zero, body, chair, close_torso=False)
    x = np.column_stack([np.asarray(cols[q], float) if q in cols else np.zeros(t.size) for q in QUANTITIES])
    body_of = {"F_a": "shank", "F_B": "thigh", "F_C": "torso"}
    loads = [Load(nm, body_of[nm], f, p) for nm, (f, p) in contact_loads(x, state, chair).items()]
    links = tuple(Link(n, s, m) for n, s, m in zip(SEATED_LINKS, body.segments, TIP_MARKERS))
    return write_session(directory, session_name(config.name), links, chair.A, t, theta, loads,
                         ground_points={"chair_A": tuple(chair.A), "chair_B": (0.0, 0.0),
                                        "chair_C": tuple(chair.C)})


def export_sts(directory, name: str, body, t, phi, *, support=None, f=None, time_range=None) -> dict[str, Path]:
    """The sit-to-stand session: ankle pinned at ground's origin (MODEL.md
    section 2: x forward, y up), ``phi`` (n, 3) absolute angles (rad); with a
    walker handle ``support`` = (X_Q, Y_Q) m, its pull ``f`` (n,) N on the
    HAT's tip as an external load; ``time_range``: the ID setup's (s)."""
    links = tuple(Link(n, s, m) for n, s, m in zip(STS_LINKS, body.segments, TIP_MARKERS))
    loads = None
    if support is not None and f is not None:
        phi = np.asarray(phi, float)
        tip = np.stack([(body.l * np.cos(phi)).sum(1), (body.l * np.sin(phi)).sum(1)], 1)
        d = np.asarray(support, float) - tip
        pull = np.asarray(f, float)[:, None] * d / np.linalg.norm(d, axis=1)[:, None]
        loads = [Load("support", "hat", pull, tip)]
    return write_session(directory, session_name(name), links, (0.0, 0.0), t, phi, loads, time_range=time_range)
