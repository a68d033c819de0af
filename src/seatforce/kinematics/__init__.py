"""From measured angles or markers to smoothed angles, rates and accelerations."""
from .poly import poly_derivatives

__all__ = ["poly_derivatives"]
