"""C3D force platforms (types 1 to 4, CAL_MATRIX) against an independent
computation: the raw analogs read with the pure-Python ``c3d`` package (its
own ANALOG:SCALE / OFFSET / GEN_SCALE), FORCE_PLATFORM's CORNERS, ORIGIN and
CAL_MATRIX, and the wrench moved to the surface and cut by the plate's plane
in lab coordinates (a formulation of its own: seatforce works in plate axes)."""
import math
import warnings

import numpy as np
import pytest

from seatforce.readers.lab import read_c3d
from seatforce.readers.platforms import UNLOADED_N

from helpers.real_lab import real_file

c3d = pytest.importorskip("c3d")
ezc3d = pytest.importorskip("ezc3d")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    return lambda name: real_file(name, d)


def independent_plates(path) -> dict:
    """Plate number -> (force on the body (k, 3) N lab, CoP (k, 3) m lab,
    free moment along the normal (k,) N m, loaded (k,) bool)."""
    with open(path, "rb") as h, warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the c3d package warns about parameters it finds odd
        r = c3d.Reader(h)
        analog = np.concatenate([a for _, _, a in r.read_frames()], axis=1).T      # (k, A), scaled
        fp = r.get("FORCE_PLATFORM")
        unit = {"mm": 1e-3, "m": 1.0}[r.get("POINT:UNITS").string_value.strip()]
        types = _values(fp.get("TYPE"), "<i2")
        chans = _values(fp.get("CHANNEL"), "<i2").astype(int).reshape(-1, len(types), order="F")   # (channels, n)
        corners = _values(fp.get("CORNERS"), "<f4").reshape(3, 4, -1, order="F") * unit
        origin = _values(fp.get("ORIGIN"), "<f4").reshape(3, -1, order="F") * unit
        cal = fp.get("CAL_MATRIX")
        cal = _values(cal, "<f4").reshape(6, 6, -1, order="F") if cal is not None and cal.num_elements else None
        units = [u.strip() for u in r.get("ANALOG:UNITS").string_array]
    out = {}
    for k in range(int(fp.get("USED").int16_value)):
        ck = chans[:, k]
        out[k + 1] = _one_plate(int(types[k]), analog[:, ck - 1], corners[:, :, k].T, origin[:, k],
                                None if cal is None else cal[:, :, k], [units[c - 1] for c in ck], unit)
    return out


def _values(p, dtype) -> np.ndarray:
    """A parameter's values in storage order (first index fastest), from its bytes."""
    return np.frombuffer(p.bytes, dtype).astype(float)


def _one_plate(kind, ch, corners, origin, cal, units, unit):
    x = corners[0] - corners[1]
    y = corners[0] - corners[3]
    z = np.cross(x, y)
    R = np.stack([x / np.linalg.norm(x), np.cross(z, x) / np.linalg.norm(np.cross(z, x)), z / np.linalg.norm(z)], 1)
    centre = corners.mean(0)
    if origin[2] > 0:
        origin = origin * np.array([1, 1, -1]) if kind == 3 else -origin
    moment_si = {"Nmm": 1e-3, "Nm": 1.0}
    if kind == 4:
        w = ch @ cal.T
        Fp, Mo = w[:, :3], w[:, 3:] * unit
    elif kind == 3:
        a, b = origin[0], origin[1]
        Fp = np.stack([ch[:, 0] + ch[:, 1], ch[:, 2] + ch[:, 3], ch[:, 4:].sum(1)], 1)
        f1, f2, f3, f4 = ch[:, 4], ch[:, 5], ch[:, 6], ch[:, 7]
        Mo = np.stack([b * (f1 + f2 - f3 - f4), a * (f2 + f3 - f1 - f4),
                       b * (ch[:, 1] - ch[:, 0]) + a * (ch[:, 2] - ch[:, 3])], 1)
        origin = np.array([0.0, 0.0, origin[2]])
    elif kind == 2:
        Fp, Mo = ch[:, :3], ch[:, 3:6] * moment_si.get(units[3], unit)
    else:
        Fp = ch[:, :3]
    F = Fp @ R.T                                          # lab axes
    n = -R[:, 2]                                          # the surface's outward normal
    Fn = F @ n
    loaded = Fn >= UNLOADED_N
    if kind == 1:
        d = (np.stack([ch[:, 3], ch[:, 4], 0 * ch[:, 3]], 1) * unit) @ R.T
        T = ch[:, 5] * moment_si.get(units[5], unit)
    else:
        sensor = centre - R @ origin                      # ORIGIN: from the sensor to the surface centre
        Mc = Mo @ R.T + np.cross(sensor - centre, F)      # the moment about the surface centre, lab axes
        with np.errstate(divide="ignore", invalid="ignore"):     # unloaded samples: compared as empty
            d = np.cross(n, Mc) / Fn[:, None]             # where the wrench's axis cuts the plane
            T = np.einsum("ij,j->i", Mc - np.cross(d, F), -n)  # about the plate z axis (into the plate)
    return F, centre + d, T, loaded


def _compare(rec, ref, numbers):
    for n in numbers:
        F, cop, T, loaded = ref[n]
        pl = rec.platform(n)
        np.testing.assert_array_equal(~pl.unloaded & np.isfinite(pl.force).all(1), loaded)
        assert loaded.any()
        scale = np.abs(F[loaded]).max()
        np.testing.assert_allclose(pl.force[loaded], F[loaded], rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(pl.cop[loaded], cop[loaded], rtol=0, atol=1e-6 * np.abs(cop[loaded]).max())
        free = pl.free_moment[loaded] @ -pl.normal
        np.testing.assert_allclose(free, T[loaded], rtol=0, atol=1e-6 * max(np.abs(T[loaded]).max(), 1e-3) + 1e-9)
        assert np.isnan(pl.force[~loaded]).all() and np.isnan(pl.cop[~loaded]).all()


@pytest.mark.parametrize("name,plates", [("opensim-core/walking2.c3d", (1, 2)),
                                         ("opensim-core/jogging.c3d", (1, 2, 3)),
                                         ("opensim-core/singleLegLanding.c3d", (1, 2)),
                                         ("kineticstoolkit/walk.c3d", (1, 2, 4))])
def test_real_plates_agree_with_the_independent_computation(files, name, plates):
    """Types 2 (Nexus 1.8, 2.12) and 4 (Cortex, CAL_MATRIX, ANALOG:SCALE -1): to
    1e-6 of the largest value, on every loaded sample; the force on the body
    points up (the lab's z) and the CoP lies on the plate."""
    p = files(name)
    rec, ref = read_c3d(p), independent_plates(p)
    _compare(rec, ref, plates)
    for n in plates:
        pl = rec.platform(n)
        ok = ~pl.unloaded
        assert (pl.force[ok, 2] > 0).all() and pl.normal @ [0, 0, 1] > 0.999
        lo, hi = pl.corners.min(0) - 1e-6, pl.corners.max(0) + 1e-6
        inside = ((pl.cop[ok] >= lo) & (pl.cop[ok] <= hi)).all(1)
        assert inside.mean() > 0.9       # walking2's plate 2: the left heel lands beyond its edge (LCAL x < 0)


def test_ezc3d_extractor_agrees_too(files):
    """A third reading (ezc3d's own extractor, types 2 and 4): its force is the
    force on the body too (real plates point up), same CoP."""
    for name, n in (("opensim-core/walking2.c3d", 1), ("opensim-core/singleLegLanding.c3d", 2)):
        p = files(name)
        pl = read_c3d(p).platform(n)
        e = ezc3d.c3d(str(p), extract_forceplat_data=True)["data"]["platform"][n - 1]
        ok = ~pl.unloaded
        np.testing.assert_allclose(pl.force[ok], e["force"].T[ok], atol=1e-6 * np.abs(pl.force[ok]).max())
        np.testing.assert_allclose(pl.cop[ok], e["center_of_pressure"].T[ok] * 1e-3, atol=1e-9)


# ---------------------------------------------------------------- synthetic plates of every type

def _write(path, kind, channels, *, corners_mm, origin_mm, units, cal=None, rate=100.0, spf=10):
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("M1",)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    k = channels.shape[0]
    c["data"]["points"] = np.ones((4, 1, k // spf))
    names = tuple(f"C{j + 1}" for j in range(channels.shape[1]))
    c["parameters"]["ANALOG"]["RATE"]["value"] = [rate * spf]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = names
    c["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(units)
    c["data"]["analogs"] = channels.T[None]
    fp = c["parameters"]["FORCE_PLATFORM"]
    fp["USED"]["value"] = np.array([1])
    fp["TYPE"]["value"] = np.array([kind])
    fp["ZERO"]["value"] = np.array([1, 0])
    fp["CHANNEL"]["value"] = np.arange(1, channels.shape[1] + 1)[:, None]
    fp["CORNERS"]["value"] = np.asarray(corners_mm, float).T[:, :, None]
    fp["ORIGIN"]["value"] = np.asarray(origin_mm, float)[:, None]
    if cal is not None:
        fp["CAL_MATRIX"]["value"] = np.asarray(cal, float)[:, :, None]
    c.write(str(path))


# a plate tilted 10 degrees about the lab's x, its z axis into the floor
_TILT = math.radians(10.0)
_EX = np.array([1.0, 0.0, 0.0])
_EZ = np.array([0.0, math.sin(_TILT), -math.cos(_TILT)])
_EY = np.cross(_EZ, _EX)
_C = np.array([300.0, 200.0, 15.0])
_CORNERS = np.stack([_C + 200 * _EX + 300 * _EY, _C - 200 * _EX + 300 * _EY, _C - 200 * _EX - 300 * _EY,
                     _C + 200 * _EX - 300 * _EY])


def _load(k=200, seed=0):
    rng = np.random.default_rng(seed)
    F = np.stack([rng.normal(0, 40, k), rng.normal(0, 40, k), -np.abs(rng.normal(600, 200, k))], 1)   # plate axes
    F[:10, 2] = -5.0                                   # unloaded at first
    cop = np.stack([rng.uniform(-150, 150, k), rng.uniform(-250, 250, k), np.zeros(k)], 1)             # mm
    return F, cop, rng.normal(0, 2000, k)              # free moment N mm


def test_type_2_and_4_with_a_full_calibration_matrix(tmp_path):
    """Type 4: channels = CAL^-1 w; a non-symmetric CAL (a transposed reading
    fails); type 2: the same wrench given directly.  Both give the truth:
    the force on the body, where it acts, its free moment."""
    F, cop, Tz = _load()
    origin = np.array([1.5, -2.0, -40.0])             # sensor 40 mm below the surface centre
    Mo = np.cross(cop - (-origin), F) + np.stack([0 * Tz, 0 * Tz, Tz], 1)    # about the sensor, N mm
    w = np.concatenate([F, Mo], 1)
    rng = np.random.default_rng(1)
    cal = np.diag([500.0, 500, 1000, 4e5, 4e5, 3e5]) + rng.normal(0, 20.0, (6, 6))
    _write(tmp_path / "t2.c3d", 2, w, corners_mm=_CORNERS, origin_mm=origin, units=["N"] * 3 + ["Nmm"] * 3)
    _write(tmp_path / "t4.c3d", 4, np.linalg.solve(cal, w.T).T, corners_mm=_CORNERS, origin_mm=origin,
           units=["V"] * 6, cal=cal)
    R = np.stack([_EX, _EY, _EZ], 1)
    for name in ("t2.c3d", "t4.c3d"):
        p = tmp_path / name
        pl = read_c3d(p).platform(1)
        ok = -F[:, 2] >= UNLOADED_N
        np.testing.assert_array_equal(~pl.unloaded, ok)
        np.testing.assert_allclose(pl.force[ok], (F @ R.T)[ok], rtol=2e-5, atol=1e-3)
        np.testing.assert_allclose(pl.cop[ok], ((_C + cop @ R.T) * 1e-3)[ok], atol=1e-6)
        np.testing.assert_allclose(pl.free_moment[ok] @ -_EZ, -Tz[ok] * 1e-3, rtol=1e-4, atol=1e-4)
        _compare(read_c3d(p), independent_plates(p), [1])


def test_type_3_point_loads_and_type_1(tmp_path):
    """Type 3 (Kistler, eight channels, sensors at +-a, +-b): a vertical point
    load spread over the four sensors bilinearly acts where it was put; type
    1 gives the CoP and the free moment directly."""
    a, b, az0 = 210.0, 350.0, -53.0
    k = 100
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-180, 180, k), rng.uniform(-300, 300, k)
    Fz = -rng.uniform(100, 900, k)                    # on the body, plate z down
    fz = np.stack([(1 + x / a) * (1 + y / b), (1 - x / a) * (1 + y / b), (1 - x / a) * (1 - y / b),
                   (1 + x / a) * (1 - y / b)], 1) / 4 * Fz[:, None]
    ch = np.concatenate([np.zeros((k, 4)), fz], 1)
    _write(tmp_path / "t3.c3d", 3, ch, corners_mm=_CORNERS, origin_mm=[a, b, az0], units=["N"] * 8)
    R = np.stack([_EX, _EY, _EZ], 1)
    pl = read_c3d(tmp_path / "t3.c3d").platform(1)
    cop = np.stack([x, y, 0 * x], 1)
    np.testing.assert_allclose(pl.cop, (_C + cop @ R.T) * 1e-3, atol=1e-6)
    np.testing.assert_allclose(pl.force @ -_EZ, -Fz, rtol=1e-6)
    _compare(read_c3d(tmp_path / "t3.c3d"), independent_plates(tmp_path / "t3.c3d"), [1])
    F, cop, Tz = _load(seed=3)
    ch1 = np.concatenate([F, cop[:, :2], Tz[:, None]], 1)
    _write(tmp_path / "t1.c3d", 1, ch1, corners_mm=_CORNERS, origin_mm=[0, 0, -20],
           units=["N"] * 3 + ["mm"] * 2 + ["Nmm"])
    pl = read_c3d(tmp_path / "t1.c3d").platform(1)
    ok = ~pl.unloaded
    np.testing.assert_allclose(pl.cop[ok], ((_C + cop @ R.T) * 1e-3)[ok], atol=1e-6)
    np.testing.assert_allclose(pl.free_moment[ok] @ _EZ, Tz[ok] * 1e-3, rtol=1e-5)
    _compare(read_c3d(tmp_path / "t1.c3d"), independent_plates(tmp_path / "t1.c3d"), [1])


def test_a_positive_origin_is_read_as_the_sensor_below_the_surface(tmp_path):
    """Vicon and the older AMTI sheets store ORIGIN with z > 0; the C3D
    convention is z < 0 (the vector from the sensor up to the surface): both
    give one reading."""
    F, cop, Tz = _load(seed=4)
    origin = np.array([2.0, 1.0, -40.0])
    Mo = np.cross(cop + origin, F)
    w = np.concatenate([F, Mo], 1)
    for o, name in ((origin, "neg.c3d"), (-origin, "pos.c3d")):
        _write(tmp_path / name, 2, w, corners_mm=_CORNERS, origin_mm=o, units=["N"] * 3 + ["Nmm"] * 3)
    a, b = read_c3d(tmp_path / "neg.c3d").platform(1), read_c3d(tmp_path / "pos.c3d").platform(1)
    np.testing.assert_array_equal(a.cop, b.cop)


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.integers(0, 4 * 512), st.integers(0, 255)), min_size=1, max_size=4),
       cut=st.one_of(st.none(), st.integers(0, 6000)))
def test_any_mangled_c3d_gives_a_clean_error(tmp_path, edits, cut):
    """Bytes of a C3D with a force platform changed (header, parameters) or
    cut: read, or one TrialError line naming the file; never another error."""
    from seatforce.errors import TrialError

    src = tmp_path / "src.c3d"
    if not src.exists():
        F, cop, _ = _load(k=40, seed=5)
        w = np.concatenate([F, np.cross(cop + [0, 0, 40], F)], 1)
        _write(src, 2, w, corners_mm=_CORNERS, origin_mm=[0, 0, -40], units=["N"] * 3 + ["Nmm"] * 3)
    data = bytearray(src.read_bytes())
    for pos, byte in edits:
        data[pos % len(data)] = byte
    p = tmp_path / "m.c3d"
    p.write_bytes(bytes(data[:cut] if cut is not None else data))
    try:
        rec = read_c3d(p)
    except TrialError as exc:
        assert "\n" not in str(exc) and str(p) in str(exc)
    else:
        for n in rec.platforms:
            assert rec.platform(n).force.shape[1] == 3
