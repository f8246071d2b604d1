"""Shared fixtures."""

import os
from pathlib import Path

# one BLAS thread per test process, as the CLI runs (ofpcomp/cli/_app.py sets the same before
# numpy loads): under xdist's two workers on two cores OpenBLAS's own threads spin against each
# other, and the README cell session took 44 s of CPU in a test against 9 s from the shell
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from ofpcomp.model import Geometry  # noqa: E402
from ofpcomp.model import load_robot  # noqa: E402

#: held for the whole session (numpy may have loaded OpenBLAS before this file, through a plugin)
_ONE_BLAS_THREAD = threadpool_limits(limits=1, user_api="blas")

ROOT = Path(__file__).resolve().parents[1]
#: the public sample data held by the repository (each folder has its SOURCES.md and licences)
SAMPLES = ROOT / "samples"
#: the real FARO R-2000iC/165F laser-tracker data set (samples/measurements/.../SOURCES.md)
FARO = SAMPLES / "measurements" / "fanuc_r2000ic165f_faro" / "calibration_dataset.mat"


@pytest.fixture(scope="session")
def robot():
    return load_robot("fanuc_m710ic50")


@pytest.fixture(scope="session")
def samples_dir():
    return SAMPLES


def random_geometry(rng, frames=True):
    """Deviations of realistic size on every DH entry (betas included), random frames."""
    dh = np.empty((5, 6))
    dh[0] = rng.normal(0, 2e-3, 6)
    dh[1] = rng.normal(0, 0.5, 6)
    dh[2] = rng.normal(0, 0.5, 6)
    dh[3] = rng.normal(0, 2e-3, 6)
    dh[4] = rng.normal(0, 2e-3, 6)
    base = np.r_[rng.normal(0, 500, 3), rng.normal(0, 0.5, 3)] if frames else np.zeros(6)
    tool = np.r_[rng.normal(0, 100, 3), rng.normal(0, 0.5, 3)] if frames else np.zeros(6)
    return Geometry(dh, base, tool)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def block_refusals(doc: dict, key: str, folder: Path):
    """A checker for one block ``key`` of a calibration file ``doc`` (parsed JSON):
    ``bad(edit, words)`` writes the file with ``edit(block)`` applied and asserts that loading it
    is an InputError matching ``words`` and naming that file."""
    import json

    from ofpcomp.base import InputError
    from ofpcomp.calibration import load_calibration

    def bad(edit, words):
        d = json.loads(json.dumps(doc))
        edit(d[key])
        p = folder / "bad.json"
        p.write_text(json.dumps(d))
        with pytest.raises(InputError, match=words) as ei:
            load_calibration(p)
        assert ei.value.file == str(p)

    return bad
