"""impactobs.design against `impactobs design --json` on the same model and
options: the whole report equal (floats exactly: both sides parse the
CLI's shortest round-trip text), and the gains arrays equal its lists."""

import json

import numpy as np
import pytest

from pyharness import MODELS, cli, io  # noqa: F401 (fixtures)

CASES = [
    # §6.5 case I: basic LMI (6.41) feasible.
    ("two-mass.toml", "passivity", 1e-3, "small-gains", {}),
    # §6.5 case II: basic infeasible, extended (6.42)–(6.45) feasible.
    ("two-mass-case2.toml", "passivity", 1e-3, "small-gains", {}),
    ("two-mass-case2.toml", "extended-passivity", 1e-3, "feasibility", {}),
    # Kalman gains with their own noise levels (certified or not: reported).
    ("two-mass.toml", "passivity", 1e-3, "kalman", {"sigma_y": 1e-5, "sigma_f": 0.1, "model_error": 0.5}),
]


@pytest.mark.parametrize("model,observer,dt,objective,noise", CASES)
def test_design_equals_cli_json(io, model, observer, dt, objective, noise):
    flags = []
    for k, v in noise.items():
        flags += ["--" + k.replace("_", "-"), repr(v)]
    ref = json.loads(cli("design", "--model", MODELS / model, "--observer", observer, "--dt", dt,
                         "--objective", objective, *flags, "--json").stdout)
    d = io.design(io.Model.from_file(MODELS / model), observer, dt, objective=objective, **noise)
    assert d.report == ref
    assert d.feasible == ref["feasible"] and d.certified == ref["certified"]
    if ref["gains"] is None:
        assert d.gains == {} and d.P is None
        return
    names = ["L1", "L2"] + (["L3", "L4", "L5", "L6"] if observer == "extended-passivity" else [])
    assert sorted(d.gains) == sorted(names)
    for name in names:
        assert np.array_equal(d.gains[name], np.array(ref["gains"][name]))
    if ref["certified"]:
        assert np.array_equal(d.P, np.array(ref["gains"]["P"]))
    assert d.mu == ref["mu"]


def test_design_gains_drive_the_observer(io):
    """A Design given to Observer runs with exactly its gains: the same
    estimates as the gains passed as a dict, and certified (P of (6.40))."""
    model = io.Model.from_file(MODELS / "two-mass.toml")
    d = io.design(model, "passivity", 1e-3)
    y = np.tile([0.0, -1e-4], (50, 1))
    a = io.Observer(model, "passivity", 1e-3, gains=d).run(y, np.zeros((50, 1)))
    g = dict(d.gains, P=d.P, mu=d.mu)
    b = io.Observer(model, "passivity", 1e-3, gains=g).run(y, np.zeros((50, 1)))
    assert np.array_equal(a["x_hat"], b["x_hat"])
    assert io.Observer(model, "passivity", 1e-3, gains=d).certified is True


def test_design_refusals_carry_the_cli_message(io):
    """Errors are exceptions with the message the CLI prints."""
    model = io.Model.from_file(MODELS / "two-mass.toml")
    r = cli("design", "--model", MODELS / "two-mass.toml", "--observer", "passivity", "--dt", "1e-310", check=False)
    assert r.returncode != 0
    with pytest.raises(ValueError) as e:
        io.design(model, "passivity", 1e-310)
    assert str(e.value) in r.stderr
    with pytest.raises(ValueError, match="passivity or extended-passivity"):
        io.design(model, "tanwani-full", 1e-3)
    with pytest.raises(ValueError, match="objective must be one of"):
        io.design(model, "passivity", 1e-3, objective="best")
