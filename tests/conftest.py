import os
from pathlib import Path

# The tests run beside other work on a few cores, where BLAS threads only wait on one
# another (smoothing the 78 samples of sample_sts: 20 s with OpenBLAS's threads on the
# loaded 2-core machine, 0.4 s with one).  Set before numpy loads, so that notebooks and
# command-line subprocesses inherit it; threadpoolctl covers a numpy loaded already.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

_BLAS_LIMIT = threadpool_limits(limits=int(os.environ["OPENBLAS_NUM_THREADS"]), user_api="blas")

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SEATFORCE_SHARED", ROOT.parent / "shared"))
SAMPLES = SHARED / "samples"


def sample(name: str) -> Path:
    p = SAMPLES / name
    if not p.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"public sample {name} not found at {p} (CI must have shared/ beside the clone)")
        pytest.skip(f"public sample {name} not found at {p}")
    return p


def read_truth(path) -> dict:
    r = np.genfromtxt(path, delimiter=",", names=True)
    return {k: r[k] for k in r.dtype.names}


@pytest.fixture(scope="session")
def raw_trial_dir(tmp_path_factory):
    """A raw trial (video.avi, forceplate.log, trial.toml, truth files) made by the project's
    renderer with sample_raw's settings: 81 frames at 30 fps (LED lit from frame 9), 2400 CAN
    slots with 3 lost and 1 invalid.  Read-only use: copy it to change it."""
    from seatforce.sim import SimOptions
    from seatforce.sim.raw import RawOptions, write_raw_trial
    d = tmp_path_factory.mktemp("raw") / "raw"
    write_raw_trial(SimOptions(kind="thrust", duration=2.4, markers=True), RawOptions(blur_substeps=1), d)
    return d


@pytest.fixture(scope="session")
def sts_trial_dir(tmp_path_factory):
    """A sit-to-stand folder (trial.toml with [segments], angles.csv, truth.csv) made by the project's simulator."""
    from seatforce.sim.sts import write_sts_trial
    d = tmp_path_factory.mktemp("sts") / "sts"
    write_sts_trial(d)
    return d
