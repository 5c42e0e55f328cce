"""Bad use of the FMUs, each case asserted: an error status and a log
message saying what is wrong, never a crash; the instance stays usable
where FMI allows it (refused calls change nothing; after a failed step,
fmi2Reset and fmi2SetFMUstate recover)."""

import ctypes
import math
import re

import pytest

from conftest import bundle
from fmuharness import OBSERVERS

ERROR = 3


def last_error(f):
    errs = f.log.errors()
    assert errs, "no error message was logged"
    return errs[-1][2]


def refused(f, fn, *args, says):
    f.log.clear()
    assert f.status(fn, *args) == ERROR
    msg = last_error(f)
    assert says in msg, msg
    return msg


@pytest.fixture
def observer(make_fmu, default_fmus):
    o = make_fmu(default_fmus["observer"])
    o.init({"observer": OBSERVERS["tanwani-reduced"], "dt": 1e-3})
    return o


@pytest.fixture
def plant(make_fmu, default_fmus):
    p = make_fmu(default_fmus["plant"])
    p.init({"h": 5e-5, "u0[1]": 0.2})
    return p


def test_non_finite_inputs_are_refused(observer, plant):
    o = observer
    o.set({"y[1]": 0.001})
    for bad in [math.nan, math.inf, -math.inf]:
        refused(o, o.slave.setReal, [o.vr("y[1]")], [bad], says="must be finite")
        refused(plant, plant.slave.setReal, [plant.vr("f[1]")], [bad], says="must be finite")
    # A refused multi-value call sets none of its values.
    refused(o, o.slave.setReal, [o.vr("y[2]"), o.vr("y[1]")], [0.5, math.nan], says="y[1]")
    assert o.get(["y[1]", "y[2]"]) == [0.001, 0.0]
    o.slave.doStep(0.0, 1e-3)
    plant.slave.doStep(0.0, 5e-5)


def test_unknown_and_mistyped_value_references(observer):
    o = observer
    n = len(o.md.modelVariables)
    refused(o, o.slave.getReal, [n + 7], says="unknown value reference")
    refused(o, o.slave.setReal, [n], [1.0], says="unknown value reference")
    refused(o, o.slave.getBoolean, [10**9], says="unknown value reference")
    refused(o, o.slave.getReal, [o.vr("contact[1]")], says="not Real")
    refused(o, o.slave.setInteger, [o.vr("dt")], [1], says="not Integer")
    refused(o, o.slave.getString, [0], says="not a String")
    refused(o, o.slave.setReal, [o.vr("q_hat[1]")], [1.0], says="is an output")
    refused(o, o.slave.fmi2GetReal, o.slave.component, None, 1, None, says="NULL")
    o.slave.doStep(0.0, 1e-3)


def test_calls_in_the_wrong_state(make_fmu, default_fmus):
    p = make_fmu(default_fmus["plant"])
    refused(p, p.slave.doStep, 0.0, 5e-5, says="not allowed in state `instantiated`")
    refused(p, p.slave.getReal, [p.vr("q[1]")], says="not allowed in state `instantiated`")
    refused(p, p.slave.exitInitializationMode, says="not allowed")
    refused(p, p.slave.terminate, says="not allowed")
    p.slave.setupExperiment(startTime=0.0)
    p.slave.enterInitializationMode()
    refused(p, p.slave.setupExperiment, None, 0.0, None, says="not allowed in state `initialization mode`")
    refused(p, p.slave.enterInitializationMode, says="not allowed")
    refused(p, p.slave.doStep, 0.0, 5e-5, says="not allowed")
    p.slave.exitInitializationMode()
    refused(p, p.slave.exitInitializationMode, says="not allowed in state `step complete`")
    refused(p, p.slave.setReal, [p.vr("system.mass[1,1]")], [2.0], says="fixed parameter")
    refused(p, p.slave.getRealStatus, 0, says="not a Real status")
    # Still fine: the refused calls changed nothing.
    p.slave.doStep(0.0, 5e-5)
    p.slave.terminate()
    refused(p, p.slave.doStep, 5e-5, 5e-5, says="not allowed in state `terminated`")
    p.get("q[1]")  # allowed after terminate


def test_step_sizes_must_follow_the_internal_step_rules(plant, observer):
    p = plant
    refused(p, p.slave.doStep, 0.0, 7.5e-5, says="not a whole multiple of the internal step h")
    refused(p, p.slave.doStep, 0.0, 2e-5, says="not a whole multiple")
    # 1e-9 of a step off is still the grid point, 1e-5 is not.
    refused(p, p.slave.doStep, 0.0, 5e-5 * (1 + 1e-5), says="not a whole multiple")
    refused(p, p.slave.doStep, 0.0, -5e-5, says="must be positive")
    refused(p, p.slave.doStep, 0.0, 0.0, says="must be positive")
    refused(p, p.slave.doStep, 1e-3, 5e-5, says="does not match the FMU time")
    # Multiples are fine: 1 ms is 20 internal steps.
    p.slave.doStep(0.0, 1e-3)
    assert p.slave.getRealStatus(2) == pytest.approx(1e-3, abs=1e-15)
    o = observer
    refused(o, o.slave.doStep, 0.0, 5e-4, says="not a whole multiple of the observer step dt")
    refused(o, o.slave.doStep, 0.0, 1.5e-3, says="not a whole multiple of the observer step dt")
    o.slave.doStep(0.0, 1e-3 * (1 + 5e-10))
    assert o.slave.getRealStatus(2) == 1e-3
    q = p.get("q[1]")
    assert math.isfinite(q)


def test_steps_longer_than_the_limit_are_refused_up_front(plant, observer):
    """Issue 10 item 7: doStep(t, 1e8 h) used to block for 17 s. Above 1e6
    internal steps the call is refused at once, saying what is allowed."""
    p = plant
    import time

    t0 = time.perf_counter()
    msg = refused(p, p.slave.doStep, 0.0, 1e8 * 5e-5, says="at most 1e6 are allowed in one doStep")
    assert time.perf_counter() - t0 < 1.0
    assert "split it into steps of at most 50 s" in msg
    refused(observer, observer.slave.doStep, 0.0, 1e12 * 1e-3, says="at most 1e6")
    # Refused, not failed: both go on.
    assert p.slave.getRealStatus(2) == 0.0
    p.slave.doStep(0.0, 1e-3)
    observer.slave.doStep(0.0, 1e-3)
    # The limit itself is allowed (the plant's 1e6 steps of 5e-5 s are 50 s
    # of model time and well under a second of work).
    p.slave.doStep(1e-3, 1e6 * 5e-5)
    assert p.slave.getRealStatus(2) == pytest.approx(1e-3 + 50.0, rel=1e-12)


def test_extreme_times_and_steps_get_short_messages(plant, observer):
    """Issue 22 item 17: doStep with t or h = 1e308 printed the 309-digit
    decimal of 1e308; now numbers in messages have a few digits, and a step
    count beyond the doubles is said in words, not as inf."""
    for f in (plant, observer):
        cases = [
            ((1e308, 1e-3), "does not match the FMU time"),
            ((-1e308, 1e-3), "does not match the FMU time"),
            ((0.0, 1e308), "at most 1e6 are allowed"),
            ((0.0, 1e300), "at most 1e6 are allowed"),
            ((0.0, 5e-324), "far shorter"),
        ]
        for (t, h), says in cases:
            f.log.clear()
            status = f.status(f.slave.doStep, t, h)
            msgs = [m for _, _, m in f.log.messages]
            assert any(says in m for m in msgs), (t, h, msgs)
            for m in msgs:
                assert not re.search(r"[0-9]{25}", m), m
                assert "NaN" not in m and " inf " not in m, m
            # The residual step is a logged no-op (fmi2OK), the others refused.
            assert status == (0 if says == "far shorter" else ERROR), (t, h, status)
    # Still usable: every refusal changed nothing.
    plant.slave.doStep(0.0, 1e-3)
    observer.slave.doStep(0.0, 1e-3)


def test_deadbeat_initialisation_beyond_the_doubles_ends_promptly(make_fmu, default_fmus):
    """Issue 22 item 11: fmi2ExitInitializationMode with observer = 6 and
    dt = 1e300, or a stiffness or damping entry of 1e308, spun in an endless
    SVD of the deadbeat window. Now every decomposition is bounded: the call
    is refused at once, naming what does not fit."""
    import time

    for params in ({"dt": 1e300}, {"system.stiffness[1,1]": 1e308}, {"system.damping[2,2]": 1e308}):
        o = make_fmu(default_fmus["observer"])
        o.slave.setupExperiment(startTime=0.0)
        o.set({"observer": OBSERVERS["deadbeat"], **params})
        o.slave.enterInitializationMode()
        o.log.clear()
        t0 = time.perf_counter()
        assert o.status(o.slave.exitInitializationMode) == ERROR, params
        assert time.perf_counter() - t0 < 5.0, params
        msg = last_error(o)
        assert any(w in msg for w in ("deadbeat window", "system.stiffness", "system.damping")), (params, msg)
        assert not re.search(r"[0-9]{25}", msg), msg


def test_stop_time_is_enforced(make_fmu, default_fmus):
    p = make_fmu(default_fmus["plant"])
    p.init({"h": 1e-4}, stop=2e-4)
    p.slave.doStep(0.0, 2e-4)
    refused(p, p.slave.doStep, 2e-4, 1e-4, says="stopTime")


def test_invalid_parameters(make_fmu, default_fmus, tmp_path):
    p = make_fmu(default_fmus["plant"])
    p.slave.setupExperiment(startTime=0.0)
    refused(p, p.slave.setReal, [p.vr("constraint[1].restitution")], [1.5], says="outside [0, 1]")
    refused(p, p.slave.setReal, [p.vr("h")], [-1e-4], says="must be positive")
    refused(p, p.slave.setReal, [p.vr("friction[1].mu")], [-0.1], says=">= 0")
    p.slave.enterInitializationMode()
    # Not positive definite (and then not symmetric): found at exit, the
    # instance stays in initialization mode so the parameter can be fixed.
    p.set({"system.mass[1,1]": -0.5})
    refused(p, p.slave.exitInitializationMode, says="positive definite")
    p.set({"system.mass[1,1]": 0.76, "system.mass[1,2]": 0.3})
    refused(p, p.slave.exitInitializationMode, says="symmetric")
    p.set({"system.mass[2,1]": 0.3})
    p.set({"constraint[1].w[1]": 0.0, "constraint[1].w[2]": 0.0})
    refused(p, p.slave.exitInitializationMode, says="zero")
    p.set({"constraint[1].w[2]": -1.0})
    p.slave.exitInitializationMode()
    assert p.get("system.mass[1,2]") == 0.3
    p.slave.doStep(0.0, 5e-5)

    # Certified gains (the seed's small-gains objective, named; the default
    # Kalman gains carry no P and are re-checked by the contact-mode test,
    # test_kalman_gains.py).
    certified = bundle(tmp_path, None, ["--objective", "small-gains"])
    o = make_fmu(certified["observer"])
    o.slave.setupExperiment(startTime=0.0)
    refused(o, o.slave.setReal, [o.vr("dt")], [-1e-3], says="must be positive")
    refused(o, o.slave.setInteger, [o.vr("observer")], [max(OBSERVERS.values()) + 1], says="observer must be one of")
    refused(o, o.slave.setReal, [o.vr("passivity.mu")], [1.5], says="mu")
    o.slave.enterInitializationMode()
    # Certified gains do not survive a parameter change: refused, with advice.
    o.set({"observer": OBSERVERS["passivity"], "system.stiffness[1,1]": 9000.0})
    msg = refused(o, o.slave.exitInitializationMode, says="not certified")
    assert "impactobs fmu --model" in msg
    o.set({"system.stiffness[1,1]": 6148.0})
    o.slave.exitInitializationMode()
    o.slave.doStep(0.0, 1e-3)


def test_failed_step_leaves_an_error_state_that_reset_and_set_state_recover(make_fmu, default_fmus):
    # A kind without the divergence guard (which would restart instead of failing).
    o = make_fmu(default_fmus["observer"])
    o.init({"observer": OBSERVERS["tanwani-reduced"], "dt": 1e-3})
    o.slave.doStep(0.0, 1e-3)
    good = o.slave.getFMUstate()
    est = o.get(["q_hat[1]", "u_hat[2]"])
    # Finite but absurd measurements overflow the estimate: the step fails.
    o.set({"y[1]": 1e308, "y[2]": -1e308})
    refused(o, o.slave.doStep, 1e-3, 1e-3, says="non-finite")
    refused(o, o.slave.doStep, 1e-3, 1e-3, says="not allowed in state `error`")
    o.slave.setFMUstate(good)
    assert o.get(["q_hat[1]", "u_hat[2]"]) == est
    o.set({"y[1]": 0.0, "y[2]": 0.0})
    o.slave.doStep(1e-3, 1e-3)
    o.set({"y[1]": 1e308, "y[2]": -1e308})
    assert o.status(o.slave.doStep, 2e-3, 1e-3) == ERROR
    o.slave.reset()
    o.init({"observer": OBSERVERS["tanwani-reduced"], "dt": 1e-3})
    o.slave.doStep(0.0, 1e-3)
    o.slave.freeFMUstate(good)

    p = make_fmu(default_fmus["plant"])
    # h = 0.1 s is far beyond the stability limit 2/ω ≈ 0.02 s of the
    # semi-implicit scheme: the state grows until it overflows.
    p.init({"h": 1e-1, "u0[1]": 1.0})
    for k in range(2000):
        if p.status(p.slave.doStep, k * 1e-1, 1e-1) == ERROR:
            break
    assert "non-finite" in last_error(p)
    t_fail = p.slave.getRealStatus(2)
    refused(p, p.slave.doStep, t_fail, 1e-1, says="not allowed in state `error`")
    p.slave.reset()
    p.init({"h": 5e-5})
    p.slave.doStep(0.0, 1e-3)


def test_unsupported_functions_say_why(observer):
    o = observer
    c = o.slave.component
    d = ctypes.c_double()
    refused(o, o.slave.fmi2GetDirectionalDerivative, c, None, 0, None, 0, None, None, says="providesDirectionalDerivative")
    refused(o, o.slave.fmi2SetRealInputDerivatives, c, None, 0, None, None, says="canInterpolateInputs")
    refused(o, o.slave.fmi2GetRealOutputDerivatives, c, None, 0, None, None, says="maxOutputDerivativeOrder")
    refused(o, o.slave.fmi2CancelStep, c, says="synchronously")
    refused(o, o.slave.getStatus, 0, says="never returns fmi2Pending")
    refused(o, o.slave.getIntegerStatus, 0, says="no Integer status")
    refused(o, o.slave.getStringStatus, 1, says="fmi2PendingStatus")
    # The ones that exist answer.
    o.slave.doStep(0.0, 1e-3)
    assert o.slave.getRealStatus(2) == pytest.approx(1e-3, abs=1e-15)
    assert o.slave.getBooleanStatus(3) == 0
    assert o.slave.getTypesPlatform() == "default" and o.slave.getVersion() == "2.0"
    o.slave.doStep(1e-3, 1e-3)


def test_debug_logging_categories(make_fmu, default_fmus):
    p = make_fmu(default_fmus["plant"])
    refused(p, p.slave.setDebugLogging, True, ["logNoSuchThing"], says="unknown log category")
    p.slave.setDebugLogging(True, ["logCalls"])
    p.log.clear()
    p.init({"h": 5e-5, "u0[2]": 0.5})
    calls = [m for s, c, m in p.log.messages if c == "logCalls"]
    assert calls[:3] == ["fmi2SetupExperiment", "fmi2SetReal", "fmi2EnterInitializationMode"]
    p.slave.setDebugLogging(True, ["logEvents"])
    p.log.clear()
    for k in range(200):  # mass 2 moves towards its stop at q2 = 0
        p.slave.doStep(k * 1e-3, 1e-3)
    events = [m for s, c, m in p.log.messages if c == "logEvents"]
    assert events and "percussion" in events[0]
    assert all(c == "logEvents" for s, c, m in p.log.messages)
    p.slave.setDebugLogging(False, [])
    p.log.clear()
    p.slave.doStep(0.2, 1e-3)
    # Errors still reach the importer with debug logging off.
    refused(p, p.slave.doStep, 0.0, 1e-3, says="does not match")
    assert [c for s, c, m in p.log.messages] == ["logStatusError"]
    # ... unless an explicit category list leaves them out.
    p.slave.setDebugLogging(True, ["logEvents"])
    p.log.clear()
    assert p.status(p.slave.doStep, 0.0, 1e-3) == ERROR
    assert p.log.messages == []


def test_null_component_and_pointers_do_not_crash(observer):
    dll = observer.slave.dll
    dll.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert dll.fmi2DoStep(None, 0.0, 1e-3, 1) == ERROR
    dll.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    assert dll.fmi2GetReal(None, None, 1, None) == ERROR
    dll.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    dll.fmi2FreeInstance(None)
    dll.fmi2Instantiate.restype = ctypes.c_void_p
    assert dll.fmi2Instantiate(None, 1, None, None, None, 0, 0) is None
    o = observer
    refused(o, o.slave.fmi2GetFMUstate, o.slave.component, None, says="NULL")
    refused(o, o.slave.fmi2SetFMUstate, o.slave.component, None, says="NULL")
    refused(o, o.slave.fmi2SerializedFMUstateSize, o.slave.component, None, None, says="NULL")
    o.slave.doStep(0.0, 1e-3)


def test_terminate_after_failed_initialisation_and_in_error_changes_nothing(make_fmu, default_fmus, case2_fmus):
    """Issue 11: OMSimulator and libcosim call fmi2Terminate on their clean-up
    path; after a failed fmi2ExitInitializationMode and in the error state
    it succeeds and changes nothing."""
    o = make_fmu(case2_fmus["observer"])
    o.slave.setupExperiment(startTime=0.0)
    o.set({"observer": OBSERVERS["passivity"]})
    o.slave.enterInitializationMode()
    assert o.status(o.slave.exitInitializationMode) == ERROR
    o.log.clear()
    o.slave.terminate()
    o.slave.terminate()
    assert not o.log.errors()
    # Still in initialization mode: the parameter can be fixed and exit retried.
    o.set({"observer": OBSERVERS["extended-passivity"]})
    o.slave.exitInitializationMode()
    o.slave.doStep(0.0, 1e-3)
    o.slave.terminate()
    refused(o, o.slave.doStep, 1e-3, 1e-3, says="not allowed in state `terminated`")

    # Before any failure, terminate in initialization mode is still wrong use.
    o2 = make_fmu(default_fmus["observer"])
    o2.slave.setupExperiment(startTime=0.0)
    o2.slave.enterInitializationMode()
    refused(o2, o2.slave.terminate, says="not allowed in state `initialization mode`")

    p = make_fmu(default_fmus["plant"])
    p.init({"h": 1e-1, "u0[1]": 1.0})
    k = 0
    while p.status(p.slave.doStep, k * 1e-1, 1e-1) == 0:
        k += 1
    q = p.get(["q[1]", "u[1]"])
    p.log.clear()
    p.slave.terminate()
    assert not p.log.errors() and p.get(["q[1]", "u[1]"]) == q
    refused(p, p.slave.doStep, k * 1e-1, 1e-1, says="not allowed in state `error`")
    p.slave.reset()


# Every kind, on a model where it initialises (deadbeat: the two-mass example).
EVERY_KIND = [("default_fmus", k) for k in ("simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity")] + [
    ("two_mass_fmus", "deadbeat")
]


# The chapter-6 observers run behind the core's divergence guard
# (docs/estimate-instant.md §4): a far-off estimate restarts them.
GUARDED = ("passivity", "extended-passivity", "deadbeat")


@pytest.mark.parametrize("fixture,kind", EVERY_KIND, ids=[k for _, k in EVERY_KIND])
def test_overflowing_inputs_fail_the_step_that_overflows(request, make_fmu, fixture, kind):
    """Issue 10 item 9: y[1] = 1e308 (finite, so accepted) used to give
    fmi2OK with u_hat = NaN for the Tanwani observers, step after step.
    Now no doStep returns fmi2OK with a non-finite output: the one that
    overflows fails (fmi2Error, logged reason) and leaves the error state,
    or, for the guarded kinds, the guard restarts the observer at that very
    step (a logged warning) and the outputs stay finite."""
    o = make_fmu(request.getfixturevalue(fixture)["observer"], name=kind, logging_on=True)
    o.init({"observer": OBSERVERS[kind], "dt": 1e-3})
    outs = [o.vr(v) for v in o.names("q_hat", 2) + o.names("u_hat", 2) + ["estimate_time"]]
    for k in range(5):
        o.slave.doStep(k * 1e-3, 1e-3)
    o.log.clear()
    o.set({"y[1]": 1e308, "y[2]": -1e308, "f[1]": 1e308})
    failed_at = None
    # Observers that read only f (simulation, baumann-leine) carry the
    # force into a spring: their state settles near f/k ~ 1e304, finite if
    # absurd, so they must keep returning finite outputs; the others
    # overflow and the step that does must fail.
    for k in range(5, 2000):
        if o.status(o.slave.doStep, k * 1e-3, 1e-3) == ERROR:
            failed_at = k
            break
        assert all(math.isfinite(x) for x in o.slave.getReal(outs)), (kind, k)
    if failed_at is None and kind in GUARDED:
        restarts = [m for _, _, m in o.log.messages if "divergence guard" in m]
        assert restarts and f"t = {5 * 1e-3}" in restarts[0], o.log.messages
        o.set({"y[1]": 0.0, "y[2]": 0.0, "f[1]": 0.0})
        assert o.status(o.slave.doStep, 2000 * 1e-3, 1e-3) != ERROR
        return
    if failed_at is None:
        assert max(abs(x) for x in o.slave.getReal(outs[:4])) > 1e300, kind
        return
    msg = last_error(o)
    # "non-finite" from the estimate checks, "not finite" from the deadbeat
    # window's LCP data, "range of doubles" from an LCP whose solution is
    # not representable.
    assert "finite" in msg or "range of doubles" in msg, msg
    assert f"t = {failed_at * 1e-3}" in msg, msg
    if kind.startswith("tanwani"):
        assert failed_at == 5  # the very step that read y = 1e308
    refused(o, o.slave.doStep, failed_at * 1e-3, 1e-3, says="not allowed in state `error`")


def test_overflowing_plant_state_fails_the_step(make_fmu, default_fmus):
    """The plant checks q, u and the gaps after every internal step: with
    f = 1e308 and an unstable h = 0.1 s the state overflows, and the doStep
    that overflows fails; no earlier one returned a non-finite output.
    (At h = 5e-5 the same force leaves a finite, if absurd, state of
    ~1e306: not an error.)"""
    p = make_fmu(default_fmus["plant"])
    p.init({"h": 1e-1})
    outs = [v.valueReference for v in p.md.modelVariables if v.causality == "output" and v.type == "Real"]
    p.set({"f[1]": 1e308})
    for k in range(2000):
        if p.status(p.slave.doStep, k * 1e-1, 1e-1) == ERROR:
            break
        assert all(math.isfinite(x) for x in p.slave.getReal(outs)), k
    assert k < 100 and "non-finite" in last_error(p)
    refused(p, p.slave.doStep, p.slave.getRealStatus(2), 1e-1, says="not allowed in state `error`")
