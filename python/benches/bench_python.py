"""Cost per step of the Python module against the core's criterion benches
(not part of `make test`; numbers in docs/python.md):

    cargo bench -p impactobs-core --bench observers   # observer_step/<kind>
    cargo bench -p impactobs-core --bench steppers    # step/paoli_schatzman/thesis_oscillator
    .venv/bin/python python/benches/bench_python.py

Observer.run over 1e6 samples (one call: the loop is in Rust) and simulate
of 1e6 Paoli–Schatzman steps into arrays, on the chapter-7 oscillator at
Δt = 1 ms under a 25 N, 8.5 Hz force (the benches use (7.9); both have
impacts and sustained contact). Prints ns per step, the criterion estimate
from target/criterion when it is there, and their ratio.
"""

import json
import math
import resource
import subprocess
import pathlib
import time

import numpy as np

import impactobs as io

REPO = pathlib.Path(__file__).resolve().parents[2]
N = 1_000_000
DT = 1e-3


def criterion_ns(group, name):
    p = REPO / "target" / "criterion" / group / name / "new" / "estimates.json"
    if not p.is_file():
        return None
    return json.loads(p.read_text())["mean"]["point_estimate"]


def best_of(fn, repeat=5):
    """Least CPU time of this process over `repeat` calls: on a shared,
    loaded machine wall time mostly measures the other processes."""
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def best_of_children(fn, repeat=5):
    """Least CPU time (user + system) of the child process fn runs."""
    best = float("inf")
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        fn()
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        best = min(best, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return best


def report(label, seconds, ref):
    ns = seconds / N * 1e9
    line = f"{label:45s} {ns:8.1f} ns/step"
    if ref is not None:
        line += f"   criterion {ref:8.1f} ns/step   ratio {ns / ref:5.2f}"
    print(line, flush=True)


def main():
    model = io.Model.thesis_oscillator()
    t = np.arange(N) * DT
    force = (25.0 * np.sin(2 * np.pi * 8.5 * t))[:, None]
    x0 = [1.88e-3, -4.19e-3, 0.26, 0.87]
    force = np.array([[0.0 + 25.0 * math.sin(2.0 * math.pi * 8.5 * (k * DT))] for k in range(N)])
    sec = best_of(lambda: io.simulate(model, DT, N, x0=x0, force=force))
    report("simulate (paoli-schatzman, 1e6 steps)", sec, criterion_ns("step", "paoli_schatzman_thesis_oscillator"))
    # The same run by the CLI (same sine, as it evaluates it), writing 2 rows:
    # its CPU time is the core's stepping plus a process start.
    cli = REPO / "target" / "release" / "impactobs"
    if cli.is_file():
        def run_cli():
            subprocess.run([str(cli), "simulate", "--dt", str(DT), "--steps", str(N), "--x0", ",".join(map(str, x0)),
                            "--force-sine", "25,8.5", "--every", str(N), "--out", "/dev/null"], check=True, capture_output=True)
        ref = best_of_children(run_cli)
        print(f"{'CLI simulate, same run (CPU of the process)':45s} {ref / N * 1e9:8.1f} ns/step   python/CLI {sec / ref:5.2f}")
    r = io.simulate(model, DT, N, x0=x0, force=force)
    y = np.ascontiguousarray(np.hstack([r["q"], r["u"]])[1:] @ model.output.T)
    f = np.ascontiguousarray(force)
    contact = np.ascontiguousarray(r["impulses"][1:] > 0)
    for kind in ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full"]:
        obs = io.Observer(model, kind, DT)

        def run():
            obs.reset()
            obs.run(y, f, contact)

        report(f"Observer.run {kind} (1e6 samples)", best_of(run), criterion_ns("observer_step", kind))


if __name__ == "__main__":
    main()
