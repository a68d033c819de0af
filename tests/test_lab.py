"""Lab recordings: C3D, TRC and MOT readers, [lab] mapping, round trips."""
import math

import json

import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.cli.main import main
from seatforce.readers.config import load_config

from seatforce.readers.lab import chair_forces, read_c3d, read_storage, read_trc
from seatforce.writers.lab import write_c3d, write_storage, write_trc

from seatforce import load_trial
from seatforce.readers.trial import read_folder

from seatforce.sim.lab import LabFrame, c3d_held, footrest_vector, write_lab_trial
from seatforce.sim.simulate import SimOptions, simulate, write_trial

from conftest import read_truth


def _nrmse(f, truth):
    return np.array([np.sqrt(np.nanmean((f[q] - truth[q]) ** 2)) / np.ptp(truth[q]) for q in QUANTITIES
                     if np.ptp(truth[q]) > 0])


@pytest.fixture(scope="module")
def seated_pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("lab")
    sim = c3d_held(simulate(SimOptions(kind="thrust", duration=2.0, fps=100.0, markers=True, seed=3)))
    write_trial(sim, d / "csv")
    write_lab_trial(sim, d / "c3d", fmt="c3d")
    sim2 = simulate(SimOptions(kind="thrust", duration=2.0, markers=True, seed=4))
    write_trial(sim2, d / "csv2")
    write_lab_trial(sim2, d / "trc", fmt="trc")
    return d


@pytest.mark.parametrize("ref,lab", [("csv", "c3d"), ("csv2", "trc")])
def test_identify_from_lab_files_equals_csv(seated_pair, ref, lab):
    d = seated_pair
    assert not list((d / lab).glob("*.csv"))       # no CSV in the lab trial
    for t in (ref, lab):
        assert main(["identify", str(d / t), "-o", str(d / f"{t}.forces.csv"), "--no-bands"]) == 0
    fa, fb = read_truth(d / f"{ref}.forces.csv"), read_truth(d / f"{lab}.forces.csv")
    truth = read_truth(d / ref / "truth.csv")
    na, nb = _nrmse(fa, truth), _nrmse(fb, truth)
    assert np.all(np.abs(na - nb) <= 1e-6 * na)
    assert max(np.nanmax(np.abs(fa[q] - fb[q])) for q in QUANTITIES) < 1e-3


def test_lab_markers_map_to_the_chair_frame(seated_pair):
    d = seated_pair
    a, b = read_folder(d / "csv"), read_folder(d / "c3d")
    for c in ("knee_x", "knee_y", "hip_x", "shoulder_y"):
        np.testing.assert_allclose(b.markers.columns[c], a.markers.columns[c], atol=1e-9)
    np.testing.assert_allclose(b.footrest.columns["F_aN"], a.footrest.columns["F_aN"], atol=1e-6)
    assert b.markers.path.endswith("trial.c3d")


def test_c3d_units_rates_and_missing(tmp_path):
    t = np.arange(5) / 50.0
    p = np.arange(15, dtype=float).reshape(5, 3) / 10
    p[2] = np.nan
    write_c3d(tmp_path / "a.c3d", t, {"M1": p}, analog_rate=200.0, analog={"F": np.arange(20.0)}, unit="mm")
    rec = read_c3d(tmp_path / "a.c3d")
    np.testing.assert_allclose(rec.t_markers, t)
    np.testing.assert_allclose(rec.marker("M1")[[0, 1, 3, 4]], p[[0, 1, 3, 4]], rtol=1e-6)
    assert np.isnan(rec.marker("M1")[2]).all()
    assert rec.analog.t.size == 20 and rec.analog.t[1] == pytest.approx(1 / 200.0)
    assert rec.analog.units["F"] == "N"
    write_c3d(tmp_path / "b.c3d", t, {"M1": p}, unit="m")
    np.testing.assert_allclose(read_c3d(tmp_path / "b.c3d").marker("M1")[0], p[0], rtol=1e-6)


def test_trc_and_mot_round_trip_and_opensim_reads_them(tmp_path):
    t = np.arange(6) / 60.0
    p = np.random.default_rng(0).normal(size=(6, 3))
    p[3, :] = np.nan
    write_trc(tmp_path / "m.trc", t, {"A": p, "B": 2 * p})
    rec = read_trc(tmp_path / "m.trc")
    np.testing.assert_allclose(rec.marker("B"), 2 * p, rtol=1e-9)
    write_storage(tmp_path / "f.mot", {"time": t, "x": t ** 2})
    st = read_storage(tmp_path / "f.mot")
    assert st.labels == ("time", "x")
    np.testing.assert_allclose(st.data[:, 1], t ** 2)
    osim = pytest.importorskip("opensim")
    tab = osim.TimeSeriesTable(str(tmp_path / "f.mot"))
    assert tab.getNumRows() == 6 and list(tab.getColumnLabels()) == ["x"]
    trc = osim.TimeSeriesTableVec3(str(tmp_path / "m.trc"))
    assert list(trc.getColumnLabels()) == ["A", "B"]
    v = trc.getDependentColumn("B")[1]
    np.testing.assert_allclose([v[0] / 1e3, v[1] / 1e3, v[2] / 1e3], 2 * p[1], rtol=1e-9)


def test_footrest_force_vector_resolves_along_the_footrest(tmp_path):
    frame = LabFrame(forward="-x", up="+y")
    thf = math.radians(20.0)
    N, T = np.array([200.0, 150.0]), np.array([30.0, -10.0])
    v = footrest_vector(N, T, thf, frame)
    write_storage(tmp_path / "p.mot", {"time": np.array([0.0, 0.01]), "fx": v[:, 0], "fy": v[:, 1], "fz": v[:, 2]})
    from seatforce.readers.config import LabMap, ForceMap

    lab = LabMap("t", 0, -1.0, 1, 1.0, (0.0, 0.0, 0.0), {}, {"footrest": ForceMap(force=("fx", "fy", "fz"))})
    tab = chair_forces(None, read_storage(tmp_path / "p.mot").signals(), lab, thf)
    np.testing.assert_allclose(tab.columns["F_aN"], N)
    np.testing.assert_allclose(tab.columns["F_aT"], T)


def _break(d, old, new):
    p = d / "trial.toml"
    s = p.read_text()
    assert old in s
    p.write_text(s.replace(old, new))


@pytest.mark.parametrize("old,new,msg", [
    ('knee = "RKNE"', 'knee = "LKNE"', "marker 'LKNE': not in the file"),
    ('F_aN = "footrest_FN"', 'F_aN = "Fz9"', "channel 'Fz9': not in the file"),
    ('forward = "+y"', 'forward = "+q"', "[lab] forward: must be a lab axis"),
    ('up = "+z"', 'up = "-y"', "[lab] up: must be another lab axis"),
    ('markers = {', 'markerz = {', "[lab] markerz: unknown key"),
    ('trc = "markers.trc"', 'trc = "nope.trc"', "[data] trc: no such file"),
    ("[lab]", "[lab_]", "missing section [lab]"),
])
def test_lab_errors_are_one_line_exit_2(seated_pair, tmp_path, capsys, old, new, msg):
    import shutil
    d = tmp_path / "t"
    shutil.copytree(seated_pair / "trc", d)
    _break(d, old, new)
    assert main(["identify", str(d), "-o", str(tmp_path / "f.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err
    assert not (tmp_path / "f.csv").exists()


def test_malformed_lab_files(tmp_path):
    from seatforce.errors import TrialError

    (tmp_path / "x.c3d").write_bytes(b"not a c3d")
    with pytest.raises(TrialError, match="not a readable C3D"):
        read_c3d(tmp_path / "x.c3d")
    t = np.arange(200) / 100.0
    write_c3d(tmp_path / "full.c3d", t, {"M": np.ones((200, 3))}, analog_rate=1000.0, analog={"F": np.zeros(2000)})
    data = (tmp_path / "full.c3d").read_bytes()
    assert read_c3d(tmp_path / "full.c3d").t_markers.size == 200
    (tmp_path / "cut.c3d").write_bytes(data[:len(data) // 2])     # ezc3d alone would read fewer frames
    with pytest.raises(TrialError, match="header announces 200 frames, the file holds"):
        read_c3d(tmp_path / "cut.c3d")
    (tmp_path / "x.mot").write_text("a\nendheader\ntime\tq\n0\t1\n0\t2\n")
    with pytest.raises(TrialError, match="line 5: time not strictly increasing"):
        read_storage(tmp_path / "x.mot")
    (tmp_path / "y.mot").write_text("a\nendheader\ntime\tq\n0\tabc\n")
    with pytest.raises(TrialError, match="line 4, column q: not a number"):
        read_storage(tmp_path / "y.mot")
    (tmp_path / "z.trc").write_text("PathFileType\t4\nDataRate\tUnits\n60\tinch\nFrame#\tTime\tA\n\n1\t0\t1\t2\t3\n")
    with pytest.raises(TrialError, match="unknown length unit 'inch'"):
        read_trc(tmp_path / "z.trc")


def test_config_lab_needs_roles(seated_pair, tmp_path):
    import shutil
    from seatforce.errors import TrialError

    d = tmp_path / "t"
    shutil.copytree(seated_pair / "c3d", d)
    _break(d, ', shoulder = "RSHO"', "")
    with pytest.raises(TrialError, match="missing key shoulder in \\[lab\\] markers"):
        load_config(d / "trial.toml")


def test_export_opensim_needs_no_opensim_and_rejects_bad_input(tmp_path, capsys):
    import xml.etree.ElementTree as ET
    from conftest import ROOT
    ex = ROOT / "examples" / "thrust"
    assert main(["identify", str(ex), "-o", str(tmp_path / "f.csv"), "--no-bands"]) == 0
    assert main(["export-opensim", str(ex), "-o", str(tmp_path / "s"), "--forces", str(tmp_path / "f.csv")]) == 0
    names = sorted(p.suffix for p in (tmp_path / "s").iterdir())
    assert names == [".mot", ".mot", ".osim", ".xml", ".xml"]
    for p in (tmp_path / "s").glob("*.xml"):
        ET.parse(p)
    # a forces.csv with an empty load: one line, exit 2, nothing written
    lines = (tmp_path / "f.csv").read_text().splitlines()
    head = lines[0].split(",")
    row = lines[5].split(",")
    row[head.index("F_BN")] = ""
    lines[5] = ",".join(row)
    (tmp_path / "g.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["export-opensim", str(ex), "-o", str(tmp_path / "t"), "--forces", str(tmp_path / "g.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "row 6, column F_BN: empty" in err[0]
    assert not (tmp_path / "t").exists()
    # another session's setup in the folder
    (tmp_path / "s" / "other.xml").write_text("<OpenSimDocument><InverseDynamicsTool/></OpenSimDocument>")
    assert main(["export-opensim", str(ex), "-o", str(tmp_path / "s"), "--forces", str(tmp_path / "f.csv")]) == 2
    assert "already holds another InverseDynamicsTool setup (other.xml)" in capsys.readouterr().err


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

_MOT = "plate\nversion=1\nnRows=3\nnColumns=2\ninDegrees=no\nendheader\ntime\tF\n0\t1.5\n0.01\t2.5\n0.02\t3.5\n"
_TRC = ("PathFileType\t4\t(X/Y/Z)\tm.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n60\t60\t2\t1\tmm\n"
        "Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n1\t0\t1\t2\t3\n2\t0.1\t4\t5\t6\n")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["mot", "trc"]), pos=st.integers(0, 10_000),
       cut=st.integers(0, 6), insert=st.text(alphabet="\t\n=x-.e0123456789 nan", max_size=6))
def test_any_mangled_trc_or_mot_gives_a_clean_error(tmp_path, which, pos, cut, insert):
    from seatforce.errors import TrialError

    text = _MOT if which == "mot" else _TRC
    i = pos % (len(text) + 1)
    p = tmp_path / f"f.{which}"
    p.write_text(text[:i] + insert + text[i + cut:])
    try:
        (read_storage if which == "mot" else read_trc)(p)
    except TrialError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)


def test_csv_markers_with_a_mot_plate(seated_pair, tmp_path):
    import shutil
    d = tmp_path / "t"
    shutil.copytree(seated_pair / "csv2", d)
    (d / "footrest.csv").unlink()
    shutil.copy(seated_pair / "trc" / "plate.mot", d / "plate.mot")
    with open(d / "trial.toml", "a") as fh:
        fh.write('\n[data]\nmot = "plate.mot"\n\n[lab]\nforward = "+y"\nup = "+z"\n'
                 'footrest = { F_aN = "footrest_FN" }\n')
    a, b = read_folder(seated_pair / "csv2"), read_folder(d)
    assert b.markers.path.endswith("markers.csv") and b.footrest.path.endswith("plate.mot")
    np.testing.assert_allclose(b.footrest.columns["F_aN"], a.footrest.columns["F_aN"], atol=1e-8)


def test_simulate_lab_and_the_bundled_lab_example(tmp_path):
    from conftest import ROOT
    assert main(["simulate-lab", str(tmp_path / "t"), "--format", "trc", "--truth", str(tmp_path / "truth.csv")]) == 0
    assert sorted(p.name for p in (tmp_path / "t").iterdir()) == ["markers.trc", "plate.mot", "trial.toml"]
    assert main(["identify", str(tmp_path / "t"), "-o", str(tmp_path / "f.csv"), "--no-bands"]) == 0
    f, truth = read_truth(tmp_path / "f.csv"), read_truth(tmp_path / "truth.csv")
    assert np.sqrt(np.mean((f["tau_k"] - truth["tau_k"]) ** 2)) < 0.1 * np.ptp(truth["tau_k"])
    ex = ROOT / "examples" / "lab_thrust"
    assert not list(ex.glob("*.csv"))
    assert main(["identify", str(ex), "-o", str(tmp_path / "g.csv"), "--no-bands"]) == 0


def test_footrest_from_a_c3d_force_platform(tmp_path):
    """[lab] footrest = { plate = 1 }: a type-2 plate on the inclined footrest,
    written as real systems store it (the force on the foot and its moment
    about the transducer, in the plate's axes, z into the plate), reads back
    as the force on the body along the footrest."""
    from seatforce.sim.lab import plate_corners, type2_channels

    frame = LabFrame()
    thf = math.radians(20.0)
    sim = c3d_held(simulate(SimOptions(kind="push", duration=1.0, fps=100.0, markers=True, seed=5)))
    write_lab_trial(sim, tmp_path / "t", fmt="c3d", frame=frame)
    rec = read_c3d(tmp_path / "t" / "trial.c3d")
    k = rec.analog.t.size
    N = 200.0 + 30.0 * np.sin(np.arange(k) / 50.0)
    T = 40.0 * np.cos(np.arange(k) / 70.0)
    on_foot = footrest_vector(N, T, thf, frame)                       # lab axes
    normal = footrest_vector(np.array([1.0]), np.array([0.0]), thf, frame)[0]
    lateral = np.array([1.0, 0.0, 0.0])                               # LabFrame(): x is lateral
    centre = np.array([250.0, 1500.0, 100.0])
    corners = plate_corners(centre, lateral, -normal, (150.0, 200.0))
    cop = centre + 30.0 * np.cross(normal, lateral)                   # on the surface, off its centre
    analog = type2_channels(on_foot, np.tile(cop, (k, 1)), corners)
    write_c3d(tmp_path / "t" / "trial.c3d", rec.t_markers, rec.markers, analog_rate=1000.0, analog=analog,
              analog_units={"Mx1": "Nmm", "My1": "Nmm", "Mz1": "Nmm"},
              platforms=[{"channels": list(analog), "corners": corners, "origin": [0, 0, -40]}])
    pl = read_c3d(tmp_path / "t" / "trial.c3d").platform(1)
    np.testing.assert_allclose(pl.cop, np.tile(cop, (k, 1)) * 1e-3, atol=1e-6)
    np.testing.assert_allclose(pl.normal, normal, atol=1e-6)          # corners stored as 32-bit floats
    p = tmp_path / "t" / "trial.toml"
    p.write_text(p.read_text().replace('footrest = { F_aN = "Fz1" }', "footrest = { plate = 1 }"))
    tab = read_folder(tmp_path / "t").footrest
    np.testing.assert_allclose(tab.columns["F_aN"], N, rtol=1e-5)
    np.testing.assert_allclose(tab.columns["F_aT"], T, atol=1e-3)
    p.write_text(p.read_text().replace("plate = 1", "plate = 2"))
    from seatforce.errors import TrialError

    with pytest.raises(TrialError, match="force platform 2: not in the file"):
        load_trial(tmp_path / "t")


def test_rows_outside_the_analysed_span_are_empty_never_extrapolated(tmp_path, capsys):
    """Markers out of the volume at the start and end (as walking2's): the rows there are written
    empty, the span between is identified, and stderr and the report say so."""
    from seatforce.sim.lab import c3d_held, write_lab_trial
    sim = c3d_held(simulate(SimOptions(kind="thrust", fps=100.0, seed=5, markers=True)))
    for v in sim.markers.values():
        v[:25] = np.nan
        v[-30:] = np.nan
    write_lab_trial(sim, tmp_path / "t", fmt="c3d")
    out, rep = tmp_path / "f.csv", tmp_path / "r.json"
    assert main(["identify", str(tmp_path / "t"), "-o", str(out), "--report", str(rep)]) == 0
    f = np.genfromtxt(out, delimiter=",", names=True)
    n = sim.t_frames[sim.t_frames >= 0].size
    assert f.size == n
    empty = ~np.isfinite(f["F_BN"])
    assert empty[:25].all() and empty[-30:].all() and not empty[25:-30].any()
    assert not np.isfinite(f["theta1"][:25]).any()          # the kinematics are not invented either
    r = json.loads(rep.read_text())
    assert r["frames"] == n and any("outside the analysed span" in w for w in r["warnings"])
    assert "55 of" in capsys.readouterr().err
