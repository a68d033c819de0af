"""Camera and force plate: tracking synthetic videos made by the project's own
renderer (occlusion, a stray blob, motion blur, noise, MP4), decoding CAN logs
(lost frames, invalid samples, counter wrap, other formats, malformed logs),
and identify from the raw files alone."""

import numpy as np
import pytest

from seatforce import QUANTITIES
from seatforce.cli.main import main
from seatforce import load_trial

from seatforce.readers.config import load_config

from seatforce.errors import TrialError

from seatforce.readers.forceplate import decode_forceplate

from seatforce.readers.video import markers_columns, track_video

from seatforce import identify
from seatforce.sim import SimOptions
from seatforce.sim.raw import HOMOGRAPHY, RawOptions, write_raw_trial

cv2 = pytest.importorskip("cv2")
pytest.importorskip("can")
pytest.importorskip("cantools")


def _read(path):
    r = np.genfromtxt(path, delimiter=",", names=True)
    return {k: r[k] for k in r.dtype.names}


@pytest.fixture(scope="module")
def avi(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw") / "avi"
    write_raw_trial(SimOptions(kind="thrust", seed=3, duration=2.4),
                    RawOptions(occlusions=(("hip", 30, 6), ("shoulder", 55, 3)),
                               stray=(("knee", 560, 420, 40, 12), ("hip", 90, 400, 31, 3))), d)
    return d


@pytest.fixture(scope="module")
def mp4(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw") / "mp4"
    write_raw_trial(SimOptions(kind="rocking", seed=4, duration=2.5),
                    RawOptions(codec="mp4v", blur_substeps=5, pixel_noise=5.0, k_led=5, seed=2,
                               counter_start=65000), d)
    return d


def _marker_errors(d):
    cfg = load_config(d / "trial.toml")
    video = next(p for p in d.iterdir() if p.suffix in (".avi", ".mp4"))
    res, fps, _ = track_video(video, cfg)
    cols = markers_columns(res, fps)
    tm = _read(d / "truth_markers.csv")
    out = {}
    for m in ("knee", "hip", "shoulder"):
        vis = np.isfinite(tm[f"{m}_u"]); found = np.isfinite(cols[f"{m}_x"])
        e = np.hypot(cols[f"{m}_x"] - tm[f"{m}_x"], cols[f"{m}_y"] - tm[f"{m}_y"])[vis & found]
        out[m] = (float(np.sqrt(np.mean(e**2))), (found & vis).sum() / vis.sum(), int((found & ~vis).sum()))
    return out, cols, tm


@pytest.mark.parametrize("which", ["avi", "mp4"])
def test_markers_found_accurately_and_never_guessed(which, request):
    d = request.getfixturevalue(which)
    errs, cols, tm = _marker_errors(d)
    np.testing.assert_allclose(cols["time"], tm["time"], atol=1e-9)     # LED sync exact
    for m, (rmse, found, hidden_found) in errs.items():
        assert rmse < 1.0e-3, (m, rmse)
        assert found >= 0.99, (m, found)
        assert hidden_found == 0, m


def test_track_command_writes_markers_and_overlay(avi, tmp_path, capsys):
    out, png = tmp_path / "m.csv", tmp_path / "o.png"
    assert main(["track", str(avi / "video.avi"), "--config", str(avi / "trial.toml"), "-o", str(out),
                 "--overlay", str(png), "--overlay-frame", "32"]) == 0
    cols = _read(out)
    assert {"knee_u", "hip_v", "shoulder_x"} <= set(cols)
    assert np.isnan(cols["hip_x"][32]) and np.isnan(cols["hip_u"][32])       # hidden: empty, not stale
    assert cols["time"][0] == pytest.approx(-9 / 30)
    assert png.stat().st_size > 10_000


def test_led_that_never_lights_is_refused(tmp_path, avi):
    cap = cv2.VideoCapture(str(avi / "video.avi"))
    ok, frame = cap.read(); cap.release()
    vw = cv2.VideoWriter(str(tmp_path / "dark.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    for _ in range(5):
        vw.write(frame)
    vw.release()
    with pytest.raises(TrialError, match="LED never lights"):
        track_video(tmp_path / "dark.avi", load_config(avi / "trial.toml"))


@pytest.mark.parametrize("which", ["avi", "mp4"])
def test_forceplate_decoding_counts_lost_and_invalid(which, request):
    d = request.getfixturevalue(which)
    cfg = load_config(d / "trial.toml")
    s = decode_forceplate(d / "forceplate.log", cfg.forceplate)
    tr = _read(d / "truth_forceplate.csv")
    assert s.t.size == tr["slot"].size
    valid = tr["valid"] > 0
    np.testing.assert_array_equal(np.isfinite(s.F_aN), valid)
    counts = s.F_aN[valid] / cfg.forceplate.gain_N_per_count + cfg.forceplate.offset_counts
    assert np.abs(counts - tr["raw_counts"][valid]).max() < 0.5
    assert (s.lost, s.invalid) == (3, 1)
    np.testing.assert_allclose(s.t, np.arange(s.t.size) / 1000.0)       # from the counter, not the log


def test_forceplate_command_and_other_log_formats(avi, tmp_path, capsys):
    import can
    out = tmp_path / "f.csv"
    assert main(["forceplate", str(avi / "forceplate.log"), "--config", str(avi / "trial.toml"),
                 "-o", str(out)]) == 0
    assert "lost 3, invalid (Status != 0) 1" in capsys.readouterr().err
    ref = _read(out)
    # the same frames as an ASC log, plus a frame of another id
    asc = tmp_path / "plate.asc"
    with can.LogReader(str(avi / "forceplate.log")) as rd, can.ASCWriter(str(asc)) as wr:
        for i, msg in enumerate(rd):
            wr.on_message_received(msg)
            if i == 10:
                wr.on_message_received(can.Message(arbitration_id=0x321, data=b"\x01\x02", timestamp=msg.timestamp))
    s = decode_forceplate(asc, load_config(avi / "trial.toml").forceplate)
    assert s.ignored == 1
    np.testing.assert_array_equal(np.isnan(s.F_aN), np.isnan(ref["F_aN"]))
    np.testing.assert_allclose(s.F_aN[np.isfinite(s.F_aN)], ref["F_aN"][np.isfinite(ref["F_aN"])])


@pytest.mark.parametrize("bad,needle", [("(1734000000.5) can0 120#00", "frame"),
                                        ("garbage line", "row 7"),
                                        ("(1734000000.5) can0 120#ZZ00", "row 7")])
def test_malformed_logs_are_refused(avi, tmp_path, capsys, bad, needle):
    lines = (avi / "forceplate.log").read_text().splitlines()
    lines[6] = bad
    log = tmp_path / "bad.log"
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "f.csv"
    rc = main(["forceplate", str(log), "--config", str(avi / "trial.toml"), "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and needle in err[0] and "bad.log" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("which", ["avi", "mp4"])
def test_identify_from_the_raw_files_alone(which, request):
    d = request.getfixturevalue(which)
    ident = identify(load_trial(d))
    assert ident.report.kinematics.source == "video"
    tr = _read(d / "truth.csv")
    idx = np.searchsorted(tr["time"], ident.time - 1e-9)
    errs = [np.sqrt(np.mean((ident.x[:, k] - tr[q][idx]) ** 2)) / np.ptp(tr[q])
            for k, q in enumerate(QUANTITIES) if np.ptp(tr[q]) > 1]
    assert np.mean(errs) < 0.12
    assert ident.x[:, [0, 6, 8]].min() >= -1e-6
    assert ident.report.force("F_aN").missing == 4


def test_calibrate_camera_recovers_the_homography(tmp_path, capsys):
    H = np.array(HOMOGRAPHY)
    uv = np.array([[100, 80], [560, 90], [540, 420], [90, 400], [320, 240]], float)
    p = np.concatenate([uv, np.ones((5, 1))], 1) @ H.T
    xy = p[:, :2] / p[:, 2:]
    rows = ["x_m,y_m,u_px,v_px"] + [f"{a:.9f},{b:.9f},{u},{v}" for (a, b), (u, v) in zip(xy, uv)]
    (tmp_path / "pts.csv").write_text("\n".join(rows) + "\n")
    assert main(["calibrate-camera", str(tmp_path / "pts.csv")]) == 0
    out, err = capsys.readouterr()
    assert "[camera]" in out and "homography" in out and "reprojection error" in err
    import tomllib
    got = np.array(tomllib.loads(out)["camera"]["homography"])
    np.testing.assert_allclose(got, H, atol=1e-7)
    (tmp_path / "few.csv").write_text("x_m,y_m,u_px,v_px\n0,0,1,1\n1,0,2,1\n0,1,1,2\n")
    assert main(["calibrate-camera", str(tmp_path / "few.csv")]) == 2
