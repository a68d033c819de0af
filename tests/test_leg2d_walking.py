"""Real data: the GaitAnalysisToolKit treadmill-walking recording (shared/data/
leg2d-walking, Apache-2.0, GaitAnalysisToolKit Authors; read from shared/, not
copied).  Joint moments of the right leg in stance from the default smoother's
output (``seatforce smooth``'s library function) and a planar Newton-Euler
(seatforce.model.planar) agree with the reference analysis (Winter's method:
markers and plate low-passed at 6 Hz, then Newton-Euler).

Segment parameters: Winter (2009), Biomechanics and Motor Control of Human
Movement, 4th ed., Table 4.1: mass fraction of body mass, centre of mass from
the proximal end, radius of gyration about the centre of mass, both as
fractions of the segment length: thigh 0.100, 0.433, 0.323 (greater trochanter
-> knee); shank 0.0465, 0.433, 0.302 (knee -> ankle); foot 0.0145, 0.50, 0.475
along heel -> fifth metatarsal head (the reference's foot axis), hanging from
the ankle (lateral malleolus).

Signs: newton_euler_chain returns each proximal joint's moment on its segment,
counter-clockwise positive, with x forward and y up as in the data.  The
reference has hip flexion, knee flexion and ankle plantarflexion positive: in
this frame (walking towards +x, seen from the right) a hip flexion moment on
the thigh is counter-clockwise (+), a knee flexion moment on the shank is
clockwise (-), an ankle plantarflexion moment on the foot is clockwise (-).
So hip = +M_thigh, knee = -M_shank, ankle = -M_foot, each divided by the body
mass (67.2 kg) for N m/kg.  The plate's (Fx, Fy, Mz about the global origin)
is the load on the foot; with y = 0 the floor, it acts at x = Mz / Fy.
"""
import numpy as np
import pytest

from conftest import SHARED
from seatforce.kinematics.channels import smooth_channels
from seatforce.model.chain import _direction
from seatforce.model.planar import newton_euler_chain

DATA = SHARED / "data" / "leg2d-walking"
MASS = 67.2
WINTER = (("RLM", "RHEE", "RMT5", 0.0145, 0.50, 0.475),      # foot: joint, axis from, axis to
          ("RLEK", "RLEK", "RLM", 0.0465, 0.433, 0.302),     # shank
          ("RGTRO", "RGTRO", "RLEK", 0.100, 0.433, 0.323))   # thigh


@pytest.fixture(scope="module")
def walking():
    if not (DATA / "rawdata.txt").is_file():
        pytest.skip(f"leg2d-walking not found at {DATA}")
    with open(DATA / "rawdata.txt") as fh:
        names = fh.readline().lstrip("% ").split()
    raw = np.genfromtxt(DATA / "rawdata.txt", skip_header=1)
    ref = np.genfromtxt(DATA / "reference.csv", delimiter=",", names=True)
    t = raw[:, 0]
    res = smooth_channels(t, raw[:, 1:], names[1:])
    return names[1:], raw, ref, res


def test_noise_levels_are_plausible_for_markers(walking):
    names, raw, ref, res = walking
    mm = res.noise_sd[:12] * 1e3
    assert np.all((mm >= 0.1) & (mm <= 10.0)), dict(zip(names[:12], np.round(mm, 3)))
    assert all(s.startswith("estimated") for s in res.noise_source)
    # the 11 rows of missing markers are bridged, not filled quietly
    assert res.missing[:12].sum() == np.isnan(raw[:, 1:13]).sum() > 0
    assert np.isfinite(res.value).all() and np.isfinite(res.d2).all()


def test_stance_moments_agree_with_the_reference(walking):
    names, raw, ref, res = walking
    col = {nm: k for k, nm in enumerate(names)}

    def point(a, m):
        return np.stack([a[:, col[m + ".PosX"]], a[:, col[m + ".PosY"]]], 1)

    joints, coms, ms, Is, alpha, acc = [], [], [], [], [], []
    for joint, p, d, mfrac, cfrac, rg in WINTER:
        R = point(res.value, d) - point(res.value, p)
        Rd = point(res.d1, d) - point(res.d1, p)
        Rdd = point(res.d2, d) - point(res.d2, p)
        L = np.mean(np.hypot(R[:, 0], R[:, 1]))
        joints.append(point(res.value, joint))
        coms.append(point(res.value, p) + cfrac * R)
        acc.append(point(res.d2, p) + cfrac * Rdd)
        ms.append(mfrac * MASS); Is.append(mfrac * MASS * (rg * L) ** 2)
        alpha.append(_direction(R, Rd, Rdd)[2])
    F = np.stack([res.value[:, col["FP2.ForX"]], res.value[:, col["FP2.ForY"]]], 1)
    Mz = res.value[:, col["FP2.MomZ"]]
    stance = raw[:, col["FP2.ForY"] + 1] > 50.0            # measured vertical load above 50 N
    cop = np.stack([Mz / F[:, 1], np.zeros(len(F))], 1)
    _, mom = newton_euler_chain(joints, coms, ms, Is, alpha, acc, ext_force=F, ext_point=cop)
    ours = np.stack([mom[2], -mom[1], -mom[0]], 1) / MASS      # hip, knee, ankle (see the docstring)
    for k, joint in enumerate(("hip", "knee", "ankle")):
        r = ref[f"{joint}_moment"][stance]
        o = ours[stance, k]
        nrmse = np.sqrt(np.mean((o - r) ** 2)) / np.ptp(r)
        corr = np.corrcoef(o, r)[0, 1]
        assert nrmse <= 0.15 and corr >= 0.95, (joint, nrmse, corr)
