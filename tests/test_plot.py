"""Figures: drawn without pyplot, so importing seatforce never changes the user's backend."""
import subprocess
import sys


def test_importing_plot_keeps_the_users_backend(tmp_path):
    code = ("import matplotlib; matplotlib.use('svg'); import seatforce.plot, seatforce.cli.main; "
            "import matplotlib as m; assert m.get_backend() == 'svg', m.get_backend(); print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_forces_figure_is_written(tmp_path):
    from pathlib import Path
    from seatforce import load_trial

    from seatforce import identify
    from seatforce.plot import plot_forces
    ident = identify(load_trial(Path(__file__).resolve().parents[1] / "examples" / "thrust"))
    out = tmp_path / "f.png"
    plot_forces(ident, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
