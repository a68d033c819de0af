"""seatforce.guards: what no body can produce is refused in one line, or said with the override."""
import numpy as np
import pytest

from seatforce.errors import TrialError
from seatforce.guards import (FEET_SHARE_MIN, TORQUE_PER_KG, WEIGHT_MARGIN, enforce, plate_carries, plate_direction,
                              torque_limit, weight_agreement)


def test_plate_direction():
    up = np.array([600.0, 650.0, np.nan, 700.0])
    assert plate_direction("feet", up) is None and plate_direction("feet", [np.nan]) is None
    msg = plate_direction("seat", -up)
    assert msg.startswith("the seat plate pushes the body down (mean vertical force -650 N over 3 samples)")
    assert "check its sign or mapping" in msg


def test_a_feet_plate_that_carries_nothing_is_refused():
    """Accelerometer channels mapped as the feet plate (no ANALOG:UNITS: read as N) carry 1e-3 N: no
    feet rest on them.  Seated feet carry 15-25 % of the weight, so the floor (5 %) is far from any
    real sit-to-stand."""
    W = 72.0 * 9.81
    assert plate_carries("feet", np.full(10, 0.15 * W), 72.0) is None
    assert plate_carries("feet", np.r_[np.full(9, 0.0), np.nan, 12 * FEET_SHARE_MIN * W], 72.0) is None   # 1 of 10
    msg = plate_carries("feet", np.full(710, 0.00146), 72.0)
    assert msg.startswith("the feet plate carries 0.00146 N on average over 710 samples, below 5% of the body weight")
    assert plate_carries("feet", [np.nan], 72.0) is None


def test_weight_agreement_within_the_margin():
    W = 70.0 * 9.81
    assert weight_agreement(np.full(10, W * (1 + 0.99 * WEIGHT_MARGIN)), 70.0) is None
    assert weight_agreement(np.full(10, W * (1 - 0.99 * WEIGHT_MARGIN)), 70.0) is None
    msg = weight_agreement(np.full(10, 2 * W), 70.0, what="the feet plate")
    assert "the vertical force of the feet plate is 200 % of the body weight (687 N for 70.0 kg)" in msg
    assert weight_agreement([np.nan], 70.0) is None and weight_agreement([1.0], 0.0) is None


def test_torque_limit_names_the_joint_and_time():
    t = np.arange(5) * 0.01
    T = np.zeros((5, 3))
    assert torque_limit(t, T, 70.0) is None
    T[3, 1] = -TORQUE_PER_KG * 70.0 * 1.5
    msg = torque_limit(t, T, 70.0)
    assert msg.startswith("joint torque T2 reaches -1.58e+03 N m at 0.030 s, "
                          "beyond 15 N m per kg of body mass (1050 N m")
    T[3, 1] = np.nan
    assert torque_limit(t, T, 70.0) is None
    assert "tau_h reaches" in torque_limit(t, np.stack([t, t * 1e6], 1), 70.0, names=("tau_k", "tau_h"))


def test_enforce_refuses_in_one_line_or_says_the_override():
    assert enforce([None, None], where="x.c3d") == []
    with pytest.raises(TrialError) as e:
        enforce([None, "a problem", "another"], where="x.c3d")
    msg = str(e.value)
    assert msg == "x.c3d: a problem (and 1 more); nothing written (--allow-implausible writes it anyway)"
    said = enforce(["a problem"], where="x.c3d", override=True)
    assert said == ["--allow-implausible: written although a problem"]
