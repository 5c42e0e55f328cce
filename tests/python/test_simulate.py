"""impactobs.simulate against `impactobs simulate --out X.npy` on the same
inputs: every column bit for bit (t, q, u, g, p), both schemes, with the
CLI's sine force evaluated where each scheme evaluates forces."""

import math

import numpy as np
import pytest

from pyharness import MODELS, cli, io  # noqa: F401 (fixtures)


def stacked(r):
    return np.column_stack([r["t"], r["q"], r["u"], r["gaps"], r["impulses"]])


def sine_rows(steps, dt, amp, hz, shift, s):
    # The CLI's expression: f[0] = 0 + amp·sin(2π·hz·t), t = (k−1)·dt + shift.
    f = np.zeros((steps, s))
    for k in range(1, steps + 1):
        t = (k - 1) * dt + shift
        f[k - 1, 0] = 0.0 + amp * math.sin(2.0 * math.pi * hz * t)
    return f


@pytest.mark.parametrize("scheme", ["paoli-schatzman", "moreau"])
def test_simulate_equals_cli_npy_bit_for_bit(io, tmp_path, scheme):
    model_file = MODELS / "two-mass.toml"
    dt, steps = 1e-4, 20000  # 2 s with impacts (§6.5's excitation)
    x0 = [0.0, -1e-4, 1.0, 2.0]
    out = tmp_path / "run.npy"
    cli("simulate", "--model", model_file, "--scheme", scheme, "--dt", dt, "--steps", steps,
        "--x0", ",".join(map(repr, x0)), "--force-sine", "10,5.25", "--out", out)
    ref = np.load(out)
    model = io.Model.from_file(model_file)
    shift = 0.5 * dt if scheme == "moreau" else 0.0
    r = io.simulate(model, dt, steps, x0=np.array(x0), force=sine_rows(steps, dt, 10.0, 5.25, shift, 1), scheme=scheme)
    got = stacked(r)
    assert got.shape == ref.shape == (steps + 1, 1 + 2 * 2 + 2 * 1)
    assert (r["impulses"] > 0).sum() > 10, "the run must contain impacts"
    assert np.array_equal(got.view(np.uint64), ref.view(np.uint64))


def test_constant_force_friction_and_every(io, tmp_path):
    """The default oscillator (a stop and two friction contacts), constant
    input, every 7th row."""
    dt, steps, every = 5e-5, 30000, 7
    out = tmp_path / "osc.npy"
    cli("simulate", "--dt", dt, "--steps", steps, "--x0", "0.001,-0.004,0.3,0.8",
        "--force-const", "-3.5", "--every", every, "--out", out)
    ref = np.load(out)
    r = io.simulate(io.Model.thesis_oscillator(), dt, steps, x0=[0.001, -0.004, 0.3, 0.8], force=[-3.5], every=every)
    assert np.array_equal(stacked(r).view(np.uint64), ref.view(np.uint64))
    assert r["t"].shape == (steps // every + 1,)


def test_rows_are_the_scheme_state(io):
    """Row 0 is x0 with zero percussion; gaps are Wᵀq + offset (5.3)."""
    m = io.Model.from_file(MODELS / "two-mass.toml")
    r = io.simulate(m, 1e-4, 3000, x0=[0.0, -1e-4, 1.0, 2.0])
    assert np.array_equal(r["q"][0], [0.0, -1e-4]) and np.array_equal(r["u"][0], [1.0, 2.0])
    assert np.all(r["impulses"][0] == 0)
    assert np.allclose(r["gaps"], r["q"] @ m.w + m.offsets, rtol=0, atol=1e-15)


def test_divergence_and_failures_are_runtime_errors(io):
    m = io.Model.from_file(MODELS / "two-mass.toml")
    with pytest.raises(RuntimeError, match="diverged|step 1 "):
        io.simulate(m, 1e-4, 100, force=[1e200])
