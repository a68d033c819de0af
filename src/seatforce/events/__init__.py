"""Extensor-thrust events from the estimated forces and their bands.

``rule``: the rule, the online :class:`ThrustDetector` and the whole-trial
:func:`detect_thrusts` (one detector, two drivers); ``table``: events.csv's
columns; ``plot``: forces with bands and the events shaded (matplotlib is
imported only there).  The rule and its thresholds: ``docs/events.md``.
"""
from .plot import plot_thrusts
from .rule import (CUES, ThrustDetector, ThrustEvent, ThrustOnset, ThrustOptions, ThrustUpdate,
                   detect_thrusts, weight_of)
from .table import COLUMNS, events_table

__all__ = ["CUES", "COLUMNS", "ThrustDetector", "ThrustEvent", "ThrustOnset", "ThrustOptions",
           "ThrustUpdate", "detect_thrusts", "events_table", "plot_thrusts", "weight_of"]
