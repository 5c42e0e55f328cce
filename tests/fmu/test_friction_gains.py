"""A model with friction contacts: the observer FMU embeds the gains
`impactobs design` gives, designed with the friction contacts as LCS
channels (L2, L4, L6 with m + nf rows), certifies them on that LCS at
initialisation, and converges exactly on the plant FMU, as the core's
friction observers do (docs/discrete-friction.md, "Exactness")."""

import json
import subprocess
import zipfile

import pytest

from fmuharness import OBSERVERS, REPO, assert_converges_exactly, closed_loop, instant_reference, impactobs_bin, two_mass_force

MODEL = REPO / "core/models/two-mass-friction.toml"


def design_json(kind, dt):
    cmd = [str(impactobs_bin()), "design", "--model", str(MODEL), "--observer", kind, "--dt", repr(dt), "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


@pytest.mark.parametrize("kind", ["passivity", "extended-passivity"])
def test_embedded_gains_are_the_friction_aware_design(friction_fmus, make_fmu, kind):
    d = design_json(kind, 1e-3)
    assert d["certified"] and d["friction_channels"] == 1
    with zipfile.ZipFile(friction_fmus["observer"]) as z:
        entry = json.loads(z.read("resources/gains.json"))["observers"][kind]
    assert entry["certified"]
    fields = ["L1", "L2", "P"] + (["L3", "L4", "L5", "L6"] if kind == "extended-passivity" else [])
    for f in fields:
        assert entry[f] == d["gains"][f], f
    # m = 1 constraint + nf = 1 friction contact: two channel rows.
    assert len(entry["L2"]) == 2
    # The parameters carry them: passivity.L2[2,k] exists with its start value.
    obs = make_fmu(friction_fmus["observer"])
    prefix = kind.replace("-", "_")
    for f in fields:
        rows = d["gains"][f]
        for i, row in enumerate(rows):
            for j, v in enumerate(row):
                assert float(obs.vars[f"{prefix}.{f}[{i + 1},{j + 1}]"].start) == v, (f, i, j)
    assert f"{prefix}.L2[3,1]" not in obs.vars


@pytest.mark.parametrize("kind", ["passivity", "extended-passivity"])
def test_friction_observers_converge_exactly_in_closed_loop(friction_fmus, make_fmu, kind):
    """Plant and observer on the same 1 ms Paoli–Schatzman grid, noise-free:
    with the friction channels in the observer's LCS the error dynamics are
    exact, so the estimate reaches the plant state to round-off."""
    dt = 1e-3
    plant = make_fmu(friction_fmus["plant"], name="plant")
    obs = make_fmu(friction_fmus["observer"], name=kind, logging_on=True)
    plant.init({"h": dt, "q0[1]": 0.01})
    obs.init({"observer": OBSERVERS[kind], "dt": dt})
    assert not obs.log.errors(), obs.log.errors()
    truth, (est,) = closed_loop(plant, [obs], 3.0, dt, 1, two_mass_force)
    assert_converges_exactly(truth, est, dt, 2, instant_reference(obs, kind, dt, two_mass_force))
    assert any("gains certified" in m for _, _, m in obs.log.messages), obs.log.messages
