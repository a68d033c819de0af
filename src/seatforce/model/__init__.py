"""The seated three-link model of seed 000 (MODEL.md section 1).

Pure numerical functions: no files, no printing, no plotting.
"""
from .body import Body, Chair, Segment
from .anthropometry import body_from_subject
from .chain import ChainState, chain_state, dependent_angles, independent_from_angle, closure_gaps
from .dynamics import equations_of_motion, friction_ratio_paper, friction_ratio_slip, V_SLIP

__all__ = ["Body", "Chair", "Segment", "body_from_subject", "ChainState", "chain_state",
           "dependent_angles", "independent_from_angle", "closure_gaps",
           "equations_of_motion", "friction_ratio_paper", "friction_ratio_slip", "V_SLIP"]
