"""Shared fixtures for the fmpy-driven FMU tests.

The FMUs are bundled once per session by the `impactobs fmu` CLI; build it
and the FMU library first (`make build` does):

    cargo build --release --workspace

The CLI is found at $IMPACTOBS_BIN, else $CARGO_TARGET_DIR/release/impactobs,
else <repo>/target/release/impactobs; it finds the library itself (in the
same target/release/).
"""

import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))

from fmuharness import OBSERVERS, THREE_DOF_FILE, REPO, Fmu, impactobs_bin  # noqa: E402



def bundle(out_dir, model_file=None, extra=()):
    out_dir = pathlib.Path(out_dir)
    cmd = [str(impactobs_bin()), "fmu", "--out", str(out_dir)]
    if model_file is not None:
        cmd += ["--model", str(model_file)]
    cmd += list(extra)
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, f"{' '.join(cmd)} failed:\n{r.stdout}\n{r.stderr}"
    OBSERVERS.load(out_dir / "impactobs_observer.fmu")
    return {
        "observer": out_dir / "impactobs_observer.fmu",
        "plant": out_dir / "impactobs_plant.fmu",
        "log": r.stdout,
    }


@pytest.fixture(scope="session")
def default_fmus(tmp_path_factory):
    """Both FMUs for the embedded chapter-7 oscillator."""
    return bundle(tmp_path_factory.mktemp("fmu_default"))


@pytest.fixture(scope="session")
def three_dof_fmus(tmp_path_factory):
    return bundle(tmp_path_factory.mktemp("fmu_3dof"), THREE_DOF_FILE)


@pytest.fixture(scope="session")
def two_mass_fmus(tmp_path_factory):
    """§6.5 two-mass example, case I (y = q)."""
    return bundle(tmp_path_factory.mktemp("fmu_two_mass"), REPO / "core/models/two-mass.toml")


@pytest.fixture(scope="session")
def friction_fmus(tmp_path_factory):
    """§6.5 two-mass example with a Coulomb contact on mass 1 (y = q); the
    seed's small-gains objective named, so the gains are certified ones
    (the default is Kalman gains, test_kalman_gains.py)."""
    return bundle(tmp_path_factory.mktemp("fmu_friction"), REPO / "core/models/two-mass-friction.toml", ["--objective", "small-gains"])


@pytest.fixture(scope="session")
def case2_fmus(tmp_path_factory):
    """§6.5 two-mass example, case II (y = q1 only), with the seed's
    small-gains objective named (§6.5: the basic LMI is infeasible there)."""
    return bundle(tmp_path_factory.mktemp("fmu_case2"), REPO / "core/models/two-mass-case2.toml", ["--objective", "small-gains"])


@pytest.fixture
def make_fmu():
    """Factory for instances; frees whatever a test leaves behind."""
    made = []

    def make(path, **kw):
        f = Fmu(path, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.free()
