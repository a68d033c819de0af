"""Live windowed identification on the rig (core: the session's logic; camera:
the camera process; page: the operator's page; session: the processes tied
together), and replay of recorded CAN logs."""
