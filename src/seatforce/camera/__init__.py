"""Camera: coloured markers and the sync LED in video frames (image arrays in,
positions out; reading video files is in :mod:`seatforce.readers.video`)."""
from .track import MarkerTracker, TrackResult, led_first_lit, to_chair, homography_from_points

__all__ = ["MarkerTracker", "TrackResult", "led_first_lit", "to_chair", "homography_from_points"]
