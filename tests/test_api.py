"""The library's face (issue 21): the public API in memory equals the command line; the
package imports cheaply; the import graph has no circle; the docstrings' examples run;
the API reference builds."""
import ast
import doctest
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import seatforce
from seatforce.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "seatforce"


def test_identify_in_memory_equals_the_command_line(tmp_path):
    df = seatforce.identify(seatforce.load_trial(ROOT / "examples" / "thrust")).to_dataframe()
    assert main(["identify", str(ROOT / "examples" / "thrust"), "-o", str(tmp_path / "forces.csv")]) == 0
    cli = np.genfromtxt(tmp_path / "forces.csv", delimiter=",", names=True)
    assert list(df.columns) == list(cli.dtype.names)
    for c in df.columns:
        a, b = df[c].to_numpy(), cli[c]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(a)
        np.testing.assert_allclose(a[ok], b[ok], rtol=1e-6, atol=1e-9 * max(1.0, np.abs(b[ok]).max()))


def test_from_arrays_equals_the_folder(tmp_path):
    """A trial built in memory from the arrays a folder holds identifies as the folder does."""
    from seatforce.sim import SimOptions, simulate, write_trial
    sim = simulate(SimOptions(kind="thrust", seed=4, markers=True))
    write_trial(sim, tmp_path / "t")
    folder = seatforce.load_trial(tmp_path / "t")
    m = folder.measurements
    mem = seatforce.Trial.from_arrays(m.t, markers=m.markers, forces={s.name: (s.t, s.values) for s in m.forces},
                                      body=folder.body, chair=folder.chair, noise={"marker_sd_m": 0.002,
                                                                                  "force_sd_N": 5.0})
    a, b = seatforce.identify(folder), seatforce.identify(mem)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(b.hi, a.hi, rtol=1e-9, atol=1e-6)


def test_from_dataframes_and_the_labelled_views():
    pd = pytest.importorskip("pandas")
    trial = seatforce.simulate(kind="push", seed=2)
    m = trial.measurements
    kin = pd.DataFrame({"time": m.t, **{f"theta{k + 1}": m.angles[:, k] for k in range(3)}})
    forces = pd.DataFrame({"time": m.forces[0].t, "F_aN": m.forces[0].values})
    again = seatforce.Trial.from_dataframes(kin, forces, body=trial.body, chair=trial.chair,
                                            noise={"angle_sd_deg": 0.5, "force_sd_N": 5.0})
    ident = seatforce.identify(again)
    np.testing.assert_allclose(ident.x, seatforce.identify(trial).x, rtol=1e-9, atol=1e-6)
    assert ident.forces.attrs["units"]["tau_h"] == "N m" and ident.forces.index.name == "time"
    assert list(ident.bands.columns[:2]) == ["F_aN_lo", "F_aN_hi"]
    assert ident.kinematics.attrs["units"]["ddtheta2"] == "rad/s^2"
    np.testing.assert_array_equal(ident.forces["F_BN"].to_numpy(), ident.x[:, seatforce.QUANTITIES.index("F_BN")])


@pytest.mark.parametrize("bad, words", [
    (dict(angles=np.full((5, 3), 1.0)), ("angles", "shape")),
    (dict(angles={"theta9": np.zeros(10)}), ("unknown angle",)),
    (dict(angles={"theta2": np.full(10, 90.0)}), ("degrees",)),
    (dict(angles={"theta2": np.zeros(10)}, forces={"F_xx": (np.arange(3.0), np.zeros(3))}), ("unknown quantity",)),
    (dict(angles={"theta2": np.zeros(10)}, seat_contact="maybe"), ("seat_contact",)),
])
def test_from_arrays_refuses_in_one_line(bad, words):
    chair = seatforce.simulate(kind="push").chair
    with pytest.raises((seatforce.TrialError, ValueError)) as exc:
        seatforce.Trial.from_arrays(np.arange(10) / 60, body=seatforce.Subject(70, 1.75, "male"), chair=chair, **bad)
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_options_are_types_and_words_are_checked():
    assert seatforce.identify.__defaults__ is None       # keyword-only options
    from seatforce.options import method_of, smoother_of
    assert method_of("exact") is seatforce.Method.EXACT and smoother_of("butter:6") == seatforce.Butterworth(6.0)
    with pytest.raises(ValueError, match="unknown smoother"):
        smoother_of("kalmann")


def test_importing_seatforce_loads_nothing_heavy():
    code = ("import sys, seatforce; heavy = ('numpy', 'scipy', 'pandas', 'matplotlib', 'clarabel', 'cv2', 'dask', "
            "'ezc3d', 'mujoco', 'can', 'cantools'); print([m for m in heavy if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _imports(path: Path, module: str) -> set[str]:
    """The seatforce modules a module imports anywhere in its body (functions and TYPE_CHECKING too)."""
    pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("seatforce")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            if not base.startswith("seatforce"):
                continue
            for a in node.names:     # "from . import friction" imports the submodule
                sub = f"{base}.{a.name}"
                out.add(sub if (SRC.parent / (sub.replace(".", "/") + ".py")).exists()
                        or (SRC.parent / sub.replace(".", "/")).is_dir() else base)
    return out


def test_the_import_graph_has_no_circle():
    graph = {}
    for p in SRC.rglob("*.py"):
        rel = p.relative_to(SRC.parent).with_suffix("")
        mod = ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
        graph[mod] = _imports(p, mod) - {mod}
    import graphlib
    try:
        list(graphlib.TopologicalSorter({m: {d for d in deps if d in graph} for m, deps in graph.items()}).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import circle: {' -> '.join(exc.args[1])}")


PUBLIC_DOCTESTED = ("seatforce.api", "seatforce.trial", "seatforce.events.table")


@pytest.mark.parametrize("name", PUBLIC_DOCTESTED)
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    mod = importlib.import_module(name)
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert res.attempted > 0 and res.failed == 0


def test_every_public_name_is_documented():
    for name in seatforce.__all__:
        obj = getattr(seatforce, name)
        if (callable(obj) or isinstance(obj, type) or name == "sts") and name != "Smoother":   # Smoother: a Union
            assert (obj.__doc__ or "").strip(), name


def test_the_api_reference_builds(tmp_path):
    pytest.importorskip("pdoc")
    r = subprocess.run([sys.executable, "-m", "pdoc", "-o", str(tmp_path), "seatforce", "seatforce.sts",
                        "seatforce.options", "seatforce.trial", "seatforce.identification", "seatforce.events",
                        "seatforce.report"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    page = (tmp_path / "seatforce.html").read_text()
    for name in ("load_trial", "identify", "Trial", "Identification", "Windows"):
        assert name in page
    assert (tmp_path / "seatforce" / "sts.html").exists()


def test_no_function_in_src_exceeds_sixty_lines():
    long = []
    for p in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 > 60:
                long.append(f"{p.relative_to(SRC)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1})")
    assert not long, long
