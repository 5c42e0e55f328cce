"""FMU state: save, continue, restore, continue again gives bit-identical
outputs; the same through serialize/deserialize into a fresh instance;
fmi2Reset returns to the initial behaviour. Reference: the instance's own
first run (bit for bit)."""

import math

import pytest

from fmuharness import OBSERVERS

SEED_X0 = {"q0[1]": 1.88e-3, "q0[2]": -4.19e-3, "u0[1]": 0.26, "u0[2]": 0.87}
DT = 1e-3


def force(t):
    return 1.2 * math.sin(17.0 * math.pi * t)


def plant_outputs(p):
    return [p.vr(v) for v in ["q[1]", "q[2]", "u[1]", "u[2]", "gap[1]", "percussion[1]"]]


def run_plant(p, t0, steps, h):
    """`steps` communication steps of 20 h each; returns every output bit for bit."""
    out = []
    vrs = plant_outputs(p)
    for k in range(steps):
        t = t0 + k * 20 * h
        p.slave.setReal([p.vr("f[1]")], [force(t)])
        p.slave.doStep(t, 20 * h)
        out.append((tuple(p.slave.getReal(vrs)), p.slave.getBoolean([p.vr("contact[1]")])[0]))
    return out


def test_plant_save_continue_restore_continue(make_fmu, default_fmus):
    h = 5e-5
    p = make_fmu(default_fmus["plant"])
    p.init(dict(SEED_X0, h=h))
    run_plant(p, 0.0, 100, h)
    s = p.slave.getFMUstate()
    first = run_plant(p, 0.1, 200, h)
    assert any(c for _, c in first), "the stretch should contain impacts"
    p.slave.setFMUstate(s)
    again = run_plant(p, 0.1, 200, h)
    assert again == first
    # Through bytes into a fresh instance that was only instantiated.
    blob = p.slave.serializeFMUstate(s)
    p.slave.freeFMUstate(s)
    fresh = make_fmu(default_fmus["plant"], name="fresh")
    s2 = fresh.slave.deSerializeFMUstate(blob)
    fresh.slave.setFMUstate(s2)
    fresh.slave.freeFMUstate(s2)
    assert run_plant(fresh, 0.1, 200, h) == first
    # ... and into one that was initialised with other parameters.
    other = make_fmu(default_fmus["plant"], name="other")
    other.init({"h": 1e-4, "q0[1]": 0.004})
    s3 = other.slave.deSerializeFMUstate(blob)
    other.slave.setFMUstate(s3)
    assert other.get("h") == h
    assert run_plant(other, 0.1, 200, h) == first


def recorded_inputs(make_fmu, fmus, steps):
    """(y, f, contact) per observer step from a plant run at 20 kHz."""
    p = make_fmu(fmus["plant"], name="recorder")
    p.init(dict(SEED_X0, h=DT / 20))
    rec = []
    contact = False
    for k in range(steps):
        t = k * DT
        q = p.get(["q[1]", "q[2]"])
        rec.append((q, force(t), contact))
        contact = False
        for j in range(20):
            p.slave.setReal([p.vr("f[1]")], [force(t + j * DT / 20)])
            p.slave.doStep(t + j * DT / 20, DT / 20)
            contact = contact or p.get("contact[1]")
    return rec


def run_observer(o, rec, k0):
    vin = [o.vr(v) for v in ["y[1]", "y[2]", "f[1]"]]
    vout = [o.vr(v) for v in ["q_hat[1]", "q_hat[2]", "u_hat[1]", "u_hat[2]", "estimate_time"]]
    out = []
    for k, (q, f, c) in enumerate(rec):
        o.slave.setReal(vin, q + [f])
        o.slave.setBoolean([o.vr("contact[1]")], [c])
        o.slave.doStep((k0 + k) * DT, DT)
        out.append(tuple(o.slave.getReal(vout)))
    return out


@pytest.mark.parametrize("kind", ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity"])
def test_observer_state_round_trips(make_fmu, default_fmus, kind):
    rec = recorded_inputs(make_fmu, default_fmus, 400)
    o = make_fmu(default_fmus["observer"], name=kind)
    o.init({"observer": OBSERVERS[kind], "dt": DT})
    run_observer(o, rec[:150], 0)
    s = o.slave.getFMUstate()
    first = run_observer(o, rec[150:], 150)
    o.slave.setFMUstate(s)
    assert run_observer(o, rec[150:], 150) == first
    blob = o.slave.serializeFMUstate(s)
    fresh = make_fmu(default_fmus["observer"], name="fresh")
    fresh.init({"observer": OBSERVERS["simulation"], "dt": DT})  # other kind: rebuilt from the state
    s2 = fresh.slave.deSerializeFMUstate(blob)
    fresh.slave.setFMUstate(s2)
    assert fresh.get("observer") == OBSERVERS[kind]
    assert run_observer(fresh, rec[150:], 150) == first
    # Re-using an FMUstate slot overwrites it in place.
    s = o.slave.getFMUstate()
    o.slave.fmi2GetFMUstate(o.slave.component, __import__("ctypes").byref(s))
    o.slave.setFMUstate(s)
    o.slave.freeFMUstate(s)


def test_reset_returns_to_initial_behaviour(make_fmu, default_fmus):
    rec = recorded_inputs(make_fmu, default_fmus, 200)
    o = make_fmu(default_fmus["observer"])
    params = {"observer": OBSERVERS["tanwani-full"], "dt": DT, "u0_hat[2]": 0.1}
    o.init(params)
    first = run_observer(o, rec, 0)
    o.slave.reset()
    # Parameters are back at their defaults after reset ...
    o.slave.setupExperiment(startTime=0.0)
    o.slave.enterInitializationMode()
    assert o.get("observer") == int(o.vars["observer"].start)
    assert o.get("u0_hat[2]") == float(o.vars["u0_hat[2]"].start) == 0.0
    assert o.get(["q_hat[1]", "u_hat[2]", "estimate_time"]) == [0.0, 0.0, 0.0]
    o.set(params)
    o.slave.exitInitializationMode()
    assert run_observer(o, rec, 0) == first
    # ... and reset also works from terminated and error states.
    o.slave.terminate()
    o.slave.reset()
    o.init(params)
    assert run_observer(o, rec, 0) == first

    p = make_fmu(default_fmus["plant"])
    p.init(dict(SEED_X0, h=5e-5))
    a = run_plant(p, 0.0, 50, 5e-5)
    p.slave.reset()
    p.init(dict(SEED_X0, h=5e-5))
    assert run_plant(p, 0.0, 50, 5e-5) == a


def test_corrupt_serialized_state_is_refused(make_fmu, default_fmus):
    p = make_fmu(default_fmus["plant"])
    p.init(dict(SEED_X0, h=5e-5))
    run_plant(p, 0.0, 10, 5e-5)
    s = p.slave.getFMUstate()
    blob = p.slave.serializeFMUstate(s)
    before = p.get(["q[1]", "u[2]"])
    # one byte short, one byte too long, wrong magic, cut to 40 bytes
    for bad in [blob[:-1], blob + b"\0", b"JUNK" + blob[4:], blob[:40]]:
        p.log.clear()
        assert p.status(p.slave.deSerializeFMUstate, bad) == 3
        assert p.log.errors()
    # A state of the other FMU (different GUID) is refused too.
    o = make_fmu(default_fmus["observer"])
    o.init()
    so = o.slave.getFMUstate()
    oblob = o.slave.serializeFMUstate(so)
    assert p.status(p.slave.deSerializeFMUstate, oblob) == 3
    assert "GUID" in p.log.errors()[-1][2], p.log.messages
    # The instance is untouched and keeps running.
    assert p.get(["q[1]", "u[2]"]) == before
    run_plant(p, 10 * 20 * 5e-5, 10, 5e-5)
