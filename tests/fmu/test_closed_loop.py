"""Closed loops driven by fmpy: plant FMU -> observer FMU, every observer
kind where it applies, estimates compared with the plant state at the time
each estimate refers to (the observer's `estimate_time` output).

References: the plant FMU's own state (nominal model, no noise). Where the
seed's theory promises exact convergence (discrete observers, plant and
observer on the same Paoli-Schatzman step, no friction: §6.3-6.5) the
error must reach round-off; the known-impact-time observers of chapter 5
must be well under 1 % relative error within 2 s (issue 3), and stay so.
"""

import math

import numpy as np
import pytest

from fmuharness import OBSERVERS, closed_loop, estimate_errors, instant_reference, two_mass_force


def chapter7_force(t):
    """Eq. (7.9) with the amplitude modulation of core/src/excitation.rs (A = 1 N)."""
    a = 1.0 * (1.0 + 0.3 * math.sin(2.0 * math.pi * t / 40.0))
    w = 17.0 * math.pi + math.sin(0.2 * math.pi * t)
    return [a * math.sin(w * t)]


SEED_X0 = {"q0[1]": 1.88e-3, "q0[2]": -4.19e-3, "u0[1]": 0.26, "u0[2]": 0.87}


def run(make_fmu, fmus, kind, duration, dt, substeps, force, x0):
    plant = make_fmu(fmus["plant"], name="plant")
    obs = make_fmu(fmus["observer"], name=kind)
    plant.init(dict(x0, h=dt / substeps))
    obs.init({"observer": OBSERVERS[kind], "dt": dt})
    truth, (est,) = closed_loop(plant, [obs], duration, dt, substeps, force)
    n = plant.count("q")
    err = np.array(estimate_errors(truth, est, dt, n, instant_reference(obs, kind, dt, force)))
    x = np.array(truth)
    qmax = np.linalg.norm(x[:, :n], axis=1).max()
    umax = np.linalg.norm(x[:, n:], axis=1).max()
    assert not obs.log.errors(), obs.log.errors()
    return err, qmax, umax


def window(err, t0, t1):
    m = (err[:, 0] >= t0) & (err[:, 0] <= t1)
    assert m.sum() > 10
    return err[m, 1].mean(), err[m, 2].mean(), err[m, 1].max(), err[m, 2].max()


@pytest.mark.parametrize("kind", ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full"])
def test_known_impact_time_observers_converge_on_the_oscillator(make_fmu, default_fmus, kind):
    """Chapter-7 oscillator, truth at 20 kHz, observers at 1 ms from a zero estimate."""
    err, qmax, umax = run(make_fmu, default_fmus, kind, 3.0, 1e-3, 20, chapter7_force, SEED_X0)
    # The start is far off (the seed's u(0) against a zero estimate) ...
    assert err[0, 2] > 0.5 * umax
    # ... and within 2 s the estimate is well under 1 % off, and stays so.
    eq, eu, eq_max, eu_max = window(err, 2.0, 3.0)
    assert eq < 1e-3 * qmax, (eq, qmax)
    assert eu < 1e-3 * umax, (eu, umax)
    assert eu_max < 1e-2 * umax, (eu_max, umax)
    if kind == "tanwani-reduced":
        # It estimates velocities only; its positions are the measured ones (§7.5).
        assert err[:, 1].max() == 0.0


@pytest.mark.parametrize("kind", ["passivity", "extended-passivity"])
def test_passivity_observers_reduce_the_error_on_the_oscillator(make_fmu, default_fmus, kind):
    """The oscillator has friction, which the discrete LCS of chapter 6 lacks,
    so there is no exact convergence: the error must still shrink tenfold."""
    err, qmax, umax = run(make_fmu, default_fmus, kind, 3.0, 1e-3, 20, chapter7_force, SEED_X0)
    first = err[:20, 2].max()
    _, eu, _, _ = window(err, 2.5, 3.0)
    assert eu < 0.1 * first, (eu, first)


@pytest.mark.parametrize(
    "kind,rel",
    [("passivity", 1e-9), ("extended-passivity", 1e-4), ("deadbeat", 1e-9)],
)
def test_discrete_observers_converge_exactly_on_the_two_mass_example(make_fmu, two_mass_fmus, kind, rel):
    """§6.5 case I (y = q): plant and observer share Δt = 1 ms and the model,
    so the error dynamics (6.35)/(6.44) or the deadbeat window are exact."""
    x0 = {"q0[1]": 0.01, "q0[2]": 0.0, "u0[1]": 0.0, "u0[2]": 0.0}
    err, qmax, umax = run(make_fmu, two_mass_fmus, kind, 3.0, 1e-3, 1, two_mass_force, x0)
    # Still off after the first step (Kalman gains pull q hard towards y = q).
    assert err[0, 1] > 0.05 * qmax
    eq, eu, eq_max, eu_max = window(err, 2.5, 3.0)
    assert eq_max < rel * qmax, (eq_max, qmax)
    assert eu_max < rel * umax, (eu_max, umax)


def test_deadbeat_is_exact_right_after_its_window(make_fmu, two_mass_fmus):
    x0 = {"q0[1]": 0.01, "q0[2]": 0.0, "u0[1]": 0.0, "u0[2]": 0.0}
    err, qmax, umax = run(make_fmu, two_mass_fmus, "deadbeat", 0.2, 1e-3, 1, two_mass_force, x0)
    # The window of the two-mass example is a few steps long; from 20 ms on
    # every estimate is the plant state up to round-off.
    late = err[err[:, 0] >= 0.02]
    assert late[:, 1].max() < 1e-9 * qmax and late[:, 2].max() < 1e-9 * umax


@pytest.mark.parametrize("kind", ["extended-passivity", "deadbeat"])
def test_case_II_full_state_from_q1_alone(make_fmu, case2_fmus, kind):
    """§6.5 case II (y = q1 only): the extended passivity observer (and the
    deadbeat observer, whose P-matrix condition holds in case II) recover
    q2, u1 and u2 when plant and observer share Δt."""
    x0 = {"q0[1]": 0.01, "q0[2]": 0.0, "u0[1]": 0.0, "u0[2]": 0.0}
    err, qmax, umax = run(make_fmu, case2_fmus, kind, 3.0, 1e-3, 1, two_mass_force, x0)
    assert err[0, 1] > 0.1 * qmax
    eq, eu, eq_max, eu_max = window(err, 2.5, 3.0)
    assert eq_max < 1e-9 * qmax, (eq_max, qmax)
    assert eu_max < 1e-9 * umax, (eu_max, umax)


def test_case_II_basic_passivity_observer_is_refused(make_fmu, case2_fmus):
    """The basic LMI is infeasible in case II (§6.5), so the FMU carries no
    certified gains and must refuse to run it, saying what to do."""
    obs = make_fmu(case2_fmus["observer"])
    obs.slave.setupExperiment(startTime=0.0)
    obs.set({"observer": OBSERVERS["passivity"]})
    obs.slave.enterInitializationMode()
    assert obs.status(obs.slave.exitInitializationMode) == 3
    (msg,) = [m for s, c, m in obs.log.errors()]
    assert "not certified" in msg and "impactobs fmu --model" in msg and "infeasible" in msg


def test_observers_run_side_by_side_in_one_process(make_fmu, default_fmus):
    """Several instances of both FMUs at once: each observer instance gives the
    same estimates as when it runs alone (no shared state between instances)."""
    kinds = ["tanwani-reduced", "baumann-leine", "extended-passivity"]
    plant = make_fmu(default_fmus["plant"], name="plant")
    plant.init(dict(SEED_X0, h=5e-5))
    observers = []
    for kind in kinds:
        o = make_fmu(default_fmus["observer"], name=kind)
        o.init({"observer": OBSERVERS[kind], "dt": 1e-3})
        observers.append(o)
    _, together = closed_loop(plant, observers, 0.3, 1e-3, 20, chapter7_force)
    for kind, est in zip(kinds, together):
        plant = make_fmu(default_fmus["plant"], name="plant-alone")
        plant.init(dict(SEED_X0, h=5e-5))
        o = make_fmu(default_fmus["observer"], name=kind + "-alone")
        o.init({"observer": OBSERVERS[kind], "dt": 1e-3})
        _, (alone,) = closed_loop(plant, [o], 0.3, 1e-3, 20, chapter7_force)
        assert alone == est, kind
