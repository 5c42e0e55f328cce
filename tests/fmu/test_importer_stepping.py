"""Steps as importers choose them (issue 11): time accumulated by addition
with the last step clipped to stopTime (OMSimulator, FMUComplianceChecker),
communication steps that are whole multiples of the observer step
(FMUComplianceChecker's and PyFMI's stopTime/500), and residual steps far
shorter than one internal step. The rules are in fmu/README.md
("Internal step rules")."""

import math

import pytest

from fmuharness import OBSERVERS

WARNING = 1


def warnings(f):
    return [m for s, c, m in f.log.messages if s == WARNING]


def io_vrs(plant, obs):
    n, m, s = plant.count("q"), plant.count("contact"), plant.count("f")
    return {
        "p_q": [plant.vr(v) for v in plant.names("q", n)],
        "p_c": [plant.vr(v) for v in plant.names("contact", m)],
        "p_f": [plant.vr(v) for v in plant.names("f", s)],
        "o_y": [obs.vr(v) for v in obs.names("y", n)],
        "o_c": [obs.vr(v) for v in obs.names("contact", m)],
        "o_f": [obs.vr(v) for v in obs.names("f", s)],
        "o_out": [obs.vr(v) for v in obs.names("q_hat", n) + obs.names("u_hat", n) + ["estimate_time"]],
    }


def run_by_addition(plant, obs, stop, H, force):
    """The OMSimulator master loop: t += h, the last step clipped to stop.
    Plant -> observer with y = q (the oscillator measures all positions),
    both stepped over [t, t + h] with the inputs set at t. Returns the step
    sizes sent and the observer outputs after each step."""
    v = io_vrs(plant, obs)
    t, sent, outs = 0.0, [], []
    while t < stop:
        h = min(H, stop - t)
        q = plant.slave.getReal(v["p_q"])
        c = plant.slave.getBoolean(v["p_c"])
        f = force(t)
        obs.slave.setReal(v["o_y"] + v["o_f"], q + f)
        obs.slave.setBoolean(v["o_c"], c)
        plant.slave.setReal(v["p_f"], f)
        obs.slave.doStep(t, h)
        plant.slave.doStep(t, h)
        outs.append(obs.slave.getReal(v["o_out"]))
        sent.append(h)
        t += h
    return sent, outs


def force(t):
    return [math.sin(17.0 * math.pi * t)]


X0 = {"q0[1]": 1.88e-3, "q0[2]": -4.19e-3, "u0[1]": 0.26, "u0[2]": 0.87}


@pytest.mark.parametrize("stop", [3.0, 10.0])
@pytest.mark.parametrize("H", [1e-3, 2e-3])
def test_time_by_addition_with_the_last_step_clipped(make_fmu, default_fmus, stop, H):
    """Both FMUs, stopTime set: no error status, the final residual step is
    a logged no-op, and both end exactly at stopTime."""
    plant = make_fmu(default_fmus["plant"], name="plant")
    obs = make_fmu(default_fmus["observer"], name="observer")
    plant.init(dict(X0, h=5e-5), stop=stop)
    obs.init({"observer": OBSERVERS["tanwani-reduced"], "dt": 1e-3}, stop=stop)
    sent, outs = run_by_addition(plant, obs, stop, H, force)
    # The loop really sends what the issue describes: the drifted sum
    # (3000 x 1 ms = 2.9999999999997806) and a last step clipped to stopTime,
    # either a residual of ~1e-13 s or a step a little shorter than H.
    n = int(round(stop / H))
    residual = sent[-1] < 0.5 * H
    assert sent[-1] != H and len(sent) == n + residual
    if residual:
        assert 0.0 < sent[-1] < 1e-9 * H, sent[-1]
    for f in (plant, obs):
        assert not f.log.errors(), f.log.errors()
        assert f.slave.getRealStatus(2) == pytest.approx(stop, abs=1e-12)
        no_ops = [m for m in warnings(f) if "no-op" in m]
        assert len(no_ops) == residual
        assert all("far shorter than one internal step" in m for m in no_ops)
    if residual:
        assert outs[-1] == outs[-2]  # the residual step changed nothing
    assert all(math.isfinite(x) for x in outs[-1])
    # A step past stopTime is still refused.
    assert obs.status(obs.slave.doStep, stop, 1e-3) == 3
    assert "would pass stopTime" in obs.log.errors()[-1][2]


def test_residual_steps_are_no_ops_for_both_fmus(make_fmu, default_fmus):
    plant = make_fmu(default_fmus["plant"], name="plant", logging_on=True)
    obs = make_fmu(default_fmus["observer"], name="observer", logging_on=True)
    plant.init(dict(X0, h=5e-5))
    obs.init({"observer": OBSERVERS["simulation"], "dt": 1e-3})
    obs.set({"f[1]": 0.3})
    for f, unit in ((plant, 5e-5), (obs, 1e-3)):
        f.slave.doStep(0.0, unit)
        reals = [v.valueReference for v in f.md.modelVariables if v.type == "Real"]
        state = f.slave.getReal(reals)
        f.log.clear()
        for r in (2e-13, 1e-15, 3e-12):
            f.slave.doStep(unit, r)
        assert f.slave.getReal(reals) == state
        assert f.slave.getRealStatus(2) == unit
        # Once as a warning, then under logEvents.
        assert len(warnings(f)) == 1
        assert sum(1 for s, c, m in f.log.messages if c == "logEvents" and "residual" in m) == 2
        # Half a step is neither a residual nor a multiple.
        assert f.status(f.slave.doStep, unit, 0.5 * unit) == 3
        assert "not a whole multiple" in f.log.errors()[-1][2]
        f.slave.doStep(unit, unit)


def held_inputs(p, s, m):
    """Inputs of an observer run per 2 ms: y (p), f (s), contact flags (m), varied."""
    rows = []
    for k in range(400):
        t = 2e-3 * k
        y = [2e-3 * math.sin((40 + 7 * i) * t + i) for i in range(p)]
        f = [math.sin(17.0 * math.pi * t + i) for i in range(s)]
        rows.append((y, f, [(k + 3 * j) % 37 == 5 for j in range(m)]))
    return rows


@pytest.mark.parametrize("kind", ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity"])
def test_multiple_of_dt_equals_explicit_per_dt_steps(make_fmu, default_fmus, kind):
    """doStep(t, 2 dt) runs two observer steps on the inputs held over the
    step: bit for bit what two doStep(., dt) with the same inputs give."""
    a = make_fmu(default_fmus["observer"], name=kind + "-2dt")
    b = make_fmu(default_fmus["observer"], name=kind + "-dt")
    for o in (a, b):
        o.init({"observer": OBSERVERS[kind], "dt": 1e-3})
    n = a.count("q_hat")
    outs = [a.vr(v) for v in a.names("q_hat", n) + a.names("u_hat", n) + ["estimate_time"]]
    p, s, m = a.count("y"), a.count("f"), a.count("contact")
    ins = [a.vr(v) for v in a.names("y", p) + a.names("f", s)]
    cvr = [a.vr(v) for v in a.names("contact", m)]
    for k, (y, f, c) in enumerate(held_inputs(p, s, m)):
        t = 2e-3 * k
        for o in (a, b):
            o.slave.setReal(ins, y + f)
            o.slave.setBoolean(cvr, c)
        a.slave.doStep(t, 2e-3)
        b.slave.doStep(t, 1e-3)
        b.slave.doStep(t + 1e-3, 1e-3)
        assert a.slave.getReal(outs) == b.slave.getReal(outs), (kind, k)
    assert a.slave.getRealStatus(2) == b.slave.getRealStatus(2) == pytest.approx(0.8)
    (w,) = warnings(a)
    assert "2 observer steps" in w and "held" in w
    assert not warnings(b)
    assert not a.log.errors() and not b.log.errors()


@pytest.mark.parametrize("kind", ["plant", "observer"])
def test_fmpy_simulate_fmu_on_its_defaults(default_fmus, kind):
    """fmpy's own master on the DefaultExperiment alone, and at stopTime/500
    (FMUComplianceChecker's and PyFMI's default step, 20 ms here): both run
    to stopTime = 10 s without an error (fmpy raises on any). With its own
    choice of interval (3.2 ms for the plant's stepSize 5e-5) fmpy stops at
    the last output point before stopTime, since the FMUs do not claim
    variable step sizes."""
    from fmpy import simulate_fmu

    for interval in (None, 10.0 / 500):
        res = simulate_fmu(str(default_fmus[kind]), output_interval=interval)
        assert 10.0 - 4e-3 < res["time"][-1] <= 10.0
        if interval is not None:
            assert res["time"][-1] == pytest.approx(10.0)
        assert all(math.isfinite(x) for x in res[res.dtype.names[1]])
