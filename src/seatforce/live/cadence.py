"""Protecting a live session's cadence on a shared 2-core PC: what the OS allows.

Each process of a session asks for its own scheduling (:func:`protect`):

- the estimator (this process's main thread and the bus thread it starts
  afterwards): real-time round-robin ``SCHED_RR`` at priority 20 where
  permitted (root or CAP_SYS_NICE; the kernel's real-time throttling still
  leaves other work 5 % of every second), else ``nice -10`` where permitted,
  else unchanged; pinned to the last CPU it may use;
- the camera process (decoding, tracking, the page's JPEG, recording):
  ``SCHED_RR`` 10, else ``nice -5``; pinned to the other CPUs, so that
  decoding never takes the estimator's core;
- the page server: ``nice 10`` (``SCHED_OTHER``), on any CPU: it may lag,
  the estimator and the camera must not.

A CPU-bound process of another user then runs on what the session leaves;
it no longer delays a window by its time slices.  With one CPU nothing is
pinned.  :func:`protect` says what it did in one line; :func:`restore` puts
the calling thread back (a session run inside a longer-lived process, e.g.
the tests, must not leave it real-time).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

ROLES = {"estimator": (20, -10), "camera": (10, -5), "page": (None, 10)}
"""role -> (SCHED_RR priority or None, nice fallback)."""


@dataclass(frozen=True)
class Saved:
    """A thread's scheduling before :func:`protect`: policy, its parameter, nice, CPUs."""

    policy: int | None
    priority: int
    nice: int
    cpus: frozenset | None


def _cpus_for(role: str) -> frozenset | None:
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    if len(allowed) < 2 or role == "page":
        return None
    return frozenset(allowed[-1:]) if role == "estimator" else frozenset(allowed[:-1])


def _save() -> Saved:
    pol = prio = None
    if hasattr(os, "sched_getscheduler"):
        try:
            pol, prio = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
        except OSError:
            pass
    try:
        cpus = frozenset(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = None
    return Saved(pol, prio or 0, os.getpriority(os.PRIO_PROCESS, 0) if hasattr(os, "getpriority") else 0, cpus)


def name(role: str) -> None:
    """Name the calling thread ``sf-<role>`` where the OS lets it (``ps``, ``top``, the benchmark's
    CPU shares: the spawned processes are otherwise all "python")."""
    import threading
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/comm", "w") as fh:
            fh.write(f"sf-{role}"[:15])
    except (OSError, AttributeError):
        pass


def protect(role: str) -> tuple[str, Saved]:
    """Ask the OS to protect the calling thread's process for ``role``
    ("estimator", "camera" or "page"); returns what was applied, e.g.
    ``"SCHED_RR 20, CPU 1"``, and the previous settings for :func:`restore`."""
    rr, nice = ROLES[role]
    saved = _save()
    said = []
    if rr is not None and hasattr(os, "SCHED_RR"):
        try:
            os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(rr))
            said.append(f"SCHED_RR {rr}")
        except (OSError, PermissionError):
            pass
    if not said and hasattr(os, "setpriority"):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
            said.append(f"nice {nice:+d}")
        except (OSError, PermissionError):
            pass
    cpus = _cpus_for(role)
    if cpus:
        try:
            os.sched_setaffinity(0, cpus)
            said.append("CPU " + ",".join(str(c) for c in sorted(cpus)))
        except OSError:
            pass
    return (", ".join(said) or "unchanged (the OS refused every priority)"), saved


def restore(saved: Saved) -> None:
    """Put the calling thread's scheduling back as :func:`protect` found it (what the OS allows)."""
    try:
        if saved.policy is not None:
            os.sched_setscheduler(0, saved.policy, os.sched_param(saved.priority))
    except OSError:
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, saved.nice)
    except (AttributeError, OSError):
        pass
    try:
        if saved.cpus:
            os.sched_setaffinity(0, saved.cpus)
    except (AttributeError, OSError):
        pass
