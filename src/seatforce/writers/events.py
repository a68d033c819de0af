"""events.csv (FORMATS.md, third round; docs/events.md): one row per extensor thrust."""
from __future__ import annotations

from ..events import events_table
from .csv import write_table


def write_events(path, events) -> None:
    """The thrusts' onset, peak and end times and peak loads with their bands, staged atomically."""
    write_table(path, events_table(events))
