"""A second Python importer: libcosimpy, the Python wrapper of OSP libcosim,
which loads FMUs with FMI Library (its own XML parser, loader and master
algorithm; nothing shared with fmpy). Closed loops plant -> observer run
by libcosim's fixed-step algorithm must equal fmpy's run of the same loop
(same FMU binary, same inputs: equal to round-off, in fact bit for bit),
and libcosim's own runs to 3 s and 10 s end without an error."""

import pytest

from libcosimpy.CosimEnums import CosimErrorCode
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

from fmuharness import OBSERVERS

log_output_level(CosimLogLevel.ERROR)

X0 = {"q0[1]": 1.88e-3, "q0[2]": -4.19e-3, "u0[1]": 0.26, "u0[2]": 0.87}
X0_TWO_MASS = {"q0[1]": 0.01}
FORCE = 0.3  # N, constant: libcosim has no signal source of its own


class CosimLoop:
    """Plant and observer in one libcosim execution; y[i] <- q[i] (the
    models used here measure all positions), contact[j] <- contact[j],
    f constant on both. Parameters as initial values."""

    def __init__(self, fmus, kind, H, h, x0):
        self.ex = CosimExecution.from_step_size(int(round(H * 1e9)))
        self.p = self.ex.add_local_slave(CosimLocalSlave(str(fmus["plant"]), "plant"))
        self.o = self.ex.add_local_slave(CosimLocalSlave(str(fmus["observer"]), "observer"))
        assert self.p >= 0 and self.o >= 0
        self.pv = {v.name.decode(): v.reference for v in self.ex.slave_variables(self.p)}
        self.ov = {v.name.decode(): v.reference for v in self.ex.slave_variables(self.o)}
        for name, x in dict(x0, h=h, **{"f[1]": FORCE}).items():
            assert self.ex.real_initial_value(self.p, self.pv[name], x), name
        assert self.ex.integer_initial_value(self.o, self.ov["observer"], OBSERVERS[kind])
        assert self.ex.real_initial_value(self.o, self.ov["dt"], 1e-3)
        assert self.ex.real_initial_value(self.o, self.ov["f[1]"], FORCE)
        self.n = sum(1 for k in self.pv if k.startswith("q["))
        self.m = sum(1 for k in self.pv if k.startswith("contact["))
        for i in range(1, self.n + 1):
            self.ex.connect_real_variables(self.p, self.pv[f"q[{i}]"], self.o, self.ov[f"y[{i}]"])
        for j in range(1, self.m + 1):
            self.ex.connect_boolean_variables(self.p, self.pv[f"contact[{j}]"], self.o, self.ov[f"contact[{j}]"])
        self.out = [self.ov[f"{v}[{i}]"] for v in ("q_hat", "u_hat") for i in range(1, self.n + 1)] + [self.ov["estimate_time"]]
        self.last = CosimObserver.create_last_value()
        self.ex.add_observer(self.last)

    def run(self, steps):
        rows = []
        for k in range(steps):
            assert self.ex.step(1), f"libcosim step {k} failed: {self.ex.status()}"
            rows.append(self.last.last_real_values(self.o, self.out))
        return rows


def fmpy_loop(make_fmu, fmus, kind, H, h, x0, steps):
    """The same loop in fmpy, with libcosim's fixed-step semantics: all
    slaves step over [t, t + H] on the inputs set at t, then outputs are
    copied to the connected inputs."""
    plant = make_fmu(fmus["plant"], name="plant")
    obs = make_fmu(fmus["observer"], name=kind)
    plant.init(dict(x0, h=h, **{"f[1]": FORCE}))
    obs.init({"observer": OBSERVERS[kind], "dt": 1e-3, "f[1]": FORCE})
    n, m = plant.count("q"), plant.count("contact")
    pq = [plant.vr(v) for v in plant.names("q", n)]
    pc = [plant.vr(v) for v in plant.names("contact", m)]
    oy = [obs.vr(v) for v in obs.names("y", n)]
    oc = [obs.vr(v) for v in obs.names("contact", m)]
    out = [obs.vr(v) for v in obs.names("q_hat", n) + obs.names("u_hat", n) + ["estimate_time"]]
    rows = []
    for k in range(steps):
        obs.slave.setReal(oy, plant.slave.getReal(pq))
        obs.slave.setBoolean(oc, plant.slave.getBoolean(pc))
        t = k * H
        plant.slave.doStep(t, H)
        obs.slave.doStep(t, H)
        rows.append(obs.slave.getReal(out))
    assert not plant.log.errors() and not obs.log.errors()
    return rows


CASES = [("default_fmus", k, X0, 5e-5) for k in ("simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity")] + [
    ("two_mass_fmus", "deadbeat", X0_TWO_MASS, 1e-3)
]


@pytest.mark.parametrize("H", [1e-3, 2e-3])
@pytest.mark.parametrize("fixture,kind,x0,h", CASES, ids=[c[1] for c in CASES])
def test_libcosim_closed_loop_equals_fmpy(request, make_fmu, fixture, kind, x0, h, H):
    fmus = request.getfixturevalue(fixture)
    steps = int(round(1.0 / H))
    cosim = CosimLoop(fmus, kind, H, h, x0).run(steps)
    ref = fmpy_loop(make_fmu, fmus, kind, H, h, x0, steps)
    assert len(cosim) == len(ref) == steps
    # Same binary, same inputs: equal bit for bit (round-off would be the
    # most a different master could add; it adds nothing).
    assert cosim == ref, (kind, H, max(abs(a - b) for ra, rb in zip(cosim, ref) for a, b in zip(ra, rb)))
    # The loop did something: the estimate moved, and the last estimate time
    # is the observer's (offset +1 for the passivity predictor).
    assert ref[0][:-1] != ref[-1][:-1]
    assert ref[-1][-1] == pytest.approx(1.0 - 1e-3 * (kind != "passivity"), abs=1e-12)


@pytest.mark.parametrize("stop", [3.0, 10.0])
@pytest.mark.parametrize("H", [1e-3, 2e-3])
@pytest.mark.parametrize("kind", ["simulation", "tanwani-reduced"])
def test_libcosim_runs_to_stop_time(default_fmus, kind, H, stop):
    loop = CosimLoop(default_fmus, kind, H, 5e-5, X0)
    assert loop.ex.simulate_until(int(round(stop * 1e9))), loop.ex.status()
    st = loop.ex.status()
    assert st.current_time == int(round(stop * 1e9))
    assert CosimErrorCode(st.error_code) == CosimErrorCode.SUCCESS
    est = loop.last.last_real_values(loop.o, loop.out)
    assert est[-1] == pytest.approx(stop - 1e-3, abs=1e-12)


def test_fmi_library_reads_the_model_descriptions_without_warnings(default_fmus, capfd):
    """FMI Library (inside libcosim) parses both modelDescription.xml files,
    with their DefaultExperiment and empty output dependency lists, and has
    nothing to warn about."""
    log_output_level(CosimLogLevel.WARNING)
    try:
        capfd.readouterr()
        loop = CosimLoop(default_fmus, "tanwani-reduced", 1e-3, 5e-5, X0)
        loop.run(3)
        err = capfd.readouterr().err
    finally:
        log_output_level(CosimLogLevel.ERROR)
    assert "FMI Library" not in err and "[warning]" not in err, err
