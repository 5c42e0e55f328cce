"""impactobs.Observer against the observer FMU (driven by fmpy, as a
co-simulation tool would) on the same measurement stream: every estimate
and its time bit for bit, for every observer kind; step() equals run(),
reset and saved states reproduce runs; the GIL is released in run()."""

import re
import threading
import time

import numpy as np
import pytest

from pyharness import MODELS, io, oscillator_fmu, two_mass_fmu  # noqa: F401 (fixtures)
from fmuharness import Fmu

DT = 1e-3


def measurements(io, model, seconds, x0, amp, hz, seed):
    """A noisy stream at DT from a Paoli–Schatzman plant at DT/10: y = G x
    + 2 µm noise, f with 0.05 N noise, contact flags of (t_{k−1}, t_k]."""
    sub, h = 10, DT / 10
    steps = int(round(seconds / h))
    t = np.arange(steps) * h
    force = np.zeros((steps, model.num_inputs))
    force[:, 0] = amp * np.sin(2 * np.pi * hz * t)
    r = io.simulate(model, h, steps, x0=x0, force=force)
    x = np.hstack([r["q"], r["u"]])[::sub]
    rng = np.random.default_rng(seed)
    y = x @ model.output.T + rng.normal(0.0, 2e-6, (len(x), model.num_outputs))
    f = np.vstack([force[::sub], force[-1:]])[: len(x)] + rng.normal(0.0, 0.05, (len(x), model.num_inputs))
    hit = r["impulses"][1:] > 0
    contact = np.zeros((len(x), model.num_constraints), dtype=bool)
    contact[1:] = hit.reshape(-1, sub, model.num_constraints).any(axis=1)
    assert contact.any(), "the stream must contain impacts"
    return np.ascontiguousarray(y), np.ascontiguousarray(f), contact


def fmu_gains(fmu, kind):
    """The gains the observer FMU runs with (its parameters), as a dict."""
    prefix = kind.replace("-", "_")
    pat = re.compile(rf"^{prefix}\.(L\d?|P|mu)(?:\[(\d+),(\d+)\])?$")
    entries = {}
    for name, v in fmu.vars.items():
        m = pat.match(name)
        if m:
            entries.setdefault(m.group(1), []).append((m.group(2), m.group(3), fmu.slave.getReal([v.valueReference])[0]))
    gains = {}
    for g, items in entries.items():
        if items[0][0] is None:
            gains[g] = items[0][2]
        else:
            r = max(int(i) for i, _, _ in items)
            c = max(int(j) for _, j, _ in items)
            a = np.zeros((r, c))
            for i, j, x in items:
                a[int(i) - 1, int(j) - 1] = x
            gains[g] = a
    if "P" in gains and not gains["P"].any():
        gains["P"] = None  # P = 0: the FMU's mark of uncertified gains
    return gains


def fmu_run(path, kind, y, f, contact):
    fmu = Fmu(path, name=kind)
    try:
        from fmuharness import OBSERVERS

        fmu.init({"observer": OBSERVERS[kind], "dt": DT})
        n = fmu.count("q_hat")
        vin = [fmu.vr(v) for v in fmu.names("y", y.shape[1]) + fmu.names("f", f.shape[1])]
        vc = [fmu.vr(v) for v in fmu.names("contact", contact.shape[1])]
        vout = [fmu.vr(v) for v in fmu.names("q_hat", n) + fmu.names("u_hat", n) + ["estimate_time"]]
        rows = []
        for k in range(len(y)):
            fmu.slave.setReal(vin, list(y[k]) + list(f[k]))
            fmu.slave.setBoolean(vc, [bool(c) for c in contact[k]])
            fmu.slave.doStep(k * DT, DT)
            rows.append(fmu.slave.getReal(vout))
        gains = fmu_gains(fmu, kind)
    finally:
        fmu.free()
    rows = np.array(rows)
    return rows[:, -1], rows[:, :-1], gains


CASES = [
    ("oscillator", "simulation"),
    ("oscillator", "baumann-leine"),
    ("oscillator", "tanwani-reduced"),
    ("oscillator", "tanwani-full"),
    ("oscillator", "extended-passivity"),
    ("two-mass", "passivity"),
    ("two-mass", "extended-passivity"),
    ("two-mass", "deadbeat"),
]


@pytest.mark.parametrize("which,kind", CASES)
def test_run_equals_the_fmu_loop_bit_for_bit(io, oscillator_fmu, two_mass_fmu, which, kind):
    if which == "oscillator":
        model, fmu = io.Model.thesis_oscillator(), oscillator_fmu
        y, f, contact = measurements(io, model, 1.5, [1.88e-3, -4.19e-3, 0.26, 0.87], 25.0, 8.5, 1)
    else:
        model, fmu = io.Model.from_file(MODELS / "two-mass.toml"), two_mass_fmu
        y, f, contact = measurements(io, model, 1.5, [0.0, -1e-4, 1.0, 2.0], 10.0, 5.25, 2)
    t_ref, x_ref, gains = fmu_run(fmu, kind, y, f, contact)
    obs = io.Observer(model, kind, DT, gains=gains if kind.endswith("passivity") else None)
    r = obs.run(y, f, contact)
    assert r["x_hat"].shape == (len(y), 2 * model.dof) and r["t"].shape == (len(y),)
    assert np.array_equal(r["t"], t_ref)
    assert np.array_equal(r["x_hat"].view(np.uint64), x_ref.view(np.uint64)), np.abs(r["x_hat"] - x_ref).max()
    # Not trivially equal: the estimate moves away from its zero start.
    assert np.abs(x_ref[-1]).max() > 1e-3


def stream(io):
    model = io.Model.thesis_oscillator()
    return model, *measurements(io, model, 1.0, [1.88e-3, -4.19e-3, 0.26, 0.87], 25.0, 8.5, 3)


@pytest.mark.parametrize("kind", ["tanwani-full", "baumann-leine", "extended-passivity"])
def test_step_reset_and_state_reproduce_run(io, kind):
    model, y, f, c = stream(io)
    obs = io.Observer(model, kind, DT)
    whole = obs.run(y, f, c)
    obs.reset()
    assert obs.samples == 0
    stepped = np.array([obs.step(y[k], f[k], c[k]) for k in range(len(y))])
    assert np.array_equal(stepped, whole["x_hat"])
    assert obs.t == whole["t"][-1]
    # Half a run, saved; the rest from the restored state equals the whole run.
    obs.reset()
    half = len(y) // 2
    obs.run(y[:half], f[:half], c[:half])
    saved, n = obs.get_state(), obs.samples
    other = io.Observer(model, kind, DT)
    other.set_state(saved, samples=n)
    rest = other.run(y[half:], f[half:], c[half:])
    assert np.array_equal(rest["x_hat"], whole["x_hat"][half:])
    assert np.array_equal(rest["t"], whole["t"][half:])


def test_predictor_times_are_one_step_ahead(io):
    """(6.34) predicts x̂_{k+1}: its times lead the samples by dt, as the FMU's estimate_time."""
    model = io.Model.from_file(MODELS / "two-mass.toml")
    obs = io.Observer(model, "passivity", DT)
    r = obs.run(np.zeros((5, 2)), np.zeros((5, 1)))
    assert obs.estimate_offset == 1 and obs.certified is True
    assert np.array_equal(r["t"], np.arange(1, 6) * DT)


def test_run_releases_the_gil(io):
    """While one thread is inside run(), another keeps running Python."""
    model = io.Model.thesis_oscillator()
    n = 400_000
    y = np.zeros((n, 2))
    obs = io.Observer(model, "tanwani-full", DT)
    obs.run(y[:1000])  # warm-up
    done = threading.Event()
    span = {}

    def work():
        t = time.perf_counter()
        obs.run(y)
        span["run"] = time.perf_counter() - t
        done.set()

    th = threading.Thread(target=work)
    gaps, last, busy = [], time.perf_counter(), []
    th.start()
    while not done.is_set():
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
        try:
            obs.samples
        except RuntimeError as e:  # refused, not a deadlock, while run() holds the observer
            busy.append(str(e))
    th.join()
    assert busy and "busy" in busy[0]
    assert obs.samples == 1000 + n
    # Holding the GIL for the whole run would stall this loop for the run's length.
    assert max(gaps) < 0.5 * span["run"], (max(gaps), span["run"])
