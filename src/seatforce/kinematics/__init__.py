"""From measured angles or markers to smoothed angles, rates and accelerations."""
from .measure import angles_from_markers
from .poly import poly_derivatives

__all__ = ["angles_from_markers", "poly_derivatives"]
