"""The choices of an identification, as types (not strings).

``Method`` says how the forces are solved, a smoother dataclass how the
angles become rates and accelerations, :class:`Windows` how a long
recording is cut.  Every function of the public API also takes the
command line's words (``"qp"``, ``"poly4"``, ``"butter:6"``) and turns them
into these with :func:`method_of` and :func:`smoother_of`, so a typo fails
at once with the valid choices.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Union


class Method(str, enum.Enum):
    """How the twelve quantities are solved from the kinematics and the plate.

    QP: the constrained estimate (normal forces >= 0, friction inside its
    Coulomb bound, the measured forces as noisy measurements) with 95 % bands.
    EXACT: the paper's exact solve, G2 with the measured F_aN where the seat
    contact is on, G1 where it is off, friction tied with the paper's fixed sign.
    """

    QP = "qp"
    EXACT = "exact"


class SeatContact(str, enum.Enum):
    """trial.toml's ``[seat_contact] mode``: the thigh rests on B ("on"), is
    lifted ("off"), or the data decide frame by frame ("auto")."""

    ON = "on"
    OFF = "off"
    AUTO = "auto"


@dataclass(frozen=True)
class Kalman:
    """The default smoother: an iterated Kalman (RTS) smoother through the
    closed chain, noise levels from the data, gaps bridged, glitches rejected
    (docs/kinematics.md).  order : 3 (white jerk) or 4 (white snap)."""

    order: int = 3

    @property
    def name(self) -> str:
        return "kalman"


@dataclass(frozen=True)
class Poly4:
    """The paper's smoother: a 4th-order polynomial per angle over the whole
    trial, differentiated analytically."""

    @property
    def name(self) -> str:
        return "poly4"


@dataclass(frozen=True)
class Butterworth:
    """A comparison: zero-lag Butterworth low-pass at ``cutoff_hz`` (Hz) of
    order ``order``, derivatives by finite differences."""

    cutoff_hz: float
    order: int = 4

    def __post_init__(self) -> None:
        if not self.cutoff_hz > 0:
            raise ValueError(f"Butterworth cut-off must be > 0 Hz, not {self.cutoff_hz!r}")

    @property
    def name(self) -> str:
        return f"butter:{self.cutoff_hz:g}"


@dataclass(frozen=True)
class Spline:
    """A comparison: a smoothing spline per angle, its smoothing chosen by
    generalised cross-validation (``lam`` None) or given."""

    lam: float | None = None

    @property
    def name(self) -> str:
        return "spline"


Smoother = Union[Kalman, Poly4, Butterworth, Spline]
"""Any of the smoothers."""

AUTO_WINDOW_FRAMES = 20_000
"""Without a window size, a trial above this many frames is identified in windows (in this process)."""
DEFAULT_WINDOW_FRAMES = 5000
"""The rows of a window's core when the size is automatic."""


@dataclass(frozen=True)
class Windows:
    """How to cut a long recording (docs/long-recordings.md).

    frames : rows per window's core; None: automatic (windows of
        DEFAULT_WINDOW_FRAMES above AUTO_WINDOW_FRAMES rows, else one solve);
        0: never window;
    margin : rows solved on either side of a core and discarded;
    workers : local Dask worker processes (None or 1: in this process);
    scheduler : tcp://host:port of a running Dask scheduler;
    progress : a progress bar on stderr.
    """

    frames: int | None = None
    margin: int = 300
    workers: int | None = None
    scheduler: str | None = None
    progress: bool = False

    def __post_init__(self) -> None:
        if (self.frames is not None and self.frames < 0) or self.margin < 0:
            raise ValueError(f"window frames and margin must be >= 0, not {self.frames}, {self.margin}")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers must be at least 1, not {self.workers}")

    def resolved(self, n_rows: int) -> "Windows | None":
        """These windows with their size fixed for a trial of n_rows output
        rows, or None where the trial is solved whole."""
        from dataclasses import replace
        frames = self.frames
        if frames is None:
            frames = DEFAULT_WINDOW_FRAMES if n_rows > AUTO_WINDOW_FRAMES else 0
        return replace(self, frames=frames) if 0 < frames < n_rows else None


def method_of(value: "Method | str") -> Method:
    """A Method from itself or its word ("qp", "exact")."""
    try:
        return Method(value)
    except ValueError:
        raise ValueError(f"unknown method {value!r}: one of {', '.join(m.value for m in Method)}") from None


def smoother_of(value: "Smoother | str") -> Smoother:
    """A smoother from itself or its word: "kalman", "poly4", "spline", "butter:<Hz>"."""
    if isinstance(value, (Kalman, Poly4, Butterworth, Spline)):
        return value
    if value == "kalman":
        return Kalman()
    if value == "poly4":
        return Poly4()
    if value == "spline":
        return Spline()
    if isinstance(value, str) and value.startswith("butter:"):
        try:
            return Butterworth(float(value.split(":", 1)[1]))
        except ValueError:
            pass
    raise ValueError(f"unknown smoother {value!r}: kalman, poly4, spline or butter:<cut-off Hz>")
