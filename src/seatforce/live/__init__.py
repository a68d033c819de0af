"""Live windowed identification on the rig, and replay of recorded CAN logs."""
