"""Live windowed identification on the rig (core: the session's logic; camera:
the camera process; page: the operator's page; session: the processes tied
together), and replay of recorded CAN logs."""

DEFAULT_LAG = 4
"""Frames of fixed lag of the live smoother (``LiveOptions.lag``, ``live --lag``): on the benchmark's
recordings 4 frames give the accuracy of 6 (nRMSE 0.009) at 33 ms less delay at 60 fps; 2 and 0 cost
accuracy (0.015, 0.031).  Here, not in ``core``, so that the command line's parser needs no import."""
