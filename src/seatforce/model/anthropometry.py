"""Body parameters from mass, height and sex.

Zatsiorsky-Seluyanov regressions as adjusted by de Leva (1996), "Adjustments to
Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech. 29(9):1223-30,
Table 4.  Segment lengths are given there for the reference subjects (stature
1741 mm male, 1735 mm female) and are scaled with the subject's height.

Lumping into the three links of seed 000 (both sides added):

- shank: both shanks, knee joint centre to lateral malleolus; the feet are not
  part of the model (they rest on the footrest, so their weight goes into the
  force plate directly; MODEL.md puts the ankle pin on the footrest);
- thigh: both thighs, hip to knee joint centre;
- torso: head ("VERT-CERV" definition), trunk ("MSHO-MIDH", mid-shoulder to
  mid-hip: the torso's length is hip to shoulder) and both arms hanging along
  the trunk axis from the shoulder.  Composite centre of mass and inertia by
  the parallel-axis theorem along the torso axis.

Radii of gyration: the "transverse" column of Table 4 is taken as the axis
normal to the sagittal plane (flexion-extension); see the note in
``docs/model.md``.
"""
from __future__ import annotations

from typing import NamedTuple

from .body import Body, Segment


class LevaSegment(NamedTuple):
    """One row of de Leva (1996) Table 4.

    length_mm: segment length of the reference subject; mass: fraction of body
    mass; com: CoM position as a fraction of the length from the proximal
    endpoint (the first endpoint named); r_sag, r_trans, r_long: radii of
    gyration as fractions of the length.
    """

    endpoints: str
    length_mm: float
    mass: float
    com: float
    r_sag: float
    r_trans: float
    r_long: float


REFERENCE_STATURE_MM = {"male": 1741.0, "female": 1735.0}

DE_LEVA_1996 = {
    "male": {
        "head": LevaSegment("VERT-CERV", 242.9, 0.0694, 0.5002, 0.303, 0.315, 0.261),
        "trunk": LevaSegment("MSHO-MIDH", 515.5, 0.4346, 0.4310, 0.384, 0.358, 0.197),
        "upper_arm": LevaSegment("SJC-EJC", 281.7, 0.0271, 0.5772, 0.285, 0.269, 0.158),
        "forearm": LevaSegment("EJC-WJC", 268.9, 0.0162, 0.4574, 0.276, 0.265, 0.121),
        "hand": LevaSegment("WJC-MET3", 86.2, 0.0061, 0.7900, 0.628, 0.513, 0.401),
        "thigh": LevaSegment("HJC-KJC", 422.2, 0.1416, 0.4095, 0.329, 0.329, 0.149),
        "shank": LevaSegment("KJC-LMAL", 434.0, 0.0433, 0.4459, 0.255, 0.249, 0.103),
        "foot": LevaSegment("HEEL-TTIP", 258.1, 0.0137, 0.4415, 0.257, 0.245, 0.124),
    },
    "female": {
        "head": LevaSegment("VERT-CERV", 243.7, 0.0668, 0.4841, 0.271, 0.295, 0.261),
        "trunk": LevaSegment("MSHO-MIDH", 497.9, 0.4257, 0.3782, 0.379, 0.361, 0.182),
        "upper_arm": LevaSegment("SJC-EJC", 275.1, 0.0255, 0.5754, 0.278, 0.260, 0.148),
        "forearm": LevaSegment("EJC-WJC", 264.3, 0.0138, 0.4559, 0.261, 0.257, 0.094),
        "hand": LevaSegment("WJC-MET3", 78.0, 0.0056, 0.7474, 0.531, 0.454, 0.335),
        "thigh": LevaSegment("HJC-KJC", 368.5, 0.1478, 0.3612, 0.369, 0.364, 0.162),
        "shank": LevaSegment("KJC-LMAL", 432.3, 0.0481, 0.4416, 0.271, 0.267, 0.093),
        "foot": LevaSegment("HEEL-TTIP", 228.3, 0.0129, 0.4014, 0.299, 0.279, 0.139),
    },
}
"""de Leva (1996) Table 4; the trunk and head rows are its alternative
definitions (mid-shoulder to mid-hip; vertex to C7)."""

# Distance from the mid-shoulder point up to C7 along the trunk axis: the
# difference of de Leva's "CERV-MIDH" (603.3 / 614.8 mm) and "MSHO-MIDH" trunk
# lengths, both from Table 4.
_CERV_ABOVE_MSHO_MM = {"male": 603.3 - 515.5, "female": 614.8 - 497.9}


def _part(mass_kg: float, scale: float, row: LevaSegment, *, n: int = 1):
    """Mass (kg), length (m), CoM from proximal end (m), own inertia (kg m^2)."""
    m = n * row.mass * mass_kg
    L = row.length_mm * 1e-3 * scale
    return m, L, row.com * L, m * (row.r_trans * L) ** 2


def body_from_subject(mass_kg: float, height_m: float, sex: str) -> Body:
    """Segment parameters of the three-link body from a subject's mass, height and sex.

    Parameters
    ----------
    mass_kg : float
        Body mass (kg), > 0.
    height_m : float
        Stature (m), > 0; scales de Leva's reference segment lengths.
    sex : {"male", "female"}

    Returns
    -------
    Body
        Shank and thigh with both legs lumped; torso = head + trunk + both arms.
        ``com_m`` is measured from each segment's lower joint (ankle, knee, hip),
        so the shank's and thigh's de Leva CoM fractions (from the proximal
        joint) are mirrored.
    """
    table = DE_LEVA_1996[sex]
    scale = height_m * 1e3 / REFERENCE_STATURE_MM[sex]

    m_s, L_s, c_s, I_s = _part(mass_kg, scale, table["shank"], n=2)
    shank = Segment(m_s, L_s, L_s - c_s, I_s)
    m_t, L_t, c_t, I_t = _part(mass_kg, scale, table["thigh"], n=2)
    thigh = Segment(m_t, L_t, L_t - c_t, I_t)

    # torso parts: (mass, CoM distance from the hip along the torso axis, own inertia)
    m_tr, L_tr, c_tr, I_tr = _part(mass_kg, scale, table["trunk"])
    parts = [(m_tr, L_tr - c_tr, I_tr)]          # trunk: CoM fraction is from the shoulder
    m_h, L_h, c_h, I_h = _part(mass_kg, scale, table["head"])
    cerv = L_tr + _CERV_ABOVE_MSHO_MM[sex] * 1e-3 * scale
    parts.append((m_h, cerv + (L_h - c_h), I_h))  # head: from the vertex down to C7
    along = L_tr                                   # arms hang from the shoulder towards the hip
    for name in ("upper_arm", "forearm", "hand"):
        m_a, L_a, c_a, I_a = _part(mass_kg, scale, table[name], n=2)
        parts.append((m_a, along - c_a, I_a))
        along -= L_a
    m_T = sum(p[0] for p in parts)
    com_T = sum(p[0] * p[1] for p in parts) / m_T
    I_T = sum(p[2] + p[0] * (p[1] - com_T) ** 2 for p in parts)
    torso = Segment(m_T, L_tr, com_T, I_T)
    return Body(shank, thigh, torso)


def feet_mass(mass_kg: float, sex: str) -> float:
    """Mass of both feet (kg), de Leva (1996) Table 4: not part of the three
    links, but weighing on a force plate under them."""
    return 2 * DE_LEVA_1996[sex]["foot"].mass * mass_kg
