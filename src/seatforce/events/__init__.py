"""Extensor-thrust events from the estimated forces and their bands.

``rule``: the rule, the online :class:`ThrustDetector` and the whole-trial
:func:`detect_thrusts` (one detector, two drivers); ``table``: events.csv's
columns; ``plot``: forces with bands and the events shaded (matplotlib is
imported only there).  The rule and its thresholds: ``docs/events.md``.

Examples
--------
>>> import seatforce
>>> from seatforce.events import detect_thrusts, events_table, weight_of
>>> trial = seatforce.load_trial("examples/thrust")                  # doctest: +SKIP
>>> ident = seatforce.identify(trial)                                # doctest: +SKIP
>>> events = detect_thrusts(ident.time, ident.x, ident.lo, ident.hi,
...                         weight_N=weight_of(trial.config.body))   # doctest: +SKIP
>>> events_table(events)["onset_s"]                                  # doctest: +SKIP
"""
from .plot import plot_thrusts
from .rule import (CUES, ThrustDetector, ThrustEvent, ThrustOnset, ThrustOptions, ThrustUpdate, detect_thrusts,
                   weight_of)
from .table import COLUMNS, events_table

__all__ = ["COLUMNS", "CUES", "ThrustDetector", "ThrustEvent", "ThrustOnset", "ThrustOptions", "ThrustUpdate",
           "detect_thrusts", "events_table", "plot_thrusts", "weight_of"]
