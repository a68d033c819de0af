"""Lab files and OpenSim: round-trip differences, OpenSim's inverse dynamics
against seatforce's torques, seat-off and ground reaction on simulated lab
sit-to-stands.  ``python benchmarks/lab.py`` (needs the [lab] and [opensim] extras)."""
from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SEATFORCE_SHARED", ROOT.parent / "shared"))


def _csv(p):
    r = np.genfromtxt(p, delimiter=",", names=True)
    return {k: r[k] for k in r.dtype.names}


def _quiet(argv):
    from seatforce.cli.main import main
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    if rc:
        raise SystemExit(err.getvalue())
    return err.getvalue()


def round_trips(d: Path) -> None:
    from seatforce import QUANTITIES
    from seatforce.sim.lab import c3d_held, write_lab_trial
    from seatforce.sim.simulate import SimOptions, simulate, write_trial
    print("== seated trials as lab files: identify against the same trial's CSVs ==")
    raw = simulate(SimOptions(kind="thrust", fps=100.0, markers=True, seed=3))
    cases = [("C3D (rounded to its floats first)", c3d_held(raw), "c3d"),
             ("C3D (the simulator's doubles)", raw, "c3d"),
             ("TRC+MOT (60 Hz)", simulate(SimOptions(kind="thrust", markers=True, seed=4)), "trc")]
    for k, (name, sim, fmt) in enumerate(cases):
        a, b = d / f"csv{k}", d / f"lab{k}"
        if fmt == "c3d" and sim is raw:
            held = c3d_held(raw)       # the force record cut to the C3D layout, markers left as doubles
            from dataclasses import replace
            sim = replace(raw, t_force=held.t_force, force=held.force)
        write_trial(sim, a)
        write_lab_trial(sim, b, fmt=fmt)
        for t in (a, b):
            _quiet(["identify", str(t), "-o", str(t) + ".csv", "--no-bands"])
        fa, fb, tr = _csv(str(a) + ".csv"), _csv(str(b) + ".csv"), _csv(a / "truth.csv")
        na = np.array([np.sqrt(np.mean((fa[q] - tr[q]) ** 2)) / np.ptp(tr[q]) for q in QUANTITIES if np.ptp(tr[q])])
        nb = np.array([np.sqrt(np.mean((fb[q] - tr[q]) ** 2)) / np.ptp(tr[q]) for q in QUANTITIES if np.ptp(tr[q])])
        diff = max(np.nanmax(np.abs(fa[q] - fb[q])) for q in QUANTITIES)
        print(f"{name:36s} max |force difference| {diff:.2e} N(m); nRMSE relative difference "
              f"{np.max(np.abs(na - nb) / na):.1e}")


def opensim_check(d: Path) -> None:
    import opensim as osim
    osim.Logger.removeFileSink()
    osim.Logger.setLevelString("warn")
    print("\n== OpenSim 4.6 InverseDynamicsTool on the exported sessions ==")

    def run(session):
        setup = next(p for p in session.glob("*.xml") if "<InverseDynamicsTool" in p.read_text())
        cwd = os.getcwd()
        os.chdir(d)
        try:
            osim.InverseDynamicsTool(str(setup)).run()
        finally:
            os.chdir(cwd)
        tab = osim.TimeSeriesTable(str(next(session.glob("*.sto"))))
        return {lab: np.array(tab.getDependentColumn(lab).to_numpy()) for lab in tab.getColumnLabels()}
    ex = ROOT / "examples" / "thrust"
    _quiet(["identify", str(ex), "-o", str(d / "ex.csv"), "--no-bands"])
    _quiet(["export-opensim", str(ex), "-o", str(d / "ex_session"), "--forces", str(d / "ex.csv")])
    f, o = _csv(d / "ex.csv"), run(d / "ex_session")
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    print(f"examples/thrust: knee RMS {rms(o['knee_angle_moment'] - f['tau_k']):.4f} N m, hip RMS "
          f"{rms(o['hip_angle_moment'] - f['tau_h']):.4f} N m, ankle moment RMS {rms(o['ankle_angle_moment']):.4f} "
          f"N m (tau_k RMS {rms(f['tau_k']):.1f}, tau_h RMS {rms(f['tau_h']):.1f} N m)")
    st = SHARED / "samples" / "sample_sts"
    _quiet(["sts", "torques", str(st), "-o", str(d / "sts.csv")])
    _quiet(["sts", "export-opensim", str(st), "-o", str(d / "sts_session")])
    f, o = _csv(d / "sts.csv"), run(d / "sts_session")
    ph = f["standing"] == 1
    print("sample_sts (standing phase): " + ", ".join(
        f"{q} RMS {rms(o[c] - f[q][ph]):.1e} N m" for q, c in
        (("T1", "ankle_angle_moment"), ("T2", "knee_angle_moment"), ("T3", "hip_angle_moment"))))


def sit_to_stand(d: Path) -> None:
    from seatforce.sim.lab import StsLabOptions, write_sts_lab_trial
    print("\n== sit-to-stand from a C3D with [subject] only (simulated lab trials) ==")
    opts = StsLabOptions(fps=50.0, seat_off_s=0.6, rise_s=1.5, stand_s=0.5, marker_sd_m=0.001)
    for seat in (True, False):
        t = d / f"sts_{seat}"
        write_sts_lab_trial(t, opts, seat_plate=seat, truth_file=d / f"truth_{seat}.csv")
        err = _quiet(["sts", "torques", str(t), "-o", str(t) + ".csv"])
        f, tr = _csv(str(t) + ".csv"), _csv(d / f"truth_{seat}.csv")
        ph = f["standing"] == 1
        e = [np.sqrt(np.mean((f[f"T{k}"][ph] - tr[f"T{k}"][ph]) ** 2)) / np.ptp(tr[f"T{k}"][ph]) for k in (1, 2, 3)]
        print(f"seat plate {'yes' if seat else 'no '} (true seat-off {opts.seat_off_s} s):")
        for line in err.splitlines():
            if "seat-off" in line or "feet plate" in line:
                print("   ", line.replace("seatforce: ", ""))
        print(f"    torques vs truth over the phase: nRMSE T1 {e[0]:.3f} T2 {e[1]:.3f} T3 {e[2]:.3f}")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "src"))
    with tempfile.TemporaryDirectory() as tmp:
        round_trips(Path(tmp))
        opensim_check(Path(tmp))
        sit_to_stand(Path(tmp))
