"""Every malformed input is refused with one line naming the file, row or key
and the problem, exit status 2, no output file and no traceback."""
import shutil
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from seatforce.cli.main import main
from seatforce.sim import SimOptions, simulate, write_trial


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good") / "trial"
    write_trial(simulate(SimOptions(kind="thrust", duration=2.0, seed=1)), d)
    return d


def _copy(good, tmp_path):
    d = tmp_path / "trial"
    shutil.copytree(good, d)
    return d


def _edit(path, old, new):
    s = path.read_text()
    assert old in s, old
    path.write_text(s.replace(old, new, 1))


def _refused(capsys, tmp_path, trial, *needles):
    out = tmp_path / "out" / "forces.csv"
    rc = main(["identify", str(trial), "-o", str(out), "--method", "exact", "--smoother", "poly4"])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()
    return lines[0]


CASES = {
    "missing trial.toml": (lambda d: (d / "trial.toml").unlink(), ("trial.toml", "no such file")),
    "bad toml": (lambda d: (d / "trial.toml").write_text("format = \n"), ("trial.toml", "TOML")),
    "missing section": (lambda d: _edit(d / "trial.toml", "[chair]", "[chairs]"), ("missing section [chair]",)),
    "missing key": (lambda d: _edit(d / "trial.toml", "mu_B = 0.3\n", ""), ("mu_B", "[chair]")),
    "negative mass": (lambda d: _edit(d / "trial.toml", "mass_kg = 17.5", "mass_kg = -17.5"),
                      ("segments.thigh", "mass_kg", "> 0")),
    "zero length": (lambda d: _edit(d / "trial.toml", "length_m = 0.43", "length_m = 0.0"),
                    ("segments.shank", "length_m")),
    "zero chair length": (lambda d: _edit(d / "trial.toml", "L_beta_m = 0.4", "L_beta_m = 0"), ("L_beta_m",)),
    "text in toml number": (lambda d: _edit(d / "trial.toml", "mu_C = 0.3", 'mu_C = "high"'), ("mu_C", "number")),
    "bad seat mode": (lambda d: _edit(d / "trial.toml", 'mode = "on"', 'mode = "maybe"'), ("mode",)),
    "com outside": (lambda d: _edit(d / "trial.toml", "com_m = 0.24", "com_m = 0.6"), ("com_m",)),
    "unknown column": (lambda d: _edit(d / "angles.csv", "theta3", "theta4"),
                       ("angles.csv", "row 1", "unknown column 'theta4'")),
    "no time column": (lambda d: _edit(d / "angles.csv", "time,", "t,"), ("angles.csv", "row 1", "time")),
    "text in numbers": (lambda d: _edit(d / "angles.csv", "\n0.05,", "\nabc,"), ("angles.csv", "row 5", "not a number")),
    "text in a value": (lambda d: _edit(d / "footrest.csv", "\n0.003,", "\n0.003,x"), ("footrest.csv", "row 5", "F_aN")),
    "time not increasing": (lambda d: _edit(d / "angles.csv", "\n0.05,", "\n0.01,"),
                            ("angles.csv", "row 5", "not strictly increasing")),
    "short row": (lambda d: _edit(d / "angles.csv", "\n0.05,", "\n0.05\n0.0501,"), ("angles.csv", "row 5", "fields")),
    "empty angles": (lambda d: (d / "angles.csv").write_text(""), ("angles.csv", "empty")),
    "header only": (lambda d: (d / "angles.csv").write_text("time,theta1\n"), ("angles.csv", "no data rows")),
    "empty footrest": (lambda d: (d / "footrest.csv").write_text(""), ("footrest.csv", "empty")),
    "footrest wrong column": (lambda d: _edit(d / "footrest.csv", "F_aN", "F_an"), ("footrest.csv", "unknown column")),
    "chain cannot close": (lambda d: _edit(d / "trial.toml", "D1_m = 0.34", "D1_m = 1.5"),
                           ("trial.toml", "cannot close")),
    "no force with seat on": (lambda d: (d / "footrest.csv").unlink(), ("footrest",)),
    "no kinematics": (lambda d: (d / "angles.csv").unlink(), ("no kinematics",)),
    "wrong format": (lambda d: _edit(d / "trial.toml", "seatforce-trial/1", "seatforce-trial/9"), ("format",)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_trial_is_refused(case, good, tmp_path, capsys):
    d = _copy(good, tmp_path)
    change, needles = CASES[case]
    change(d)
    _refused(capsys, tmp_path, d, *needles)


def test_missing_trial_directory(tmp_path, capsys):
    _refused(capsys, tmp_path, tmp_path / "nowhere", "nowhere", "no such trial directory")


def test_real_process_gives_one_line_and_status_2(good, tmp_path):
    d = _copy(good, tmp_path)
    _edit(d / "angles.csv", "\n0.05,", "\nabc,")
    out = tmp_path / "f.csv"
    p = subprocess.run([sys.executable, "-m", "seatforce", "identify", str(d), "-o", str(out),
                        "--method", "exact", "--smoother", "poly4"], capture_output=True, text=True)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert not out.exists()


def test_bad_option_is_one_line(capsys, good, tmp_path):
    with pytest.raises(SystemExit) as e:
        main(["identify", str(good), "-o", str(tmp_path / "x.csv"), "--method", "magic"])
    assert e.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(row=st.integers(0, 60), col=st.integers(0, 3),
       junk=st.sampled_from(["", "nan", "x", "1e", "--", "1,2", " ", "inf", "0x10", "1.5.2", "NaN", "  3  "]))
def test_any_corrupted_field_is_refused_cleanly_or_read(good, tmp_path_factory, row, col, junk):
    d = tmp_path_factory.mktemp("fuzz") / "trial"
    shutil.copytree(good, d)
    lines = (d / "angles.csv").read_text().splitlines()
    fields = lines[row].split(",")
    fields[col] = junk
    lines[row] = ",".join(fields)
    (d / "angles.csv").write_text("\n".join(lines) + "\n")
    out = d / "forces.csv"
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["identify", str(d), "-o", str(out), "--method", "exact", "--smoother", "poly4"])
    assert rc in (0, 2)
    if rc == 2:
        assert len(err.getvalue().strip().splitlines()) == 1
        assert not out.exists()
    else:
        assert out.exists()
