"""The FMI 3.0 FMUs (`impactobs fmu --fmi-version 3|both`, issue 19): fmpy's
validator and simulate_fmu, the array layout, closed loops equal bit for
bit to the FMI 2.0 FMUs' (the reference: the same instance code behind
other entry points), bad sets, FMU state round trips, and the plant's
early return at impacts."""

import math
import pathlib
import re
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from conftest import bundle
from fmi3harness import Fmu3, closed_loop3
from fmuharness import OBSERVERS, REPO, THREE_DOF_FILE, Fmu, closed_loop, two_mass_force

# Every function of the FMI 3.0 headers (fmpy's copy), all exported.
_HEADER = pathlib.Path(fmpy.__file__).parent / "c-code" / "fmi3FunctionTypes.h"
FMI3_FUNCTIONS = {m + "" for m in re.findall(r"\b(fmi3\w+)TYPE\b", _HEADER.read_text())}
assert len(FMI3_FUNCTIONS) > 70


def _both(tmp, model=None):
    fmus = bundle(tmp, model, extra=["--fmi-version", "both"])
    fmus["observer3"] = pathlib.Path(tmp) / "impactobs_observer_fmi3.fmu"
    fmus["plant3"] = pathlib.Path(tmp) / "impactobs_plant_fmi3.fmu"
    return fmus


@pytest.fixture(scope="module")
def default3(tmp_path_factory):
    return _both(tmp_path_factory.mktemp("fmi3_default"))


@pytest.fixture(scope="module")
def three_dof3(tmp_path_factory):
    return _both(tmp_path_factory.mktemp("fmi3_3dof"), THREE_DOF_FILE)


@pytest.fixture(scope="module")
def two_mass3(tmp_path_factory):
    """§6.5 two-mass example, case I: the deadbeat observer runs on it."""
    return _both(tmp_path_factory.mktemp("fmi3_two_mass"), REPO / "core/models/two-mass.toml")


@pytest.fixture
def make3():
    made = []

    def make(path, **kw):
        f = Fmu3(path, **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.free()


def chapter7_force(t):
    a = 1.0 * (1.0 + 0.3 * math.sin(2.0 * math.pi * t / 40.0))
    return [a * math.sin((17.0 * math.pi + math.sin(0.2 * math.pi * t)) * t)]


def two_input_force(t):
    return [2.0 * math.sin(20.0 * t), math.cos(15.0 * t)]


# Initial states with impacts within the first 0.1 s.
X0 = {
    "default": ({"q0": [1.88e-3, -4.19e-3], "u0": [0.26, 0.87]}, chapter7_force),
    "3dof": ({"q0": [0.0, 0.0, 0.0], "u0": [0.0, 0.3, -0.3]}, two_input_force),
    "two-mass": ({"q0": [0.0, 0.0], "u0": [0.0, 0.5]}, two_mass_force),
}


def scalar_x0(x0):
    return {f"{k}[{i + 1}]": v for k, vs in x0.items() for i, v in enumerate(vs)}


@pytest.mark.parametrize("which", ["default3", "three_dof3"])
@pytest.mark.parametrize("kind", ["plant3", "observer3"])
def test_fmpy_validates_and_simulates_on_defaults(request, which, kind):
    path = str(request.getfixturevalue(which)[kind])
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert md.fmiVersion == "3.0"
    res = fmpy.simulate_fmu(path)
    # fmpy stops at the last output point it can reach (no variable step sizes).
    stop = float(md.defaultExperiment.stopTime)
    assert stop - 0.01 < res["time"][-1] <= stop
    assert len(res) > 100


def test_fmi2_fmus_unchanged_by_fmi3(default_fmus, default3):
    """`--fmi-version both` writes the FMI 2.0 FMUs byte for byte as the
    default run does (XML, GUID, resources); the FMI 3.0 token is that GUID."""
    for kind in ("plant", "observer"):
        with zipfile.ZipFile(default_fmus[kind]) as a, zipfile.ZipFile(default3[kind]) as b:
            for name in a.namelist():
                if not name.startswith("binaries/"):
                    assert a.read(name) == b.read(name), name
        md2 = read_model_description(str(default_fmus[kind]))
        md3 = read_model_description(str(default3[kind + "3"]))
        assert md2.fmiVersion == "2.0" and md3.guid == md2.guid


def test_three_dof_observer_has_arrays_of_the_model_sizes(three_dof3):
    md = read_model_description(str(three_dof3["observer3"]))
    v = {x.name: x for x in md.modelVariables}
    assert not [n for n in v if "[" in n], "no scalar explosion"
    assert len(v) < 60
    by_vr = {x.valueReference: x for x in md.modelVariables}
    size = {x.name: int(x.start) for x in md.modelVariables if x.causality == "structuralParameter"}
    for x in md.modelVariables:
        for d in x.dimensions:
            s = by_vr[d.valueReference]
            assert s.causality == "structuralParameter" and s.type == "UInt64", x.name
    shape = lambda name: [int(by_vr[d.valueReference].start) for d in v[name].dimensions]
    # 3 DOF, 2 constraints, 2 inputs, 3 outputs, 1 friction contact.
    assert (shape("y"), shape("f"), shape("contact"), shape("q_hat"), shape("u_hat")) == ([3], [2], [2], [3], [3])
    assert v["contact"].type == "Boolean" and v["y"].causality == "input" and v["q_hat"].causality == "output"
    assert shape("system.mass") == [3, 3] and shape("measurement.output") == [3, 6] and shape("friction.w") == [1, 3]
    assert shape("passivity.L1") == [6, 3] and shape("passivity.P") == [6, 6]
    assert shape("passivity.L2")[1] == 3 and shape("passivity.L2")[0] in (2, 3)
    assert size["n_dof"] == 3 and v["observer"].type == "Int32"
    assert v["q_hat"].unit == "m" and v["u_hat"].unit == "m/s" and v["system.stiffness"].unit == "N/m"
    # Gains as array parameters with the embedded values as start.
    fmi2 = {x.name: x for x in read_model_description(str(three_dof3["observer"])).modelVariables}
    l1 = [float(s) for s in v["passivity.L1"].start.split()]
    assert l1 == [float(fmi2[f"passivity.L1[{i},{j}]"].start) for i in range(1, 7) for j in range(1, 4)]
    plant = {x.name: x for x in read_model_description(str(three_dof3["plant3"])).modelVariables}
    assert {"q", "u", "gap", "percussion", "contact", "f", "h", "q0", "u0"} <= set(plant)
    assert plant["percussion"].unit == "N.s"


def test_model_structure_lists_outputs_and_initial_unknowns(three_dof3):
    md = read_model_description(str(three_dof3["plant3"]))
    outputs = [x for x in md.modelVariables if x.causality == "output"]
    assert [u.variable.name for u in md.outputs] == [x.name for x in outputs]
    assert [u.variable.name for u in md.initialUnknowns] == [x.name for x in outputs]
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
    assert deps["q"] == ["q0"] and deps["gap"] == ["constraint.offset", "constraint.w", "q0"]
    assert all(u.dependencies == [] for u in md.outputs)


def _run_fmi2(fmus, kind, x0, force, duration, dt=1e-3, substeps=20):
    plant = Fmu(fmus["plant"], name="plant2")
    obs = Fmu(fmus["observer"], name=kind)
    try:
        plant.init(dict(scalar_x0(x0), h=dt / substeps))
        try:
            obs.init({"observer": OBSERVERS[kind], "dt": dt})
        except FMICallException:
            return None
        return closed_loop(plant, [obs], duration, dt, substeps, force)
    finally:
        plant.free()
        obs.free()


KINDS = ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity", "deadbeat"]


@pytest.mark.parametrize("which", ["default", "3dof", "two-mass"])
@pytest.mark.parametrize("kind", KINDS)
def test_closed_loop_equals_the_fmi2_loop_bit_for_bit(make3, default3, three_dof3, two_mass3, which, kind):
    fmus = {"default": default3, "3dof": three_dof3, "two-mass": two_mass3}[which]
    x0, force = X0[which]
    ref = _run_fmi2(fmus, kind, x0, force, 0.3)
    plant, obs = make3(fmus["plant3"], name="plant"), make3(fmus["observer3"], name=kind)
    plant.init(dict(x0, h=1e-3 / 20))
    if ref is None:
        # The FMI 2.0 observer refused this kind (no certified gains): so must FMI 3.0.
        with pytest.raises(FMICallException):
            obs.init({"observer": OBSERVERS[kind], "dt": 1e-3})
        assert obs.errors()
        assert kind == "deadbeat" and which != "two-mass", "every other kind runs on these models"
        return
    obs.init({"observer": OBSERVERS[kind], "dt": 1e-3})
    truth, est = closed_loop3(plant, obs, 0.3, 1e-3, 20, force)
    truth2, (est2,) = ref
    assert truth == truth2
    assert est == est2
    assert not obs.errors() and not plant.errors()
    # There were impacts in the window, and the estimate moved.
    perc = plant.get("percussion")
    assert np.ptp(np.array(truth)[:, 0]) > 0 and len(perc) >= 1


def test_bad_sets_get_fmi3error_a_message_and_change_nothing(make3, three_dof3):
    obs = make3(three_dof3["observer3"])
    vr = {n: v.valueReference for n, v in obs.vars.items()}
    before = {n: obs.get(n) for n in ("y", "q0_hat", "n_dof", "observer")}
    cases = [
        (obs.slave.setFloat64, [vr["y"]], [1.0, 2.0], "hold 3 value"),  # wrong array size
        (obs.slave.setFloat64, [vr["y"], vr["q0_hat"]], [1.0] * 5, "hold 6 value"),
        (obs.slave.setFloat64, [vr["y"]], [1.0, float("nan"), 2.0], "finite"),  # NaN: nothing applied
        (obs.slave.setFloat64, [vr["q0_hat"]], [0.1, float("inf"), 0.0], "not a finite"),
        (obs.slave.setUInt64, [vr["n_dof"]], [4], "structural parameter"),
        (obs.slave.setUInt64, [vr["n_dof"]], [3], "structural parameter"),
        (obs.slave.setFloat64, [vr["n_dof"]], [3.0], "of type UInt64"),
        (obs.slave.setInt32, [vr["observer"]], [9], "observer must be one of"),
    ]
    for fn, vrs, vals, text in cases:
        obs.messages.clear()
        with pytest.raises(FMICallException) as e:
            fn(vrs, vals)
        assert e.value.status == 3
        assert any(text in m[2] for m in obs.errors()), (text, obs.messages)
        assert {n: obs.get(n) for n in before} == before
    obs.init({"observer": OBSERVERS["tanwani-reduced"]})
    # After instantiation: structural parameters and fixed parameters stay.
    for fn, vrs, vals, text in [
        (obs.slave.setUInt64, [vr["n_dof"]], [3], "structural parameter"),
        (obs.slave.setFloat64, [vr["q0_hat"]], [0.1, 0.0, 0.0], "fixed parameter"),
    ]:
        obs.messages.clear()
        with pytest.raises(FMICallException):
            fn(vrs, vals)
        assert any(text in m[2] for m in obs.errors()), obs.messages
    assert obs.get("n_dof") == 3 and obs.get("q0_hat") == [0.0, 0.0, 0.0]
    assert obs.status(obs.slave.enterConfigurationMode) == 3
    # The instance still runs.
    obs.set({"y": [1e-4, 0.0, 0.0]})
    obs.slave.doStep(0.0, 1e-3)
    assert obs.get("y") == [1e-4, 0.0, 0.0]


def test_serialized_state_round_trips_mid_run(make3, default3):
    """Save plant and observer at t = 0.1 s, run to 0.2 s, restore (from the
    serialized bytes, into fresh instances) and run again: the same bits."""
    x0, force = X0["default"]
    kind = "baumann-leine"

    def loop(plant, obs, t0, steps):
        out = []
        for k in range(steps):
            t = t0 + k * 1e-3
            x = plant.get("q") + plant.get("u")
            obs.set({"y": x[:2], "f": force(t), "contact": plant.get("contact")})
            obs.slave.doStep(t, 1e-3)
            plant.set({"f": force(t)})
            plant.slave.doStep(t, 1e-3)
            out.append(obs.get("q_hat") + obs.get("u_hat") + x)
        return out

    plant, obs = make3(default3["plant3"], name="p"), make3(default3["observer3"], name="o")
    plant.init(dict(x0, h=5e-5))
    obs.init({"observer": OBSERVERS[kind]})
    loop(plant, obs, 0.0, 100)
    saved = [f.slave.serializeFMUState(f.slave.getFMUState()) for f in (plant, obs)]
    first = loop(plant, obs, 0.1, 100)
    plant2, obs2 = make3(default3["plant3"], name="p2"), make3(default3["observer3"], name="o2")
    for f, data in zip((plant2, obs2), saved):
        f.slave.setFMUState(f.deserialize(data))
    assert loop(plant2, obs2, 0.1, 100) == first
    assert any(any(r) for r in first)


def test_plant_returns_early_at_impacts(make3, default3):
    """With earlyReturnAllowed the plant stops its doStep at the internal
    step where a contact starts (lastSuccessfulTime on the h grid, contact
    set, a percussion); continuing from there gives, at every regular
    communication point, the bits of the plant without early return."""
    x0, _ = X0["default"]
    f = [0.5]
    early, plain = make3(default3["plant3"], name="early", early_return=True), make3(default3["plant3"], name="plain")
    for p in (early, plain):
        p.init(dict(x0, h=5e-5, f=f))
    H, h = 1e-3, 5e-5
    impacts, t = [], 0.0
    for k in range(1, 201):
        plain.slave.doStep((k - 1) * H, H)
        end = k * H
        while True:
            _, _, returned, last = early.slave.doStep(t, end - t)
            if not returned:
                t = end
                break
            assert last < end and abs(last / h - round(last / h)) < 1e-6
            assert any(early.get("contact")) and max(early.get("percussion")) > 0
            impacts.append(last)
            t = last
        assert early.get("q") + early.get("u") == plain.get("q") + plain.get("u"), k
    assert len(impacts) >= 2, impacts
    # fmpy's simulate_fmu lands output rows at the impacts when allowed.
    res = fmpy.simulate_fmu(str(default3["plant3"]), stop_time=0.2, output_interval=1e-3, early_return_allowed=True,
                            start_values={"q0": x0["q0"], "u0": x0["u0"], "f": f})
    off_grid = [t for t in res["time"] if abs(t / 1e-3 - round(t / 1e-3)) > 1e-6]
    assert off_grid and all(min(abs(t - i) for i in impacts) < 1e-12 for t in off_grid)
