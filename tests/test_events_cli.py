"""``seatforce events``, the events in ``identify --report`` and batch's thrust count."""
import json

import numpy as np

from seatforce.cli.main import main
from seatforce.sim import SimOptions, simulate, write_trial
from seatforce.sim.simulate import _profile


def test_events_command_finds_the_simulated_thrusts(tmp_path, capsys):
    opts = SimOptions(kind="long", duration=20.0, seed=3)
    write_trial(simulate(opts), tmp_path / "t")
    out, fig = tmp_path / "o" / "events.csv", tmp_path / "o" / "events.png"
    assert main(["events", str(tmp_path / "t"), "-o", str(out), "--plot", str(fig)]) == 0
    ev = np.genfromtxt(out, delimiter=",", names=True, ndmin=1)
    prof, _, _ = _profile(opts, np.random.default_rng(opts.seed))
    starts = np.array([t0 for kind, t0, _, delta, *_ in prof.terms if kind == "step" and delta < 0])
    starts = starts[starts < 19.0]               # the extensions (theta1 falls) that end within the trial
    assert ev.size == starts.size
    assert np.abs(ev["onset_s"] - starts).max() < 0.05
    assert np.all(ev["peak_F_CN_lo"] <= ev["peak_F_CN"]) and np.all(ev["peak_F_CN"] <= ev["peak_F_CN_hi"])
    assert fig.stat().st_size > 10_000
    err = capsys.readouterr().err
    assert f"{starts.size} extensor thrusts" in err


def test_no_events_while_sitting_quietly(tmp_path, capsys):
    write_trial(simulate(SimOptions(kind="quiet", seed=2)), tmp_path / "q")
    assert main(["events", str(tmp_path / "q"), "-o", str(tmp_path / "e.csv")]) == 0
    assert (tmp_path / "e.csv").read_text().count("\n") == 1          # the header only
    assert "no extensor thrust found" in capsys.readouterr().err


def test_identify_report_carries_the_events(tmp_path):
    write_trial(simulate(SimOptions(kind="thrust", seed=1)), tmp_path / "t")
    rep = tmp_path / "r.json"
    assert main(["identify", str(tmp_path / "t"), "-o", str(tmp_path / "f.csv"), "--report", str(rep)]) == 0
    events = json.loads(rep.read_text())["events"]
    assert len(events) == 1 and {"onset_s", "peak_s", "end_s", "peak_F_CN_lo", "complete"} <= set(events[0])
