"""Units as lab files write them (C3D ``POINT:UNITS``, ``ANALOG:UNITS``, a
TRC header's ``Units``): the factor to SI, or None for a unit of another kind.

Spellings are compared without case, blanks, ``.``, ``*``, ``·``, ``-`` or
``_`` ("N.mm", "N mm", "Nmm" and "ntmm", AMASS' spelling, are one unit).
"""
from __future__ import annotations

LENGTH_UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "millimeters": 1e-3, "meters": 1.0}
"""Length units as files spell them -> metres (TRC, POINT:UNITS)."""

_LENGTH = {"mm": 1e-3, "millimeter": 1e-3, "millimeters": 1e-3, "millimetre": 1e-3, "millimetres": 1e-3,
           "cm": 1e-2, "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0}
_FORCE = {"n": 1.0, "nt": 1.0, "newton": 1.0, "newtons": 1.0, "kn": 1e3, "lbf": 4.4482216152605}
_VOLTAGE = {"v", "mv", "uv", "volt", "volts"}


def _norm(unit: str) -> str:
    return "".join(ch for ch in str(unit).lower() if ch not in " .*·-_\t")


def length_factor(unit: str) -> float | None:
    """Metres per ``unit`` (mm, cm, m, ...), or None if it is not a length."""
    return _LENGTH.get(_norm(unit))


def force_factor(unit: str) -> float | None:
    """Newtons per ``unit`` (N, kN, lbf, AMASS' "nt"), or None if not a force."""
    return _FORCE.get(_norm(unit))


def moment_factor(unit: str) -> float | None:
    """Newton metres per ``unit`` (a force unit followed by a length unit:
    "Nmm", "N.m", "kNm", "ntmm"), or None if it is not a moment."""
    u = _norm(unit)
    for f, fk in sorted(_FORCE.items(), key=lambda kv: -len(kv[0])):
        if u.startswith(f) and u[len(f):] in _LENGTH:
            return fk * _LENGTH[u[len(f):]]
    return None


def is_voltage(unit: str) -> bool:
    """Whether ``unit`` is an electrical potential (V, mV): a raw signal, not a force."""
    return _norm(unit) in _VOLTAGE
