"""Static checks of the bundled FMUs: fmpy's validator, the exported
symbols, the shared library's dependencies, the variable contract of
DESIGN.md, and what fmi2Instantiate refuses."""

import pathlib
import shutil
import subprocess
import tempfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmuharness import OBSERVERS, Fmu, extracted

FMI2_CS_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
    "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
    "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
    "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}
assert len(FMI2_CS_FUNCTIONS) == 34

# glibc (libc, libm, libpthread, libdl and its dynamic loader) and libgcc_s.
C_RUNTIME = {"libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "libgcc_s.so.1", "ld-linux-x86-64.so.2"}


def library(fmu_path):
    md = read_model_description(str(fmu_path))
    return pathlib.Path(extracted(fmu_path)) / "binaries" / "linux64" / (md.coSimulation.modelIdentifier + ".so")


@pytest.mark.parametrize("which", ["default_fmus", "three_dof_fmus"])
@pytest.mark.parametrize("kind", ["plant", "observer"])
def test_fmpy_validation_finds_no_problems(request, which, kind):
    fmus = request.getfixturevalue(which)
    assert validate_fmu(str(fmus[kind])) == []


@pytest.mark.parametrize("kind", ["plant", "observer"])
def test_exports_exactly_the_34_fmi2_functions(default_fmus, kind):
    """... and, for the FMI 3.0 FMUs that share the library, every function
    of fmpy's copy of fmi3FunctionTypes.h (test_fmi3.py), nothing else."""
    from test_fmi3 import FMI3_FUNCTIONS

    out = subprocess.run(["nm", "-D", "--defined-only", str(library(default_fmus[kind]))], capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in out.splitlines() if line.split() and line.split()[1] in "TtWw"}
    assert {e for e in exported if e.startswith("fmi2")} == FMI2_CS_FUNCTIONS
    assert {e for e in exported if not e.startswith("fmi2")} == FMI3_FUNCTIONS


@pytest.mark.parametrize("kind", ["plant", "observer"])
def test_needs_nothing_beyond_the_c_runtime(default_fmus, kind):
    lib = library(default_fmus[kind])
    dyn = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    needed = {line.split("[")[1].split("]")[0] for line in dyn.splitlines() if "(NEEDED)" in line}
    assert needed and needed <= C_RUNTIME, needed
    ldd = subprocess.run(["ldd", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "not found" not in ldd, ldd


def names(md):
    return {v.name: v for v in md.modelVariables}


def test_three_dof_variables_follow_the_contract(three_dof_fmus):
    """n = 3 DOF, m = 2 constraints, s = 2 inputs, p = 3 outputs, 1 friction contact."""
    plant = names(read_model_description(str(three_dof_fmus["plant"])))
    for name, causality, type_ in (
        [(f"f[{k}]", "input", "Real") for k in (1, 2)]
        + [(f"{v}[{i}]", "output", "Real") for v in ("q", "u") for i in (1, 2, 3)]
        + [(f"{v}[{j}]", "output", "Real") for v in ("gap", "percussion") for j in (1, 2)]
        + [(f"contact[{j}]", "output", "Boolean") for j in (1, 2)]
        + [("h", "parameter", "Real")]
        + [(f"{v}[{i}]", "parameter", "Real") for v in ("q0", "u0") for i in (1, 2, 3)]
        + [("system.mass[3,3]", "parameter", "Real"), ("constraint[2].restitution", "parameter", "Real"),
           ("friction[1].mu", "parameter", "Real"), ("system.force_input[3,2]", "parameter", "Real")]
    ):
        assert plant[name].causality == causality and plant[name].type == type_, name
    assert "f[3]" not in plant and "q[4]" not in plant and "contact[3]" not in plant
    assert float(plant["constraint[1].offset"].start) == 0.002
    assert float(plant["system.mass[1,2]"].start) == 0.1

    obs = names(read_model_description(str(three_dof_fmus["observer"])))
    for name, causality, type_ in (
        [(f"y[{k}]", "input", "Real") for k in (1, 2, 3)]
        + [(f"f[{k}]", "input", "Real") for k in (1, 2)]
        + [(f"contact[{j}]", "input", "Boolean") for j in (1, 2)]
        + [(f"{v}[{i}]", "output", "Real") for v in ("q_hat", "u_hat") for i in (1, 2, 3)]
        + [("estimate_time", "output", "Real"), ("observer", "parameter", "Integer"), ("dt", "parameter", "Real")]
        + [(f"{v}[{i}]", "parameter", "Real") for v in ("q0_hat", "u0_hat") for i in (1, 2, 3)]
        + [("passivity.L1[6,3]", "parameter", "Real"), ("passivity.L2[2,3]", "parameter", "Real"),
           ("passivity.P[6,6]", "parameter", "Real"), ("extended_passivity.L6[2,3]", "parameter", "Real"),
           ("tanwani_reduced.L", "parameter", "Real"), ("tanwani_full.L2[3,3]", "parameter", "Real"),
           ("measurement.output[3,6]", "parameter", "Real")]
    ):
        assert obs[name].causality == causality and obs[name].type == type_, name


def test_model_structure_matches_initial_outputs(make_fmu, three_dof_fmus):
    """InitialUnknowns say the plant's q, u, gap start from q0, u0 and the
    constraint parameters and the observer's estimate from q0_hat, u0_hat:
    check it by setting those in initialization mode and reading outputs."""
    plant = make_fmu(three_dof_fmus["plant"])
    md = plant.md
    deps = {md.modelVariables.index(u.variable): [md.modelVariables.index(d) for d in u.dependencies] for u in md.initialUnknowns}
    q_idx = md.modelVariables.index(plant.vars["q[2]"])
    assert [md.modelVariables[i].name for i in deps[q_idx]] == ["q0[2]"]
    gap_deps = {md.modelVariables[i].name for i in deps[md.modelVariables.index(plant.vars["gap[2]"])]}
    assert gap_deps == {"q0[1]", "q0[2]", "q0[3]", "constraint[2].w[1]", "constraint[2].w[2]", "constraint[2].w[3]", "constraint[2].offset"}
    assert all(u.dependencies == [] for u in md.outputs)  # no direct feedthrough
    plant.slave.setupExperiment(startTime=0.0)
    plant.slave.enterInitializationMode()
    plant.set({"q0[1]": 0.001, "q0[2]": -0.004, "q0[3]": 0.002, "u0[2]": 0.5, "constraint[2].offset": 0.01})
    assert plant.get(["q[1]", "q[2]", "q[3]", "u[2]"]) == [0.001, -0.004, 0.002, 0.5]
    # gap = w·q + offset with w2 = (0, 0, 1) and w1 = (0, -1, 0), offset1 = 0.002
    assert plant.get(["gap[1]", "gap[2]"]) == [0.004 + 0.002, 0.002 + 0.01]
    plant.slave.exitInitializationMode()
    assert plant.get(["q[1]", "q[2]", "q[3]", "u[2]"]) == [0.001, -0.004, 0.002, 0.5]

    # All seven kinds, numbered 0..6: a description the regex half-read
    # would otherwise shrink this loop silently.
    assert sorted(OBSERVERS.values()) == list(range(7)), dict(OBSERVERS)
    for kind in OBSERVERS.values():
        obs = make_fmu(three_dof_fmus["observer"])
        obs.slave.setupExperiment(startTime=0.25)
        obs.slave.enterInitializationMode()
        obs.set({"observer": kind, "q0_hat[3]": 0.003, "u0_hat[1]": -0.2})
        before = obs.get(["q_hat[3]", "u_hat[1]", "estimate_time"])
        assert before == [0.003, -0.2, 0.25]
        if obs.status(obs.slave.exitInitializationMode) == 0:
            # What the built observer reports agrees with what init mode said.
            assert obs.get(["q_hat[3]", "u_hat[1]", "estimate_time"]) == before, kind


def test_instantiate_refuses_wrong_guid_type_and_resources(default_fmus):
    f = Fmu(default_fmus["observer"], instantiate=False)
    kind_cs, kind_me = 1, 0

    def inst(guid, kind=kind_cs, resources=None):
        loc = (resources or pathlib.Path(f.unzip, "resources").as_uri()).encode()
        try:
            c = f.slave.fmi2Instantiate(b"x", kind, guid.encode(), loc, f.log.callbacks, 0, 0)
        except Exception:
            c = None
        if c:
            f.slave.fmi2FreeInstance(c)
        return c

    assert inst(f.md.guid) is not None
    f.log.clear()
    assert inst("{00000000-0000-0000-0000-000000000000}") is None
    assert "GUID mismatch" in f.log.errors()[-1][2]
    assert inst(f.md.guid, kind=kind_me) is None
    assert "Co-Simulation only" in f.log.errors()[-1][2]
    # Resources that differ from the ones the GUID was made for.
    tampered = pathlib.Path(tempfile.mkdtemp()) / "resources"
    shutil.copytree(pathlib.Path(f.unzip, "resources"), tampered)
    (tampered / "model.toml").write_text((tampered / "model.toml").read_text().replace("0.056", "0.06"))
    assert inst(f.md.guid, resources=tampered.as_uri()) is None
    assert "GUID mismatch" in f.log.errors()[-1][2]
    assert inst(f.md.guid, resources=pathlib.Path("/nonexistent/resources").as_uri()) is None
    assert "cannot read" in f.log.errors()[-1][2]
    assert inst(f.md.guid, resources="http://example.invalid/resources") is None
    assert "file: URI" in f.log.errors()[-1][2]


def xml_root(fmu_path):
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu_path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_default_experiment_and_declared_capabilities(default_fmus):
    """What FMI Library based importers (PyFMI, libcosim, FMUComplianceChecker)
    read: a full DefaultExperiment whose stopTime/500 is a multiple of both
    internal steps, and no claim of arbitrary variable step sizes."""
    for kind, step in (("plant", 5e-5), ("observer", 1e-3)):
        root = xml_root(default_fmus[kind])
        de = root.find("DefaultExperiment").attrib
        assert float(de["startTime"]) == 0.0 and float(de["stepSize"]) == step
        stop = float(de["stopTime"])
        assert stop > 0 and float(de["tolerance"]) > 0
        ratio = stop / 500 / step
        assert abs(ratio - round(ratio)) < 1e-9 * ratio
        assert root.find("CoSimulation").attrib["canHandleVariableCommunicationStepSize"] == "false"


def test_output_dependencies_are_declared_and_true(make_fmu, default_fmus):
    """Every output has an explicit, empty dependency list: at a communication
    point no output depends on the inputs set there (FMI 2.0: Outputs
    dependencies are "at Communication Points"). Checked by behaviour: new
    inputs change no output until the next doStep, which they do change."""
    for kind in ("plant", "observer"):
        root = xml_root(default_fmus[kind])
        unknowns = root.find("ModelStructure").find("Outputs").findall("Unknown")
        outputs = [v for v in root.find("ModelVariables") if v.attrib["causality"] == "output"]
        assert len(unknowns) == len(outputs) > 0
        assert all(u.attrib.get("dependencies") == "" for u in unknowns)
    plant = make_fmu(default_fmus["plant"])
    obs = make_fmu(default_fmus["observer"])
    plant.init({"h": 5e-5, "u0[1]": 0.1})
    obs.init({"observer": OBSERVERS["tanwani-full"], "dt": 1e-3})  # reads y and f
    for f, inputs in ((plant, {"f[1]": 5.0}), (obs, {"y[1]": 2e-3, "y[2]": -1e-3, "f[1]": 5.0})):
        f.slave.doStep(0.0, 1e-3)
        outs = [v.valueReference for v in f.md.modelVariables if v.causality == "output" and v.type == "Real"]
        before = f.slave.getReal(outs)
        f.set(inputs)
        assert f.slave.getReal(outs) == before
        f.slave.doStep(1e-3, 1e-3)
        f.slave.doStep(2e-3, 1e-3)
        assert f.slave.getReal(outs) != before
