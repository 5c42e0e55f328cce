"""Helpers and fixtures of the `import impactobs` tests (paths, the CLI,
FMU bundles). Test modules import the fixtures they use from here: a
conftest.py in this directory would shadow tests/fmu's for its
`from conftest import ...`.

The module is the wheel `make python-package` builds and installs into the
venv (`make test` does that first); the CLI they compare against is the one
`cargo build --release --workspace` leaves in target/release (or
$IMPACTOBS_BIN), as for the FMU tests.
"""

import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
MODELS = REPO / "core" / "models"
sys.path.insert(0, str(REPO / "tests" / "fmu"))

from fmuharness import impactobs_bin  # noqa: E402


def cli(*args, check=True):
    """Runs the impactobs CLI; returns the CompletedProcess (text)."""
    r = subprocess.run([str(impactobs_bin()), *map(str, args)], capture_output=True, text=True)
    if check:
        assert r.returncode == 0, f"impactobs {' '.join(map(str, args))} failed:\n{r.stderr}"
    return r


def bundle_observer(out_dir, model_file=None):
    """The observer FMU for a model, bundled by the CLI (as tests/fmu/conftest.py)."""
    args = ["fmu", "--out", out_dir]
    if model_file is not None:
        args += ["--model", model_file]
    cli(*args)
    return pathlib.Path(out_dir) / "impactobs_observer.fmu"


@pytest.fixture(scope="session")
def io():
    try:
        import impactobs
    except ImportError as e:  # a clear failure, not a skip: make test installs it
        pytest.fail(f"`import impactobs` failed ({e}): run `make python-package` first")
    return impactobs


@pytest.fixture(scope="session")
def oscillator_fmu(tmp_path_factory):
    return bundle_observer(tmp_path_factory.mktemp("py_fmu_osc"))


@pytest.fixture(scope="session")
def two_mass_fmu(tmp_path_factory):
    return bundle_observer(tmp_path_factory.mktemp("py_fmu_2m"), MODELS / "two-mass.toml")
