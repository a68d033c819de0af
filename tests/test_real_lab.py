"""Conformance suite on recordings written by real systems (tests/data/real-lab:
Vicon Nexus 1.8 and 2.12, Motion Analysis Cortex, Qualisys QTM, Motion
Workshop Shadow, OpenCap, OpenSim's own test files): each read with its
expected content, each variant of a malformed file read or refused in one
line, and the recordings mapped as sit-to-stand and seated trials through
the commands: sane, or refused in one line."""
import math
import re

import numpy as np
import pytest

from seatforce.cli.main import main
from seatforce.errors import TrialError
from seatforce.readers.config import _Reader, parse_lab
from seatforce.readers.lab import read_c3d, read_lab_trial, read_storage, read_trc
from seatforce.readers.sts import load_sts_trial

from helpers import c3d_bytes as cb
from helpers.real_lab import real_file


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    return lambda name: real_file(name, d)


# ---------------------------------------------------------------- each file's reading

C3D_FILES = {
    # name: (system, frames, rate, analog channels, analog rate, first frame, unit, markers, outputs, events)
    "opensim-core/walking2.c3d": ("Vicon Nexus 1.8.2.49787h", 1249, 250.0, 12, 2000.0, 1, "mm", 44, 0, 0),
    "opensim-core/jogging.c3d": ("Vicon Nexus 1.8.3.57152h", 406, 300.0, 43, 1500.0, 549, "mm", 209, 68, 8),
    "opensim-core/singleLegLanding.c3d": ("Motion Analysis Corp. Cortex 5.2.2", 306, 200.0, 22, 2000.0, 1, "mm",
                                          33, 0, 0),
    # the header's first frame is 153 (1-based; ezc3d shows it 0-based, 152); the events confirm 153
    "kineticstoolkit/walk.c3d": ("Vicon Nexus 2.12.1.133760h", 221, 100.0, 248, 2000.0, 153, "mm", 58, 38, 8),
    "kineticstoolkit/duplicate_labels.c3d": ("Qualisys Track Manager 2020.3.6020", 1050, 100.0, 0, None, 1,
                                             "mm", 22, 0, 0),           # 22 labels, 12 given twice or more
    "kineticstoolkit/many_analogs.c3d": ("Motion Workshop Shadow 4.1.1", 710, 100.0, 922, 100.0, 1, "mm", 32, 0, 0),
    "kineticstoolkit/kinematics_tennis_serve_nan.c3d": ("C3D (Intel)", 1092, 50.0, 0, None, 1, "m", 39, 0, 0),
}


@pytest.mark.parametrize("name", list(C3D_FILES))
def test_each_c3d_reads_as_expected(real, name):
    system, frames, rate, n_an, a_rate, first, unit, n_mk, n_out, n_ev = C3D_FILES[name]
    r = read_c3d(real(name))
    assert (r.system, r.t_markers.size, r.rate_hz, r.first_frame, r.unit) == (system, frames, rate, first, unit)
    assert (len(r.markers) + len(r.duplicates), len(r.outputs), len(r.events)) == (n_mk, n_out, n_ev)
    assert r.warnings == ()
    np.testing.assert_allclose(r.t_markers[1], 1 / rate)
    if n_an:
        assert len(r.analog.units) == n_an
        np.testing.assert_allclose(r.analog.t[:2], [0, 1 / a_rate])
        assert r.analog.t.size == frames * round(a_rate / rate)
    else:
        assert r.analog is None
    far = [np.nanmax(np.abs(p)) for p in r.markers.values() if np.isfinite(p).any()]
    assert np.median(far) < 10           # SI metres in a lab (jogging's custom outputs lt_shankMag, ... reach 200)


def test_labels_beyond_255_and_model_outputs(real):
    """jogging: POINT:LABELS2 (points 256-277, all Nexus model outputs, told
    apart by POINT:FORCES/MOMENTS/...); many_analogs: ANALOG:LABELS to
    LABELS4 (922 channels), without ANALOG:UNITS or SCALE."""
    jog = read_c3d(real("opensim-core/jogging.c3d"))
    assert jog.outputs["F_FP3"] == "FORCES" and jog.outputs["LHipAngles"] == "ANGLES"
    assert jog.outputs["LHipPower"] == "POWERS" and "RANK" in jog.markers and "PELO" in jog.markers
    with pytest.raises(TrialError, match=r"'LKneeMoment': is a model output \(POINT:MOMENTS\), not a marker"):
        jog.find("LKneeMoment")
    ma = read_c3d(real("kineticstoolkit/many_analogs.c3d"))
    sig = ma.analog
    assert list(sig.values)[0] == "Body_lax" and "LeftForearm_laz" in sig.values      # LABELS4
    assert sig.units["LeftForearm_laz"] == "" and len(sig.unscaled) == 922


def test_events_on_the_recording_clock(real):
    """EVENT:TIMES count from frame 1: the recording's clock starts at the
    first frame, (first - 1) / rate later.  Each foot strike is when its
    plate starts to carry the foot."""
    w = read_c3d(real("kineticstoolkit/walk.c3d"))
    assert w.events[0] == ("Right", "Foot Strike", pytest.approx(1.6605 - 152 / 100, abs=1e-6))     # sorted by time
    assert [e.label for e in w.events].count("Foot Off") == 4
    for plate, (ctx, k) in {4: ("Right", 0), 2: ("Left", 0), 1: ("Right", 1)}.items():
        strike = [e.time_s for e in w.events if e.label == "Foot Strike" and e.context == ctx][k]
        pl = w.platform(plate)
        assert abs(pl.t[np.flatnonzero(~pl.unloaded)[0]] - strike) < 0.01
    jog = read_c3d(real("opensim-core/jogging.c3d"))
    assert jog.events[0].time_s == pytest.approx(1.8366667 - 548 / 300, abs=1e-6)


PLATES = {   # at a stated sample: the force on the body (N, lab) and CoP (m, lab), from the independent computation
    ("opensim-core/walking2.c3d", 1, 5800): ([-26.4537, 23.4441, 417.248], [0.841014, 0.443184, 0.0]),
    ("opensim-core/jogging.c3d", 3, 1275): ([-40.751, 72.7372, 1411.0883], [0.226975, -0.426769, -0.00953]),
    ("opensim-core/singleLegLanding.c3d", 2, 2000): ([-12.6648, 23.9563, 741.272], [0.901515, 0.288008, 0.0]),
    ("kineticstoolkit/walk.c3d", 1, 3400): ([-25.113, 22.4561, 754.3191], [0.048606, 0.666815, 0.0]),
}


@pytest.mark.parametrize("key", list(PLATES))
def test_plates_at_stated_samples(real, key):
    from test_c3d_platforms import independent_plates

    name, n, i = key
    F, cop = PLATES[key]
    pl = read_c3d(real(name)).platform(n)
    np.testing.assert_allclose(pl.force[i], F, rtol=1e-6, atol=1e-3)
    np.testing.assert_allclose(pl.cop[i], cop, atol=1e-6)
    Fi, ci, _, _ = independent_plates(real(name))[n]
    np.testing.assert_allclose(pl.force[i], Fi[i], rtol=1e-6)
    np.testing.assert_allclose(pl.cop[i], ci[i], rtol=1e-6, atol=1e-12)


def test_plates_carry_the_body_weight_over_a_stride(real):
    """Over a whole stride whose contacts all land on plates the vertical
    momentum returns: the mean vertical force is the body's weight (walk
    82.6 kg: Left Foot Off to Left Foot Off; jogging 66.1 kg: Right Foot
    Strike to Right Foot Strike)."""
    for name, plates, ctx, label, mass in (("kineticstoolkit/walk.c3d", (1, 2, 4), "Left", "Foot Off", 82.6),
                                           ("opensim-core/jogging.c3d", (1, 2, 3), "Right", "Foot Strike", 66.1)):
        r = read_c3d(real(name))
        t0, t1 = [e.time_s for e in r.events if (e.context, e.label) == (ctx, label)][:2]
        t = r.platform(plates[0]).t
        total = sum(np.nan_to_num(r.platform(n).force[:, 2]) for n in plates)
        assert total[(t >= t0) & (t < t1)].mean() / 9.81 == pytest.approx(mass, abs=0.1)


TRC_FILES = {   # name: (frames, markers, unit, rate, first missing count of a marker)
    "opensim-core/dataWithBlanksForMissingMarkers.trc": (464, 40, "mm", 250.0),
    "opensim-core/dataWithNaNsWithSpaces.trc": (427, 42, "mm", 100.0),
    "opensim-core/gait10dof18musc_walk_CRLF_line_ending.trc": (10, 41, "mm", 60.0),
    "opensim-core/std_walking5_markers.trc": (112, 40, "mm", 250.0),
    "opencap/walk.trc": (222, 63, "m", 60.0),
}


@pytest.mark.parametrize("name", list(TRC_FILES))
def test_each_trc_reads_as_expected(real, name):
    frames, n_mk, unit, rate = TRC_FILES[name]
    r = read_trc(real(name))
    assert (r.t_markers.size, len(r.markers), r.unit, r.rate_hz, r.first_frame) == (frames, n_mk, unit, rate, 1)
    assert all(np.nanmax(np.abs(p)) < 10 for p in r.markers.values() if np.isfinite(p).any())
    if "Blanks" in name:
        assert np.isnan(r.markers["LTH3"][0]).all() and np.isfinite(r.markers["LTH3"]).any()
    if "NaNs" in name:
        assert np.isnan(r.markers["LASI"][0]).all() and np.isfinite(r.markers["RASI"][0]).all()
    if "std_walking5" in name:       # names every second column; the Time column steps 0.04 s, not 1/250
        assert list(r.markers)[:2] == ["LTH3", "T10"]
        assert len(r.warnings) == 1 and "DataRate says 250 Hz, the Time column steps 0.04 s" in r.warnings[0]
        np.testing.assert_allclose(r.markers["T10"][-1], _fields(real(name), -1, 5, 8), rtol=1e-12)


def _fields(path, row, a, b):
    line = [ln for ln in path.read_text().splitlines() if ln.strip()][row]
    return np.array([float(x) for x in line.split("\t")[a:b]]) / 1000.0


def test_opensim_storage_with_the_old_header_and_trailing_tabs(real):
    st = read_storage(real("opensim-core/std_walking5_grfs.sto"))
    assert st.data.shape == (90, 19) and st.labels[:3] == ("time", "f1_1", "f1_2") and st.warnings == ()
    assert st.metadata["datarows"] == "90"


# ---------------------------------------------------------------- variants: read or refused in one line

def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg and "np.float64" not in msg and "np.int" not in msg
    return msg


def test_point_frames_trusted_over_the_header_and_truncation_refused(real, tmp_path):
    data = real("opensim-core/walking2.c3d").read_bytes()
    b = bytearray(data)
    b[8:10] = (1000).to_bytes(2, "little")                 # header: frames 1 to 1000; POINT:FRAMES 1249
    (tmp_path / "h.c3d").write_bytes(bytes(b))
    r = read_c3d(tmp_path / "h.c3d")
    assert r.t_markers.size == 1249 and len(r.warnings) == 1
    assert "make 1000 frames, POINT:FRAMES says 1249: 1249 read (POINT:FRAMES)" in r.warnings[0]
    (tmp_path / "cut.c3d").write_bytes(data[:len(data) // 2])
    with pytest.raises(TrialError, match="truncated or inconsistent: its header announces 1249 frames, the file holds"):
        read_c3d(tmp_path / "cut.c3d")


def test_point_used_against_the_labels(real, tmp_path):
    data = real("opensim-core/walking2.c3d").read_bytes()
    (tmp_path / "u.c3d").write_bytes(cb.patch(data, "POINT", "USED", 0, 40))
    r = read_c3d(tmp_path / "u.c3d")                        # the header's layout holds 44 points: all read
    assert len(r.markers) == 44 and "POINT:USED says 40, the data hold 44 per frame (header): 44 read" in r.warnings[0]
    (tmp_path / "l.c3d").write_bytes(cb.drop_last_point(data))
    r = read_c3d(tmp_path / "l.c3d")                        # 44 labels, 43 points: the last label has no data
    assert len(r.markers) == 43 and r.beyond_used == ("RKJC",) and r.warnings == ()
    np.testing.assert_array_equal(r.markers["RHJC"], read_c3d(real("opensim-core/walking2.c3d")).markers["RHJC"])
    with pytest.raises(TrialError) as e:
        r.find("RKJC")
    assert "'RKJC': is labelled beyond POINT:USED" in _one_line(e)


def test_a_marker_labelled_in_labels2(real, tmp_path):
    """A label of POINT:LABELS2 names point 256 + k: its samples are that point's."""
    import c3d
    data = cb.patch(real("opensim-core/jogging.c3d").read_bytes(), "POINT", "LABELS2", 0, "MARK256")
    (tmp_path / "l2.c3d").write_bytes(data)
    r = read_c3d(tmp_path / "l2.c3d")
    with open(tmp_path / "l2.c3d", "rb") as h:
        pts = np.array([p for _, p, _ in c3d.Reader(h).read_frames(check_nan=False)])
    np.testing.assert_allclose(r.markers["MARK256"] * 1e3, pts[:, 255, :3], rtol=1e-6)


def test_duplicate_labels_refused_unless_lab_says_which(real):
    r = read_c3d(real("kineticstoolkit/duplicate_labels.c3d"))
    with pytest.raises(TrialError) as e:
        r.find("T8")
    msg = _one_line(e)
    assert "marker 'T8': labels 3 points" in msg and 'duplicates = { "T8" = 2 }' in msg
    f = r.find("T8", take=2)
    assert f.note == "marker 'T8': occurrence 2 of 3 taken ([lab] duplicates)"
    assert not np.array_equal(f.points, r.find("T8", take=1).points, equal_nan=True)
    with pytest.raises(TrialError, match="asks for occurrence 4, the file has 3"):
        r.find("T8", take=4)


def test_a_duplicates_choice_for_a_label_the_file_does_not_repeat_is_refused(real):
    """``[lab] duplicates = { NOPE = 1 }``: a choice that chooses nothing is a slip (a misspelt label),
    refused in one line naming the key and the labels the file does repeat, never ignored."""
    from types import SimpleNamespace
    from seatforce.readers.lab import map_markers

    r = read_c3d(real("kineticstoolkit/duplicate_labels.c3d"))
    with pytest.raises(TrialError) as e:
        map_markers(r, SimpleNamespace(markers={}, duplicates={"NOPE": 1}), ())
    msg = _one_line(e)
    assert "[lab] duplicates.NOPE" in msg and "T8" in msg
    m = map_markers(r, SimpleNamespace(markers={"hip": "T8"}, duplicates={"T8": 2}), ("hip",))
    assert m.labels == {"hip": "T8"} and m.notes[-1].endswith("occurrence 2 of 3 taken ([lab] duplicates)")


def test_subject_prefix_matched_when_unique(real, tmp_path):
    name = "kineticstoolkit/kinematics_tennis_serve_nan.c3d"
    r = read_c3d(real(name))
    f = r.find("RANK")
    assert f.label == "Derrick:RANK" and f.note == "marker 'RANK' taken as 'Derrick:RANK' (subject prefix)"
    data = real(name).read_bytes()
    labels = [s.strip() for s in read_c3d(real(name)).markers]
    (tmp_path / "two.c3d").write_bytes(cb.patch(data, "POINT", "LABELS", labels.index("Derrick:LANK"), "Anna123:RANK"))
    with pytest.raises(TrialError) as e:
        read_c3d(tmp_path / "two.c3d").find("RANK")
    assert "marker 'RANK': matches Anna123:RANK, Derrick:RANK: name one in full" in _one_line(e)


def test_the_unknown_name_hint_names_markers_not_model_outputs(real):
    w = read_c3d(real("kineticstoolkit/walk.c3d"))
    with pytest.raises(TrialError) as e:
        w.find("RKnee")
    assert "(nearest: RKNE, " in _one_line(e) and "Angles" not in str(e.value)
    with pytest.raises(TrialError) as e:
        w.find("LHipAngle")
    assert "model outputs, not markers: LHipAngles (POINT:ANGLES)" in _one_line(e)


def test_processor_formats_read_alike(real, tmp_path):
    """The same file written for DEC (VAX floats) and MIPS (big-endian) reads
    as the Intel one: markers, plates, events."""
    data = real("opensim-core/jogging.c3d").read_bytes()
    ref = read_c3d(real("opensim-core/jogging.c3d"))
    for proc in ("DEC", "MIPS"):
        p = tmp_path / f"{proc}.c3d"
        p.write_bytes(cb.to_processor(data, proc))
        r = read_c3d(p)
        np.testing.assert_allclose(r.markers["RANK"], ref.markers["RANK"], rtol=1e-7)
        np.testing.assert_allclose(r.platform(3).force, ref.platform(3).force, rtol=1e-7)
        assert r.events == ref.events and r.system == ref.system


def _lab(d, **kw):
    t = {"forward": "+x", "up": "+z", "origin": "RLFC", "markers": {"knee": "RLFC", "hip": "RHJC", "shoulder": "C7"},
         "footrest": {"plate": 1}, **kw}
    return parse_lab(_Reader(str(d / "trial.toml")), t, roles=("knee", "hip", "shoulder"), forces=("footrest",))


class _Cfg:
    def __init__(self, d, lab):
        from types import SimpleNamespace
        self.path, self.lab, self.files = str(d / "trial.toml"), lab, {"c3d": "t.c3d", "trc": None, "mot": None}
        self.chair = SimpleNamespace(footrest=math.radians(20.0))


@pytest.mark.parametrize("patch,msg", [
    (("ANALOG", "UNITS", 2, "V"), "force platform 1, ANALOG:UNITS of 'Fz1': 'V' (volts: a raw signal, not converted "
                                  "by the system): a type-2 plate's channel must be a force (N)"),
    (("ANALOG", "UNITS", 2, "kN"), "force platform 1: implausible force 9.51e+05 N at 2.795 s"),
    (("POINT", "UNITS", 0, "m"), "parameter POINT:UNITS: says 'm', but marker 'RLFC' lies 1584 m from the lab's "
                                 "origin: are its coordinates millimetres?"),
])
def test_units_checked(real, tmp_path, patch, msg):
    """A plate channel in V or kN, millimetres labelled metres: refused in
    one line naming the parameter."""
    (tmp_path / "t.c3d").write_bytes(cb.patch(real("opensim-core/walking2.c3d").read_bytes(), *patch))
    with pytest.raises(TrialError) as e:
        read_lab_trial(tmp_path, _Cfg(tmp_path, _lab(tmp_path)))
    assert msg in _one_line(e)


def test_an_absurd_force_sample_refused(real, tmp_path):
    data = real("opensim-core/walking2.c3d").read_bytes()
    for v in (1e30, -1e30):                                # unloading the plate (Fz > 0 on its axes) or loading it
        (tmp_path / "t.c3d").write_bytes(cb.set_analog(data, 700, 3, 2, v))      # Fz1, frame 700, sample 3
        with pytest.raises(TrialError) as e:
            read_lab_trial(tmp_path, _Cfg(tmp_path, _lab(tmp_path)))
        assert "force platform 1: implausible force 1e+30 N at 2.801 s" in _one_line(e)     # sample 5603 at 2 kHz


def test_event_used_beyond_the_labels_said(real, tmp_path):
    (tmp_path / "e.c3d").write_bytes(cb.patch(real("opensim-core/jogging.c3d").read_bytes(), "EVENT", "USED", 0, 9))
    r = read_c3d(tmp_path / "e.c3d")
    assert len(r.events) == 8 and "EVENT:USED says 9 events, LABELS and TIMES hold 8: 8 read" in r.warnings[0]


def test_truncated_trc_and_mot_read_as_far_as_they_go(real, tmp_path):
    text = real("opensim-core/dataWithNaNsWithSpaces.trc").read_text()
    (tmp_path / "cut.trc").write_text(text[:len(text) // 2])
    r = read_trc(tmp_path / "cut.trc")
    assert 200 < r.t_markers.size < 214
    said = " ".join(r.warnings)
    assert "is cut short" in said
    assert f"truncated: its header announces 427 frames, the file holds {r.t_markers.size}" in said
    sto = real("opensim-core/std_walking5_grfs.sto").read_text().splitlines()
    (tmp_path / "cut.sto").write_text("\n".join(sto[:50]) + "\n")
    st = read_storage(tmp_path / "cut.sto")
    assert st.data.shape[0] == 44 and "announces 90 rows, the file holds 44" in st.warnings[0]
    (tmp_path / "bad.sto").write_text("\n".join(sto[:50]).replace("datacolumns 19", "datacolumns 18") + "\n")
    with pytest.raises(TrialError, match="header, datacolumns: says 18 columns, line 6 labels 19"):
        read_storage(tmp_path / "bad.sto")


def test_millimetres_labelled_metres_in_a_trc(real, tmp_path):
    text = real("opensim-core/gait10dof18musc_walk_CRLF_line_ending.trc").read_text()
    (tmp_path / "m.trc").write_text(text.replace("\tmm\t", "\tm\t", 1))
    rec = read_trc(tmp_path / "m.trc")
    lab = parse_lab(_Reader("t"), {"forward": "+x", "up": "+y", "origin": "R.ASIS",
                                   "markers": {"knee": "R.Shank.Upper", "hip": "R.Thigh.Upper",
                                               "shoulder": "V.Sacral"}},
                    roles=("knee", "hip", "shoulder"), forces=())
    from seatforce.readers.lab import map_markers
    with pytest.raises(TrialError) as e:
        map_markers(rec, lab, ("knee", "hip", "shoulder"))
    assert "line 3, Units: says 'm', but marker" in _one_line(e) and "are its coordinates millimetres?" in str(e.value)
    text = real("opencap/walk.trc").read_text()
    (tmp_path / "mm.trc").write_text(text.replace("\tm\t", "\tmm\t", 1))          # metres labelled millimetres
    lab = parse_lab(_Reader("t"), {"forward": "+x", "up": "+y", "origin": "RHip",
                                   "markers": {"knee": "RKnee", "hip": "RHip", "shoulder": "RShoulder"}},
                    roles=("knee", "hip", "shoulder"), forces=())
    with pytest.raises(TrialError) as e:
        map_markers(read_trc(tmp_path / "mm.trc"), lab, ("knee", "hip", "shoulder"))
    assert "line 3, Units: says 'mm', but markers 'RKnee' (knee) and 'RHip' (hip) are 0.000" in _one_line(e)
    assert "every mapped segment as short: are the coordinates metres?" in str(e.value)


def test_visibility_and_the_common_span(real, tmp_path):
    """walking2: the subject walks in and out of the volume; each mapped
    marker's first and last sight and gaps, and the span where all are seen."""
    (tmp_path / "t.c3d").write_bytes(real("opensim-core/walking2.c3d").read_bytes())
    lt = read_lab_trial(tmp_path, _Cfg(tmp_path, _lab(tmp_path)))
    v = lt.mapped.visibility
    sh = v["shoulder"]
    assert (sh.label, sh.first_s, sh.last_s, sh.seen) == ("C7", 1.3, 3.344, 512)
    assert v["knee"].first_s == 1.692 and v["knee"].gaps == 0 and lt.mapped.span == (1.692, 3.344)
    rec = lt.recording
    assert np.isnan(rec.markers["RLFC"][:423]).all() and lt.mapped.in_span(rec.t_markers).sum() == 414
    t = lt.markers.time                     # markers.csv in memory: every frame, NaN where not seen, nothing filled
    assert lt.span == (1.692, 3.344) and t.size == 1249
    inside = (t >= 1.692 - 1e-9) & (t <= 3.344 + 1e-9)
    assert inside.sum() == 414 and np.isfinite(lt.markers.columns["knee_x"][inside]).all()
    assert not np.isfinite(lt.markers.columns["knee_x"][t < 1.6]).any()
    assert "analysed 1.692 to 3.344 s, where every mapped marker is seen (414 of 1249 frames)" in lt.notes[0]
    assert "force platform 1 (footrest): 8852 of 9992 samples unloaded (below 20 N), left empty" in lt.notes[1]
    F = lt.footrest.columns["F_aN"]
    assert np.isnan(F).sum() == 8852 and np.nanmean(F) > 0


# ---------------------------------------------------------------- mapped as trials, through the commands

STS_TRIALS = {
    "walking2": ("opensim-core/walking2.c3d", "+x", 1,
                 {"ankle": "RLMAL", "knee": "RLFC", "hip": "RHJC", "shoulder": "C7"}, 70.0),
    "jogging": ("opensim-core/jogging.c3d", "-y", 1,
                {"ankle": "RANK", "knee": "RKNE", "hip": "RASI", "shoulder": "RSHO"}, 66.1),
    "landing": ("opensim-core/singleLegLanding.c3d", "-y", 2,
                {"ankle": "R.Ankle", "knee": "R.Knee", "hip": "R.ASIS", "shoulder": "R.Shoulder"}, 76.0),
    "walk": ("kineticstoolkit/walk.c3d", "+y", 4,
             {"ankle": "RANK", "knee": "RKNE", "hip": "RASI", "shoulder": "PELP"}, 82.6),
}


def _sts_trial(real, d, key, extra="", markers=None):
    name, fwd, plate, mk, mass = STS_TRIALS[key]
    mk = {**mk, **(markers or {})}
    d.mkdir()
    (d / "trial.c3d").write_bytes(real(name).read_bytes())
    markers = ", ".join(f'{k} = "{v}"' for k, v in mk.items())
    (d / "trial.toml").write_text(
        f'format = "seatforce-sts/1"\nname = "{key}"\n[subject]\nmass_kg = {mass}\nheight_m = 1.78\nsex = "male"\n'
        f'[sts]\nr = [1e-05, 1e-05, 1e-05]\n[data]\nc3d = "trial.c3d"\n[lab]\nforward = "{fwd}"\nup = "+z"\n'
        f'markers = {{ {markers} }}\nfeet = {{ plate = {plate} }}\n{extra}')
    return d


def _clean(err):
    assert "Traceback" not in err and "Warning:" not in err and "internal error" not in err, err


@pytest.mark.parametrize("key", list(STS_TRIALS))
def test_sit_to_stand_mappings_refused(real, tmp_path, capsys, key):
    """Gait, jogging and landing mapped as a sit-to-stand (feet on a plate):
    the model pins the ankle, so the swing phases need torques no body makes;
    ``sts torques`` refuses in one line (exit 2, nothing written)."""
    d = _sts_trial(real, tmp_path / key, key)
    out = tmp_path / "torques.csv"
    assert main(["sts", "torques", str(d), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    _clean(err)
    lines = err.strip().splitlines()      # the refusal alone: the readers' notes (analysed span, ...) wait for a run that writes
    assert len(lines) == 1 and "beyond 15 N m per kg of body mass" in lines[0] and not out.exists()
    assert "--allow-implausible writes it anyway" in lines[0]


def test_a_sit_to_stand_with_one_marker_for_two_roles_is_refused_by_its_own_rule(real, tmp_path, capsys):
    """knee and hip mapped to one marker: refused as such (before, only the torque guard caught the constant
    thigh angle it gives), exit 2, one line, nothing written."""
    d = _sts_trial(real, tmp_path / "same", "jogging", markers={"hip": STS_TRIALS["jogging"][3]["knee"]})
    out = tmp_path / "torques.csv"
    assert main(["sts", "torques", str(d), "-o", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "[lab] markers: knee and hip are one marker 'RKNE'" in lines[0] and not out.exists()


def test_sit_to_stand_override_is_said(real, tmp_path, capsys):
    """``--allow-implausible`` writes what the guards refuse, saying each
    problem; ``sts export-opensim`` refuses the same trial."""
    d = _sts_trial(real, tmp_path / "walk", "walk")
    out = tmp_path / "torques.csv"
    assert main(["sts", "torques", str(d), "-o", str(out), "--allow-implausible"]) == 0
    err = capsys.readouterr().err
    _clean(err)
    assert "warning: --allow-implausible: written although joint torque" in err and out.exists()
    assert "written although the vertical force of the feet plate is" in err
    assert main(["sts", "export-opensim", str(d), "-o", str(tmp_path / "s")]) == 2
    _clean(capsys.readouterr().err)
    assert not (tmp_path / "s").exists()


def test_seat_off_from_a_c3d_event(real, tmp_path, capsys):
    d = _sts_trial(real, tmp_path / "j", "jogging", 'seat_off = { event = "Foot Strike", context = "Right" }\n')
    tr = load_sts_trial(d)
    assert tr.lab.seat_off_event == pytest.approx(0.37, abs=1e-6) and tr.lab.events[0].label == "Foot Strike"
    rep = tmp_path / "r.json"
    assert main(["sts", "torques", str(d), "-o", str(tmp_path / "o.csv"), "--allow-implausible", "--report",
                 str(rep)]) == 0
    assert "seat-off at 0.370 s (from the C3D event 'Foot Strike')" in capsys.readouterr().err
    import json
    events = json.loads(rep.read_text())["lab_events"]        # the recording's events, reported with the trial
    assert [(e[0], e[1], e[2]) for e in events] == [(e.context, e.label, pytest.approx(e.time_s)) for e in tr.lab.events]
    p = d / "trial.toml"
    p.write_text(p.read_text().replace('context = "Right"', 'context = "Right", occurrence = 3'))
    assert main(["sts", "torques", str(d), "-o", str(tmp_path / "o2.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[lab] seat_off: " in err[0]
    assert "has 2 event(s) 'Foot Strike' in context 'Right'" in err[0]


def test_the_sit_to_stand_span_never_extrapolates(real, tmp_path):
    """walking2's markers are all seen only from 1.692 s to 3.344 s: the angles
    (and so the torques) are computed there alone, and the span is said."""
    tr = load_sts_trial(_sts_trial(real, tmp_path / "w", "walking2"))
    t = tr.angles.time
    assert (t[0], t[-1], t.size) == (pytest.approx(1.692), pytest.approx(3.344), 414)
    assert np.isfinite(tr.angles.columns["phi1"]).all() and tr.lab.span == (pytest.approx(1.692), pytest.approx(3.344))
    assert any("analysed 1.692 to 3.344 s, where every mapped marker is seen (414 of 1249 frames)" in w
               for w in tr.warnings)


SEATED = {
    "walk": ("kineticstoolkit/walk.c3d", "-y", "RASI", {"knee": "RKNE", "hip": "RASI", "shoulder": "PELP"}, 4),
    "walking2": ("opensim-core/walking2.c3d", "-x", "RHJC", {"knee": "RLFC", "hip": "RHJC", "shoulder": "C7"}, 1),
}


def _seated_trial(real, d, key):
    from conftest import ROOT

    name, fwd, origin, mk, plate = SEATED[key]
    d.mkdir()
    (d / "trial.c3d").write_bytes(real(name).read_bytes())
    base = (ROOT / "examples" / "lab_thrust" / "trial.toml").read_text().split("[data]")[0]
    markers = ", ".join(f'{k} = "{v}"' for k, v in mk.items())
    (d / "trial.toml").write_text(base + f'[data]\nc3d = "trial.c3d"\n[lab]\nforward = "{fwd}"\nup = "+z"\n'
                                  f'origin = "{origin}"\nmarkers = {{ {markers} }}\nfootrest = {{ plate = {plate} }}\n')
    return d


@pytest.mark.parametrize("key", list(SEATED))
def test_seated_mappings_of_a_gait_refused(real, tmp_path, capsys, key):
    """A gait mapped as a seated trial (knee, hip, a pelvis point or C7; the
    plate under the foot as the footrest): the segments do not fit the chair
    (the fit test, over the analysed span), or the torques are beyond any
    body (the guards): identify and export-opensim refuse in one line, and
    write nothing."""
    d = _seated_trial(real, tmp_path / key, key)
    f = tmp_path / "f.csv"
    for cmd in (["identify", str(d), "-o", str(f)], ["export-opensim", str(d), "-o", str(tmp_path / "s")]):
        assert main(cmd) == 2
        err = capsys.readouterr().err
        _clean(err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, lines
        assert "off by more than 25%" in lines[0] or "beyond 15 N m per kg of body mass" in lines[0], lines
    assert not f.exists() and not (tmp_path / "s").exists()
    if key == "walking2":        # the fit test measured the span where all markers are seen
        assert "(median over 414 frames)" in lines[0]


def test_identify_guards_a_footrest_pushing_down(tmp_path, capsys):
    """The bundled lab trial with its footrest channel negated: identify and
    export-opensim refuse in one line; --allow-implausible writes, and says so."""
    import shutil
    from conftest import ROOT

    d = tmp_path / "t"
    shutil.copytree(ROOT / "examples" / "lab_thrust", d)
    p = d / "trial.toml"
    p.write_text(p.read_text().replace('F_aN = "Fz1"', 'F_aN = "-Fz1"'))
    f = tmp_path / "f.csv"
    assert main(["identify", str(d), "-o", str(f), "--no-bands"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the footrest plate pushes the body down (mean vertical force -3" in err[0]
    assert "nothing written (--allow-implausible writes it anyway)" in err[0] and not f.exists()
    assert main(["identify", str(d), "-o", str(f), "--no-bands", "--allow-implausible"]) == 0
    assert "warning: --allow-implausible: written although the footrest plate pushes" in capsys.readouterr().err
    assert main(["export-opensim", str(d), "-o", str(tmp_path / "s"), "--forces", str(f)]) == 2
    assert "the footrest plate pushes the body down" in capsys.readouterr().err


def test_messages_never_print_numpy_reprs(real, tmp_path):
    """Every refusal above formats its numbers: no np.float64(...) in any."""
    msgs = []
    for bad in ({"forward": "+q"}, {"origin_m": [0, float("nan"), 0]}, {"seat_off": {"event": 3}},
                {"duplicates": {"T8": 0}}, {"footrest": {"plate": 1.5}}):
        with pytest.raises(TrialError) as e:
            _lab(tmp_path, **bad)
        msgs.append(_one_line(e))
    assert "[lab] seat_off: unknown key" in msgs[2]          # seated trials take no seat-off event
    assert not any(re.search(r"np\.|float64|array\(", m) for m in msgs)
