"""`seatforce smooth` (FORMATS.md, second round) and the per-channel noise levels."""
import csv
import math

import numpy as np
import pytest

from seatforce.cli.main import main
from seatforce.kinematics.channels import smooth_channels
from seatforce.kinematics.kalman import channel_noise_sd


def _write(path, t, cols):
    with open(path, "w") as fh:
        fh.write("time," + ",".join(cols) + "\n")
        for i in range(t.size):
            fh.write(f"{t[i]:.4f}," + ",".join("" if np.isnan(v[i]) else f"{v[i]:.7g}" for v in cols.values()) + "\n")


def _signals(n=300, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    a = 0.2 * np.sin(2 * np.pi * 0.8 * t) + rng.normal(0, 0.002, n)
    b = 0.1 * np.cos(2 * np.pi * 0.5 * t) + rng.normal(0, 0.01, n)      # a jittery channel
    return t, a, b


def test_output_columns_rows_and_report(tmp_path, capsys):
    t, a, b = _signals()
    a[40:48] = np.nan
    b[100] += 0.3                                                        # a glitch
    _write(tmp_path / "in.csv", t, {"a": a, "b": b})
    assert main(["smooth", str(tmp_path / "in.csv"), "-o", str(tmp_path / "out.csv"), "--sd", "a=0.002"]) == 0
    err = capsys.readouterr().err
    with open(tmp_path / "out.csv") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    expect = ["time"]
    for c in ("a", "b"):
        expect += [c, f"{c}_d1", f"{c}_d2", f"{c}_lo", f"{c}_hi", f"{c}_d1_lo", f"{c}_d1_hi", f"{c}_d2_lo", f"{c}_d2_hi"]
    assert head == expect
    assert len(rows) == 1 + t.size
    out = np.array(rows[1:], float)
    # the truth's rate lies inside the band at most rows; value inside its own band
    da = 0.2 * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t)
    inside = (out[:, 6] <= da) & (da <= out[:, 7])
    assert inside.mean() > 0.85
    assert np.all(out[:, 4] <= out[:, 1]) and np.all(out[:, 1] <= out[:, 5])
    assert "a: noise sd 0.002 (--sd)" in err
    assert "b: noise sd" in err and "estimated" in err
    assert "8 missing" in err and "1 rejected" in err


@pytest.mark.parametrize("args, text", [
    (["--sd", "c=1"], "no column 'c'"),
    (["--sd", "a=0"], "positive finite"),
    (["--sd", "a=nan"], "positive finite"),
    (["--sd", "a"], "COLUMN=VALUE"),
])
def test_bad_sd(tmp_path, capsys, args, text):
    t, a, b = _signals()
    _write(tmp_path / "in.csv", t, {"a": a, "b": b})
    out = tmp_path / "out.csv"
    assert main(["smooth", str(tmp_path / "in.csv"), "-o", str(out)] + args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0]
    assert not out.exists()


def test_bad_inputs(tmp_path, capsys):
    p = tmp_path / "in.csv"
    p.write_text("t,a\n0,1\n")
    assert main(["smooth", str(p), "-o", str(tmp_path / "o.csv")]) == 2
    assert "no 'time' column" in capsys.readouterr().err
    p.write_text("time,a\n0,1\n0.01,x\n")
    assert main(["smooth", str(p), "-o", str(tmp_path / "o.csv")]) == 2
    assert "not a number" in capsys.readouterr().err
    t, a, b = _signals()
    _write(p, t, {"a": a})
    assert main(["smooth", str(p), "-o", str(p)]) == 2
    assert "is the input file" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["smooth", str(p), "-o", str(blocker / "o.csv")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()


def test_noise_per_channel_never_zero_and_jitter_down_weighted():
    t, a, b = _signals(seed=3)
    sd, src = channel_noise_sd(np.stack([a, b], 1), t)
    np.testing.assert_allclose(sd, [0.002, 0.01], rtol=0.2)
    # a perfectly smooth, quantised channel: the floor, not zero
    q = np.round(0.2 * np.sin(t), 3)
    sd_q, src_q = channel_noise_sd(q[:, None], t)
    assert sd_q[0] >= 1e-3 / math.sqrt(12) * 0.99
    # coloured noise (low-passed white noise): not collapsed far below its size
    rng = np.random.default_rng(1)
    w = np.convolve(rng.normal(0, 0.01, t.size + 4), np.ones(5) / 5, "valid")
    sd_c, _ = channel_noise_sd((0.2 * np.sin(t) + w)[:, None], t)
    assert sd_c[0] > 0.3 * np.std(w)
    # the jittery channel gets the wider band
    res = smooth_channels(t, np.stack([a, b], 1), ("a", "b"))
    assert np.median(res.sd[:, 1]) > 2 * np.median(res.sd[:, 0])


def test_real_motion_is_not_rejected():
    # a fast but smooth movement (a 0.3 s step of 0.3 m) sampled at 100 Hz
    t = np.arange(300) / 100.0
    s = np.clip((t - 1.0) / 0.3, 0, 1)
    x = 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5) + np.random.default_rng(2).normal(0, 0.001, t.size)
    res = smooth_channels(t, x[:, None], ("x",))
    assert res.rejected.sum() == 0


@pytest.mark.parametrize("fs", [12.0, 30.0, 60.0, 100.0, 500.0])
def test_white_noise_level_is_recovered_at_any_rate(fs):
    rng = np.random.default_rng(int(fs))
    t = np.arange(max(int(8 * fs), 600)) / fs
    y = 0.5 * np.sin(1.3 * t) + rng.normal(0, 0.02, t.size)
    sd, src = channel_noise_sd(y[:, None], t)
    assert sd[0] == pytest.approx(0.02, rel=0.15)
    assert src[0].startswith("estimated")
