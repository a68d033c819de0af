"""Reading measurements (below the estimator): trial folders, trial.toml,
CSV files, lab recordings (C3D, TRC, MOT/STO), CAN logs and videos.

Every malformed input raises :class:`seatforce.errors.TrialError` with one
line naming the file, the row or key and the problem; the command line turns
it into exit status 2.  Nothing here imports the kinematics, the estimator or
the results.
"""
