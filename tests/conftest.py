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
