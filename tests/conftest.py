import os
from pathlib import Path

import numpy as np
import pytest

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
