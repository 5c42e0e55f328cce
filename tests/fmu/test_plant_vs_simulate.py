"""The plant FMU driven by fmpy reproduces `impactobs simulate` (a second
path through the same stepper: the CLI's own driver and CSV writer) on the
same model, initial state, input and step, to 1e-12."""

import csv
import math
import subprocess

import numpy as np
import pytest

from fmuharness import THREE_DOF_MODEL, impactobs_bin


def simulate_cli(tmp_path, model, dt, steps, x0, const, sine):
    out = tmp_path / "sim.csv"
    cmd = [
        str(impactobs_bin()), "simulate", "--scheme", "paoli-schatzman", "--dt", repr(dt), "--steps", str(steps),
        "--x0", ",".join(repr(x) for x in x0), "--out", str(out),
    ]
    if model is not None:
        cmd += ["--model", str(model)]
    if const:
        cmd += ["--force-const", ",".join(repr(x) for x in const)]
    if sine:
        cmd += ["--force-sine", f"{sine[0]!r},{sine[1]!r}"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with open(out) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def simulate_fmu(make_fmu, fmus, dt, steps, x0, const, sine):
    p = make_fmu(fmus["plant"])
    n = p.count("q")
    m = p.count("gap")
    s = p.count("f")
    params = {"h": dt}
    params.update({f"q0[{i + 1}]": x0[i] for i in range(n)})
    params.update({f"u0[{i + 1}]": x0[n + i] for i in range(n)})
    p.init(params)
    f_vr = [p.vr(v) for v in p.names("f", s)]
    out_vr = [p.vr(v) for v in p.names("q", n) + p.names("u", n) + p.names("gap", m) + p.names("percussion", m)]
    rows = []
    for k in range(steps + 1):
        t = k * dt
        rows.append([t] + p.slave.getReal(out_vr))
        if k == steps:
            break
        f = list(const) if const else [0.0] * s
        if sine:
            f[0] += sine[0] * math.sin(2.0 * math.pi * sine[1] * t)
        p.slave.setReal(f_vr, f)
        p.slave.doStep(t, dt)
    return np.array(rows)


@pytest.mark.parametrize(
    "case",
    [
        dict(model=None, fmus="default_fmus", dt=5e-5, steps=4000, x0=[1.88e-3, -4.19e-3, 0.26, 0.87], const=[0.3], sine=(1.5, 8.5)),
        dict(model="three", fmus="three_dof_fmus", dt=1e-4, steps=3000, x0=[0.001, 0.0, 0.0, 0.3, -0.4, 0.5], const=[0.5, -0.2], sine=(3.0, 6.0)),
    ],
    ids=["oscillator", "three-dof"],
)
def test_plant_fmu_reproduces_impactobs_simulate(request, tmp_path, make_fmu, case):
    model = case["model"]
    if model == "three":
        model = tmp_path / "three.toml"
        model.write_text(THREE_DOF_MODEL)
    header, cli = simulate_cli(tmp_path, model, case["dt"], case["steps"], case["x0"], case["const"], case["sine"])
    fmus = request.getfixturevalue(case["fmus"])
    fmu = simulate_fmu(make_fmu, fmus, case["dt"], case["steps"], case["x0"], case["const"], case["sine"])
    n = len(case["x0"]) // 2
    m = (fmu.shape[1] - 1 - 2 * n) // 2
    assert header == ["t"] + [f"q{i}" for i in range(1, n + 1)] + [f"u{i}" for i in range(1, n + 1)] + [
        f"g{j}" for j in range(1, m + 1)] + [f"p{j}" for j in range(1, m + 1)]
    assert cli.shape == fmu.shape
    # The run must contain impacts, or it would not test the contact law.
    assert (cli[:, 1 + 2 * n + m:] > 0).any()
    assert np.abs(cli - fmu).max() <= 1e-12
