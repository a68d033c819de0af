"""The run's facts as typed objects, and their JSON form (``--report``).

The pipeline returns an :class:`IdentifyReport`; the command line prints it,
batch collects it, ``--report FILE.json`` writes :func:`as_json_dict` of it.
Keys are documented in ``docs/report.md``.
"""
from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from .estimation.results import FrictionEstimate, SolverReport




@dataclasses.dataclass(frozen=True)
class ChannelNoise:
    """Noise level of one measured kinematic channel (an angle or a marker
    coordinate): sd in ``unit`` and where it came from."""

    channel: str
    sd: float
    unit: str
    source: str


@dataclasses.dataclass(frozen=True)
class KinematicsReport:
    """What the smoother used and counted.

    smoother : "kalman", "poly4", ...; source : "angles", "markers", "video",
    "c3d", ...; channels : noise per measured channel; missing : samples absent
    in the data (over the output rows); bridged : missing samples the smoother
    bridged; rejected : samples rejected as tracking glitches;
    video_frames_missing : frames the video's header declares but that could
    not be read (None: not from a video); process_density : per degree of
    freedom; notes : warnings of the kinematic stage.
    """

    smoother: str
    source: str
    channels: tuple[ChannelNoise, ...] = ()
    missing: int = 0
    bridged: int = 0
    rejected: int = 0
    video_frames_missing: int | None = None
    process_density: tuple[float, ...] = ()
    order: int | None = None
    notes: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class ForceDataReport:
    """One measured quantity: samples in the file or log, missing (lost or
    invalid) among them, frames with no valid sample, its noise sd and source."""

    quantity: str
    samples: int
    missing: int
    frames_without: int
    sd: float | None
    sd_source: str


@dataclasses.dataclass(frozen=True)
class IdentifyReport:
    """The facts of one ``identify`` run."""

    trial: str
    method: str
    smoother: str
    frames: int
    kinematics: KinematicsReport
    forces: tuple[ForceDataReport, ...]
    seat: str
    solve: str
    solver: SolverReport | None
    friction: FrictionEstimate
    contacts: dict | None = None
    band_share: dict | None = None
    unsolved_frames: int = 0
    F_aN_rmse_vs_measured: float | None = None
    warnings: tuple[str, ...] = ()
    timings_s: dict | None = None
    version: str = ""
    windows: dict | None = None
    events: tuple | None = None
    """The extensor thrusts (seatforce.events.ThrustEvent), when asked for (``identify --report``)."""
    lab_events: tuple = ()
    """A lab recording's own events (C3D EVENT group): (context, label, time_s)."""

    def force(self, name: str) -> ForceDataReport | None:
        return next((f for f in self.forces if f.quantity == name), None)


@dataclasses.dataclass(frozen=True)
class StsTorquesReport:
    """The facts of one ``sts torques`` run: frames, the analysed phase
    (seat-off and where it came from), the smoother's noise per channel, the
    measured motion's cost J and mean |T| over the phase, the feet plate's
    residual (implied - measured, RMS) and the band's shares."""

    trial: str
    frames: int
    phase_frames: int
    whole_trial: bool
    seat_off_s: float | None
    seat_off_from: str
    kinematics: KinematicsReport
    cost_J: float
    mean_abs_torque_Nm: float
    feet_plate_residual: dict | None = None
    plates: dict | None = None
    band_share: dict | None = None
    warnings: tuple[str, ...] = ()
    version: str = ""
    lab_events: tuple = ()
    """A lab recording's own events (C3D EVENT group): (context, label, time_s)."""


@dataclasses.dataclass(frozen=True)
class LiveReport:
    """The facts of one ``live`` session, written at its end (also after Ctrl-C).

    frames : camera frames tracked; rows : rows written (one per frame from
    time zero); skipped : rows written without estimation (the machine could
    not keep up); unsolved : rows the QP left without forces; latency_s,
    window_cost_s : percentiles (p50, p99, max); force_plate : frames, lost,
    invalid, malformed, duplicates; force_timeouts : blocks estimated without
    waiting longer for the force; delay_s : percentiles of the whole delay
    (frame to row written); stages_s : per stage (decode, track, window,
    write, publish, page) its cost's percentiles; thrusts : the extensor
    thrusts found (docs/events.md; an open one at the end as incomplete);
    seat_bus : the seat frames sent (frames per message, clipped, send
    errors) or None; cadence : what the OS granted the processes; fused : the
    forces each window fuses (F_aN and what ``[forceplate] signals`` maps);
    friction : the coefficients the windows used (mu_B, mu_C, their sd, source).
    """

    config: str
    output: str
    frames: int
    rows: int
    skipped: int
    unsolved: int
    latency_s: dict
    window_cost_s: dict
    force_plate: dict | None
    force_timeouts: int
    recording: str | None = None
    camera_error: str | None = None
    bus_error: str | None = None
    version: str = ""
    delay_s: dict = dataclasses.field(default_factory=dict)
    stages_s: dict = dataclasses.field(default_factory=dict)
    thrusts: tuple = ()
    seat_bus: dict | None = None
    cadence: str = ""
    fused: tuple = ()
    friction: dict | None = None


def percentiles(values) -> dict:
    """p50, p99 and max of a list of numbers (empty dict when none)."""
    a = np.asarray(values, float)
    if not a.size:
        return {}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def as_json_dict(obj):
    """A JSON-able form of a report: dataclasses as objects, enums as their
    values, arrays as lists, non-finite floats as null."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: as_json_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, dict):
        return {str(k): as_json_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_json_dict(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [as_json_dict(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj
