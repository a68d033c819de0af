"""``seatforce batch`` and ``seatforce sensitivity`` on Dask.

The default is an in-process ``LocalCluster`` sized to the machine (one
worker process per core, one thread each); ``--scheduler tcp://host:port``
sends the same tasks to an existing cluster (``dask scheduler`` and
``dask worker``).  Each trial is one task; a broken trial fails alone.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from ..writers.csv import write_table

from ..errors import TrialError

from ..cluster import dask_client
from .tasks import FRICTION_COLUMNS, PEAKS, identify_task, sensitivity_task

SUMMARY_COLUMNS = ("trial", "status", "error", "frames", "lost_samples", "runtime_s", "solver_status",
                   "mu_B", "mu_C", "mu_source", *[f"peak_{q}" for q in PEAKS], "thrusts")


def find_trials(root) -> list[Path]:
    """Every directory under root that holds a trial.toml (sorted)."""
    root = Path(root)
    if not root.is_dir():
        raise TrialError(root, "no such directory")
    return sorted(p.parent for p in root.rglob("trial.toml"))


OUTPUT_FILES = ("forces.csv", "report.json", "forces.png")
"""What batch writes for each trial into OUT/<trial>/ (:func:`trial_name`)."""


def trial_name(root: Path, trial: Path) -> str:
    """The name of a trial's folder in OUT: its path under root, parts joined by "__"."""
    rel = trial.relative_to(root)
    return "__".join(rel.parts) if rel.parts else trial.name


def _write_summary(path, rows):
    """summary.csv, staged under a unique unnamed temporary until complete."""
    import csv
    from ..writers.atomic import OutputSet

    with OutputSet() as out, open(out.path(path), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(v, float) and not np.isfinite(v) else
                            (f"{v:.6g}" if isinstance(v, float) else v)) for k, v in r.items()})


def _previous(summary: Path) -> dict:
    if not summary.is_file():
        return {}
    import csv
    with open(summary, newline="") as fh:
        return {r["trial"]: r for r in csv.DictReader(fh)}


def run_batch(root, out, *, scheduler=None, method="qp", smoother="kalman", redo=False, progress=True,
              workers=None, plot=True):
    """Identify every trial under root; returns the summary rows (one per trial)."""
    from dask.distributed import as_completed
    root, out = Path(root), Path(out)
    trials = find_trials(root)
    if not trials:
        raise TrialError(root, "no trial directory (with a trial.toml) under it")
    # OUT is made by the first output written (no empty OUT when the cluster cannot be reached)
    prev = _previous(out / "summary.csv")
    rows, todo = {}, []
    for t in trials:
        name = trial_name(root, t)
        p = prev.get(name)
        if not redo and p is not None and p.get("status") == "ok" and (out / name / "forces.csv").is_file():
            p = dict(p); p["trial"] = name
            rows[name] = p
        else:
            todo.append((name, t))
    if todo:
        with dask_client(scheduler, workers=workers) as client:
            futs = {client.submit(identify_task, str(t), str(out / name), method, smoother, plot,
                                  key=f"identify-{name}-{method}-{smoother}", pure=False): name
                    for name, t in todo}
            bar = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=len(futs), desc="trials", unit="trial")
            for fut in as_completed(futs):
                name = futs[fut]
                try:
                    r = fut.result()
                except Exception as exc:   # the worker died: this trial fails alone
                    r = {"status": "failed", "error": f"worker failed: {exc}"}
                r["trial"] = name
                rows[name] = r
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
    ordered = [rows[trial_name(root, t)] for t in trials]
    _write_summary(out / "summary.csv", ordered)
    return ordered, len(trials) - len(todo)


def parse_vary(spec: str):
    """'mu_C=0.2:0.4:5' -> ('mu_C', array of 5 values from 0.2 to 0.4); the
    numbers written plainly (no '1_0'), COUNT a whole number 1 to 10000."""
    import math
    import re
    from ..readers.csv import parse_number

    form = f"--vary {spec}", "expected KEY=START:STOP:COUNT, e.g. mu_C=0.2:0.4:5"
    key, sep, rng = str(spec).partition("=")
    parts = rng.split(":")
    if not sep or not key.strip() or len(parts) != 3:
        raise TrialError(*form)
    try:
        lo, hi = parse_number(parts[0]), parse_number(parts[1])
    except ValueError:
        raise TrialError(*form) from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise TrialError(f"--vary {spec}", "START and STOP must be finite numbers")
    if not re.fullmatch(r"\s*[+-]?[0-9]{1,6}\s*", parts[2]):
        raise TrialError(f"--vary {spec}", f"COUNT must be a whole number, got {parts[2].strip()!r}")
    n = int(parts[2])
    if not 1 <= n <= 10_000:
        raise TrialError(f"--vary {spec}", f"COUNT must be 1 to 10000, got {n}")
    return key.strip(), np.linspace(lo, hi, n)


def _optional_noise_key(raw: dict, key: str, create: bool):
    """[noise] keys may be varied although trial.toml leaves them out (their default applies
    there): 'F_aT_sd_N' or 'noise.F_aT_sd_N'.  The table to write it in, or None."""
    from ..readers.config import _SECTIONS

    name = key.split(".", 1)[1] if key.startswith("noise.") else key
    if "." in name or name not in _SECTIONS["noise"]:
        return None
    noise = raw.get("noise", {})
    if not isinstance(noise, dict):
        return None
    if create:
        noise = raw.setdefault("noise", {})
    return noise, name


def _locate(raw: dict, key: str, *, create: bool = False):
    """The (table, name) of a trial.toml parameter: 'chair.mu_C', 'segments.thigh.mass_kg', or a
    bare name found in exactly one place; a [noise] key absent from trial.toml is added to its
    table (``create``) so that its sensitivity can be studied."""
    absent = _optional_noise_key(raw, key, create)
    if absent is not None and absent[1] not in absent[0]:
        return absent
    parts = key.split(".")
    if len(parts) > 1:
        t = raw
        for p in parts[:-1]:
            if not isinstance(t.get(p), dict):
                raise TrialError(f"--vary {key}", f"trial.toml has no table {'.'.join(parts[:-1])}")
            t = t[p]
        if parts[-1] not in t:
            raise TrialError(f"--vary {key}", "no such key in trial.toml")
        return t, parts[-1]
    found = []

    def walk(t, path):
        for k, v in t.items():
            if isinstance(v, dict):
                walk(v, path + [k])
            elif k == key:
                found.append((t, k, ".".join(path + [k])))
    walk(raw, [])
    if not found:
        raise TrialError(f"--vary {key}", "no such key in trial.toml")
    if len(found) > 1:
        raise TrialError(f"--vary {key}", "ambiguous: " + ", ".join(f[2] for f in found))
    return found[0][0], found[0][1]


def run_sensitivity(trial_dir, varies, out, *, scheduler=None, method="qp", smoother="kalman", progress=True,
                    workers=None):
    """Identify the trial over the grid of the varied parameters."""
    import copy
    from dask.distributed import as_completed
    from ..readers.config import read_toml

    trial_dir = Path(trial_dir)
    raw = read_toml(trial_dir / "trial.toml")
    keys = [k for k, _ in varies]
    for k in keys:
        _locate(raw, k)
    grid = list(itertools.product(*[v for _, v in varies]))
    jobs = []
    for combo in grid:
        r = copy.deepcopy(raw)
        for k, v in zip(keys, combo):
            t, name = _locate(r, k, create=True)
            t[name] = float(f"{v:.12g}")
        jobs.append(({k: float(f"{v:.12g}") for k, v in zip(keys, combo)}, r))
    with dask_client(scheduler, workers=workers) as client:
        futs = [client.submit(sensitivity_task, str(trial_dir), r, lab, method, smoother, pure=False)
                for lab, r in jobs]
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(futs), desc="settings", unit="run")
        for _ in as_completed(futs):
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        rows = []
        for f, (lab, _) in zip(futs, jobs):
            try:
                rows.append(f.result())
            except Exception as exc:   # the worker died: this setting fails alone
                rows.append({**lab, "status": "failed", "error": f"worker failed: {' '.join(str(exc).split())}"})
    return keys, rows


def write_sensitivity(path, keys, rows):
    """sensitivity.csv at ``path``: the varied values, peak and band width of each quantity."""
    from ..quantities import QUANTITIES

    cols = {}
    for k in keys:
        cols[k] = np.array([r[k] for r in rows])
    for q in QUANTITIES:
        cols[f"peak_{q}"] = np.array([r.get(f"peak_{q}", np.nan) for r in rows])
        cols[f"band_{q}"] = np.array([r.get(f"band_{q}", np.nan) for r in rows])
    for c in FRICTION_COLUMNS:
        cols[c] = np.array([r.get(c, np.nan) for r in rows])
    write_table(path, cols)
