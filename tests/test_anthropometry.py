"""Body parameters against de Leva (1996), Table 4 (published values)."""
import math

import pytest

from seatforce.readers.config import parse_config

from seatforce.model import body_from_subject
from seatforce.model.anthropometry import DE_LEVA_1996


@pytest.mark.parametrize("sex", ["male", "female"])
def test_mass_fractions_sum_to_one(sex):
    t = DE_LEVA_1996[sex]
    total = t["head"].mass + t["trunk"].mass + 2 * sum(
        t[k].mass for k in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot"))
    assert total == pytest.approx(1.0, abs=2e-4)


def test_published_values_male():
    # de Leva (1996) Table 4, males: mass %, CoM % from the proximal end, length mm
    t = DE_LEVA_1996["male"]
    assert (t["thigh"].mass, t["thigh"].com, t["thigh"].length_mm) == (0.1416, 0.4095, 422.2)
    assert (t["shank"].mass, t["shank"].com, t["shank"].length_mm) == (0.0433, 0.4459, 434.0)
    assert (t["trunk"].mass, t["head"].mass) == (0.4346, 0.0694)


def test_lumped_segments_for_a_reference_male():
    b = body_from_subject(73.0, 1.741, "male")       # de Leva's reference male: lengths unscaled
    assert b.thigh.mass_kg == pytest.approx(2 * 0.1416 * 73.0)
    assert b.shank.mass_kg == pytest.approx(2 * 0.0433 * 73.0)
    hat = 0.0694 + 0.4346 + 2 * (0.0271 + 0.0162 + 0.0061)
    assert b.torso.mass_kg == pytest.approx(hat * 73.0)
    assert b.thigh.length_m == pytest.approx(0.4222)
    assert b.shank.length_m == pytest.approx(0.4340)
    assert b.torso.length_m == pytest.approx(0.5155)
    # CoM from the lower joint: de Leva's fraction is from the proximal (upper) joint
    assert b.thigh.com_m == pytest.approx(0.4222 * (1 - 0.4095))
    assert b.shank.com_m == pytest.approx(0.4340 * (1 - 0.4459))
    # two legs: I = 2 m (r L)^2 with r the transverse radius of gyration
    assert b.thigh.inertia_kgm2 == pytest.approx(2 * 0.1416 * 73 * (0.329 * 0.4222) ** 2)
    # the torso's CoM lies between the hip and the head, above the trunk's own
    trunk_com = 0.5155 * (1 - 0.4310)
    assert trunk_com < b.torso.com_m < b.torso.length_m
    assert b.torso.inertia_kgm2 > 0.4346 * 73 * (0.358 * 0.5155) ** 2


def test_lengths_scale_with_height_and_sex_differs():
    a = body_from_subject(70, 1.741, "male"); b = body_from_subject(70, 2 * 1.741, "male")
    assert b.thigh.length_m == pytest.approx(2 * a.thigh.length_m)
    assert b.thigh.inertia_kgm2 == pytest.approx(4 * a.thigh.inertia_kgm2)
    f = body_from_subject(70, 1.735, "female")
    assert f.thigh.mass_kg == pytest.approx(2 * 0.1478 * 70)
    assert f.thigh.length_m == pytest.approx(0.3685)


def _raw(**over):
    raw = {"format": "seatforce-trial/1",
           "subject": {"mass_kg": 70.0, "height_m": 1.75, "sex": "male"},
           "chair": {"D1_m": 0.36, "D2_m": 0.02, "L_alpha_m": 0.47, "L_beta_m": 0.42, "L_gamma_m": 0.46,
                     "seat_back_deg": 90.0, "footrest_deg": 15.0, "mu_B": 0.3, "mu_C": 0.3},
           "seat_contact": {"mode": "on"}}
    raw.update(over)
    return raw


def test_segments_override_the_regression():
    cfg = parse_config(_raw())
    assert cfg.body_from == "subject"
    assert cfg.body.thigh.mass_kg == pytest.approx(2 * 0.1416 * 70)
    seg = {"thigh": {"mass_kg": 19.8, "length_m": 0.42, "com_m": 0.23, "inertia_kgm2": 0.33}}
    cfg = parse_config(_raw(segments=seg))
    assert cfg.body.thigh.mass_kg == 19.8
    assert cfg.body.shank.mass_kg == pytest.approx(2 * 0.0433 * 70)
    assert cfg.chair.footrest == pytest.approx(math.radians(15))
