"""Bad input gets a Python exception with the core's message (the one the
CLI prints), never a crash: model files (a directory, bad fields), array
shapes, dtypes, non-contiguous arrays, NaN, overflow."""

import subprocess
import sys

import numpy as np
import pytest

from pyharness import MODELS, cli, io  # noqa: F401 (fixtures)

DT = 1e-3


def test_a_model_file_that_is_a_directory(io, tmp_path):
    r = cli("simulate", "--model", tmp_path, "--dt", "1e-3", "--steps", "1", "--out", tmp_path / "x.csv", check=False)
    assert r.returncode != 0
    with pytest.raises(ValueError) as e:
        io.Model.from_file(tmp_path)
    assert "it is a directory" in str(e.value)
    assert str(e.value) in r.stderr


def test_bad_model_fields_name_the_field_and_line(io, tmp_path):
    text = (MODELS / "two-mass.toml").read_text().replace("restitution = 0.8", "restitution = 1.5")
    assert "1.5" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = cli("design", "--model", bad, "--observer", "passivity", "--dt", "1e-3", check=False)
    with pytest.raises(ValueError) as e:
        io.Model.from_file(bad)
    assert "constraint[1].restitution" in str(e.value) and "(line " in str(e.value)
    assert str(e.value) in r.stderr
    with pytest.raises(ValueError, match=r"constraint\[1\]\.restitution"):
        io.Model.from_toml(text)
    with pytest.raises(ValueError):
        io.Model.from_toml("not = [toml")


@pytest.fixture
def obs(io):
    return io.Observer(io.Model.thesis_oscillator(), "tanwani-full", DT)


def test_wrong_shapes(io, obs):
    with pytest.raises(ValueError, match=r"y must have shape \(N, p\) = \(N, 2\), got shape \[5, 3\]"):
        obs.run(np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"f must have shape \(N, s\) = \(5, 1\)"):
        obs.run(np.zeros((5, 2)), np.zeros((4, 1)))
    with pytest.raises(ValueError, match="contact must have shape"):
        obs.run(np.zeros((5, 2)), np.zeros((5, 1)), np.zeros((5, 2), dtype=bool))
    with pytest.raises(ValueError, match="y must have shape"):
        obs.run(np.zeros(10))
    with pytest.raises(ValueError, match=r"y must have shape \(2,\)"):
        obs.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"x0 must have shape \(4,\)"):
        io.simulate(io.Model.thesis_oscillator(), 1e-3, 10, x0=[0.0])
    with pytest.raises(ValueError, match=r"force must have shape \(steps, s\) = \(10, 1\)"):
        io.simulate(io.Model.thesis_oscillator(), 1e-3, 10, force=np.zeros((9, 1)))
    assert obs.samples == 0  # nothing was taken


def test_wrong_dtypes(io, obs):
    with pytest.raises(TypeError, match="y must have dtype float64, not int64"):
        obs.run(np.zeros((5, 2), dtype=np.int64))
    with pytest.raises(TypeError, match="y must have dtype float64, not float32"):
        obs.run(np.zeros((5, 2), dtype=np.float32))
    with pytest.raises(TypeError, match="contact must have dtype bool"):
        obs.run(np.zeros((5, 2)), None, np.zeros((5, 1)))
    with pytest.raises(TypeError, match="y must be a numpy array of float64"):
        obs.run([[0.0, 0.0]])
    with pytest.raises(TypeError, match="must have dtype float64"):
        obs.run(np.zeros((5, 2), dtype=">f8"))


def test_non_contiguous_arrays(io, obs):
    big = np.zeros((10, 4))
    with pytest.raises(ValueError, match="y must be C-contiguous"):
        obs.run(big[:, ::2])
    with pytest.raises(ValueError, match="C-contiguous"):
        obs.run(np.asfortranarray(np.zeros((5, 2))))
    with pytest.raises(ValueError, match="force must be C-contiguous"):
        io.simulate(io.Model.thesis_oscillator(), 1e-3, 5, force=np.zeros((5, 2))[:, :1])


def test_nan_gets_the_core_message_and_names_the_row(io, obs):
    y = np.zeros((8, 2))
    y[5, 1] = np.nan
    with pytest.raises(ValueError) as e:
        obs.run(y, np.zeros((8, 1)))
    # The core's message (observer::check_sample), and the row it is in.
    assert "bad sample: non-finite number in y or f" in str(e.value) and "row 5" in str(e.value)
    assert obs.samples == 5
    with pytest.raises(ValueError, match="non-finite"):
        obs.step([np.inf, 0.0])
    with pytest.raises(ValueError, match="x0 has a non-finite number"):
        io.simulate(io.Model.thesis_oscillator(), 1e-3, 5, x0=[0, 0, np.nan, 0])
    with pytest.raises(ValueError, match="force has a non-finite number"):
        io.simulate(io.Model.thesis_oscillator(), 1e-3, 5, force=np.full((5, 1), np.nan))


def test_overflow_is_an_exception(io):
    """Finite measurements far too large overflow the observer (as in the FMU's tests)."""
    o = io.Observer(io.Model.thesis_oscillator(), "tanwani-full", DT)
    with pytest.raises((RuntimeError, ValueError), match="non-finite|numerics"):
        o.run(np.full((50, 2), 1e308), np.zeros((50, 1)))


def test_bad_arguments(io):
    m = io.Model.thesis_oscillator()
    with pytest.raises(ValueError, match="kind must be one of"):
        io.Observer(m, "kalman", DT)
    with pytest.raises(ValueError, match="dt must be positive"):
        io.Observer(m, "simulation", -1.0)
    with pytest.raises(ValueError, match="scheme must be"):
        io.simulate(m, 1e-3, 5, scheme="euler")
    with pytest.raises(ValueError, match="unknown gain"):
        io.Observer(m, "tanwani-full", DT, gains={"K": 1.0})
    with pytest.raises(ValueError, match="observer configuration"):
        io.Observer(m, "tanwani-full", DT, gains={"L1": np.zeros((3, 3))})
    with pytest.raises(ValueError):
        io.Observer(io.Model.from_file(MODELS / "two-mass-case2.toml"), "passivity", DT)
    with pytest.raises(ValueError, match="state"):
        io.Observer(m, "simulation", DT).set_state(b"garbage")


def test_no_crash_in_a_fresh_interpreter():
    """The same abuse in a child process: it must end with exceptions, not a signal."""
    code = (
        "import impactobs as io, numpy as np\n"
        "o = io.Observer(io.Model.thesis_oscillator(), 'baumann-leine', 1e-3)\n"
        "bad = [np.zeros((3, 2))[:, ::-1], np.zeros((0, 2)), np.zeros((3, 2, 1)), 'y', None, np.zeros((3, 2), dtype=complex)]\n"
        "n = 0\n"
        "for b in bad:\n"
        "    try:\n"
        "        o.run(b)\n"
        "    except (TypeError, ValueError):\n"
        "        n += 1\n"
        "print(n)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    # The empty (0, 2) array is valid: no samples, no estimates.
    assert r.stdout.strip() == "5"
