"""OpenSim as an independent check: its own InverseDynamicsTool on the exported
session gives seatforce's joint torques back."""
from pathlib import Path

import numpy as np
import pytest

osim = pytest.importorskip("opensim")
osim.Logger.removeFileSink()      # no opensim.log in whatever folder the tests run from

from seatforce.cli.main import main  # noqa: E402
from seatforce import load_trial  # noqa: E402
from seatforce.model.chain import chain_state  # noqa: E402

from conftest import ROOT, read_truth  # noqa: E402

EXAMPLE = ROOT / "examples" / "thrust"


def _run_id(directory: Path, elsewhere: Path, monkeypatch):
    setups = [p for p in directory.glob("*.xml") if "<InverseDynamicsTool" in p.read_text()]
    assert len(setups) == 1 and len(list(directory.glob("*.osim"))) == 1
    elsewhere.mkdir(exist_ok=True)
    monkeypatch.chdir(elsewhere)              # results go into the session's folder all the same
    tool = osim.InverseDynamicsTool(str(setups[0]))
    assert tool.run()
    sto = list(directory.glob("*.sto"))
    assert len(sto) == 1 and not list(elsewhere.iterdir())
    tab = osim.TimeSeriesTable(str(sto[0]))
    labels = list(tab.getColumnLabels())
    t = np.array(tab.getIndependentColumn())

    def col(word):
        (lab,) = [c for c in labels if word in c]
        return np.array(tab.getDependentColumn(lab).to_numpy())
    return t, col


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.fixture(scope="module")
def seated(tmp_path_factory):
    d = tmp_path_factory.mktemp("osim")
    assert main(["identify", str(EXAMPLE), "-o", str(d / "forces.csv"), "--no-bands"]) == 0
    assert main(["export-opensim", str(EXAMPLE), "-o", str(d / "session"), "--forces", str(d / "forces.csv")]) == 0
    return d


def test_opensim_inverse_dynamics_gives_the_seated_torques_back(seated, monkeypatch):
    f = read_truth(seated / "forces.csv")
    t, col = _run_id(seated / "session", seated / "elsewhere", monkeypatch)
    np.testing.assert_allclose(t, f["time"], atol=1e-6)   # OpenSim writes 8 significant digits
    rms_k, rms_h = _rms(col("knee") - f["tau_k"]), _rms(col("hip") - f["tau_h"])
    print(f"OpenSim ID vs forces.csv: knee RMS {rms_k:.4f} N m, hip RMS {rms_h:.4f} N m, "
          f"ankle moment RMS {_rms(col('ankle')):.4f} N m")
    assert rms_k <= 0.5 and rms_h <= 0.5
    # the ankle pin is torque-free in MODEL.md: the loads and motion leave OpenSim nothing to add there
    assert _rms(col("ankle")) <= 0.5
    # and the loads matter: without F_B and F_C the knee torque is far off
    assert _rms(f["tau_k"]) > 5.0


def test_export_without_forces_identifies_first(tmp_path, monkeypatch):
    assert main(["export-opensim", str(EXAMPLE), "-o", str(tmp_path / "s")]) == 0
    assert main(["identify", str(EXAMPLE), "-o", str(tmp_path / "f.csv"), "--no-bands"]) == 0
    f = read_truth(tmp_path / "f.csv")
    t, col = _run_id(tmp_path / "s", tmp_path / "x", monkeypatch)
    assert _rms(col("knee") - f["tau_k"]) <= 0.5 and _rms(col("hip") - f["tau_h"]) <= 0.5


def test_exported_model_geometry_and_mot_files_read_by_opensim(seated):
    d = seated / "session"
    model = osim.Model(str(next(d.glob("*.osim"))))
    state = model.initSystem()
    cfg = load_trial(EXAMPLE).config
    assert model.getTotalMass(state) == pytest.approx(cfg.body.m.sum())
    motion = osim.TimeSeriesTable(str(next(d.glob("*_motion.mot"))))
    assert list(motion.getColumnLabels()) == ["ankle_angle", "knee_angle", "hip_angle"]
    loads = osim.TimeSeriesTable(str(next(d.glob("*_loads.mot"))))
    assert {"F_B_vx", "F_C_py", "F_a_vy"} <= set(loads.getColumnLabels())
    f = read_truth(seated / "forces.csv")
    k = 60
    th = np.array([[f["theta1"][k], f["theta2"][k], f["theta3"][k]]])
    for j, name in enumerate(("ankle_angle", "knee_angle", "hip_angle")):
        model.getCoordinateSet().get(name).setValue(state, motion.getDependentColumn(name)[k])
    model.realizePosition(state)
    st = chain_state(th, 0 * th, 0 * th, cfg.body, cfg.chair, close_torso=False)
    for marker, p in (("knee", st.knee[0]), ("hip", st.hip[0])):
        loc = model.getMarkerSet().get(marker).getLocationInGround(state)
        np.testing.assert_allclose([loc.get(0), loc.get(1), loc.get(2)], [p[0], p[1], 0.0], atol=1e-9)


def test_opensim_inverse_dynamics_gives_the_sit_to_stand_torques_back(tmp_path, monkeypatch, sts_trial_dir):
    d = sts_trial_dir
    assert main(["sts", "torques", str(d), "-o", str(tmp_path / "t.csv")]) == 0
    assert main(["sts", "export-opensim", str(d), "-o", str(tmp_path / "s")]) == 0
    f = read_truth(tmp_path / "t.csv")
    t, col = _run_id(tmp_path / "s", tmp_path / "x", monkeypatch)
    ph = f["standing"] == 1
    np.testing.assert_allclose(t, f["time"][ph], atol=1e-6)     # the ID runs over the standing phase
    for word, q in (("ankle", "T1"), ("knee", "T2"), ("hip", "T3")):
        rms = _rms(col(word) - f[q][ph])
        print(f"OpenSim ID vs sts torques: {q} ({word}) RMS {rms:.2e} N m")
        assert rms <= 0.5
    assert _rms(f["T2"][ph]) > 10.0
