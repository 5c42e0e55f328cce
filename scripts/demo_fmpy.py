#!/usr/bin/env python3
"""The virtual chapter-7 experiment as an fmpy co-simulation.

    plant FMU (Paoli-Schatzman, 20 kHz) -> sensor noise -> observer FMUs (1 ms)

One observer FMU instance per observer kind, all fed the same noisy
measurements, compared in the layout of the seed's Table 7.2, with a figure
in the manner of Figs. 7.6 and 7.8. Bundle the FMUs first:

    impactobs fmu --out out/fmu
    .venv/bin/python scripts/demo_fmpy.py --fmu-dir out/fmu --out out/demo-fmu

Same experiment parameters as `impactobs compare` (core/src/experiment/):
initial state q(0) = (1.88, -4.19) mm, u(0) = (0.26, 0.87) m/s, zero initial
estimates, excitation (7.9) with phase 17πt + (1 - cos 0.2πt)/(0.2π) and
amplitude 25 N (1 + 0.3 sin(2πt/40 s)), sensor noise σ_q = 2 µm on every
output and σ_f = 0.05 N on the measured force, exact contact signal,
observers at Δt = 1 ms. The difference: the plant here is the FMU, i.e. the
NOMINAL Paoli-Schatzman model (constant restitution 0.056, the model's
friction) at h = 50 µs with the force held over each 50 µs step, whereas
`compare`'s truth is Moreau's midpoint scheme with the velocity-dependent
restitution of Fig. 7.5. The model error left here is the time step (truth
20× finer than the observers) and the noise (numpy's PCG64, so the noise
samples differ from `compare`'s ChaCha8 ones).
"""

import argparse
import ctypes
import json
import math
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests" / "fmu"))
from fmuharness import OBSERVERS, Fmu, measurement_matrix  # noqa: E402

# Table 7.2 order, then the discrete observers of chapter 6.
ORDER = ["baumann-leine", "tanwani-reduced", "tanwani-full", "simulation", "passivity", "extended-passivity", "deadbeat"]
TITLE = {
    "baumann-leine": "Baumann & Leine",
    "tanwani-reduced": "Tanwani (reduced)",
    "tanwani-full": "Tanwani (full)",
    "simulation": "Simulation",
    "passivity": "Passivity",
    "extended-passivity": "Ext. passivity",
    "deadbeat": "Deadbeat",
}
INPUTS = {
    "simulation": ["f"], "baumann-leine": ["f", "chi"], "tanwani-reduced": ["f", "q"], "tanwani-full": ["f", "q"],
    "passivity": ["f", "y"], "extended-passivity": ["f", "y"], "deadbeat": ["f", "y"],
}
# The seed's Table 7.2 (real setup): e_q^rel [%], e_u^rel [%], e_q [mm], e_u [m/s].
SEED = {
    "baumann-leine": (4.8, 4.2, 0.9005, 0.0489),
    "tanwani-reduced": (0.0, 1.8, 0.0, 0.0210),
    "tanwani-full": (0.5, 2.0, 0.0838, 0.0228),
    "simulation": (26.4, 23.7, 4.9639, 0.2749),
}

Q0 = (1.88e-3, -4.19e-3)
U0 = (0.26, 0.87)
DT = 1e-3
SUBSTEPS = 20
AMPLITUDE = 25.0
SIGMA_Q = 2e-6
SIGMA_F = 5e-2


def chapter7_force(t):
    """(7.9) as in core/src/excitation.rs: a(t) sin φ(t), φ = ∫ω dt."""
    phase = 17.0 * np.pi * t + (1.0 - np.cos(0.2 * np.pi * t)) / (0.2 * np.pi)
    return AMPLITUDE * (1.0 + 0.3 * np.sin(2.0 * np.pi * t / 40.0)) * np.sin(phase)


class Raw:
    """Direct ctypes entry points of one FMU instance (the demo's hot loop)."""

    def __init__(self, fmu):
        dll = fmu.slave.dll
        self.c = fmu.slave.component
        self.do_step = dll.fmi2DoStep
        self.do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self.set_real = dll.fmi2SetReal
        self.get_real = dll.fmi2GetReal
        self.set_bool = dll.fmi2SetBoolean
        self.get_bool = dll.fmi2GetBoolean
        for f in (self.set_real, self.get_real, self.set_bool, self.get_bool):
            f.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
        for f in (self.do_step, self.set_real, self.get_real, self.set_bool, self.get_bool):
            f.restype = ctypes.c_int


def vr_array(fmu, names):
    return (ctypes.c_uint * len(names))(*[fmu.vr(n) for n in names])


def check(status, what):
    if status != 0:
        raise RuntimeError(f"{what} returned FMI status {status}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", default="out/fmu", help="directory with impactobs_plant.fmu and impactobs_observer.fmu")
    ap.add_argument("--out", default="out/demo-fmu", help="output directory (table.json, figure)")
    ap.add_argument("--duration", type=float, default=100.0, help="simulated time in s (default 100, as in §7.5)")
    ap.add_argument("--seed", type=int, default=1, help="noise seed")
    args = ap.parse_args()

    fmu_dir = pathlib.Path(args.fmu_dir)
    plant_path, obs_path = fmu_dir / "impactobs_plant.fmu", fmu_dir / "impactobs_observer.fmu"
    for p in (plant_path, obs_path):
        if not p.is_file():
            sys.exit(f"demo_fmpy: {p} not found; bundle the FMUs first: impactobs fmu --out {fmu_dir}")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()

    h = DT / SUBSTEPS
    plant = Fmu(plant_path, name="plant")
    plant.init({"h": h, "q0[1]": Q0[0], "q0[2]": Q0[1], "u0[1]": U0[0], "u0[2]": U0[1]})
    n, m = plant.count("q"), plant.count("contact")

    observers, not_run = {}, {}
    for kind in ORDER:
        o = Fmu(obs_path, name=kind)
        o.slave.setupExperiment(startTime=0.0)
        o.set({"observer": OBSERVERS[kind], "dt": DT})
        o.slave.enterInitializationMode()
        if o.status(o.slave.exitInitializationMode) != 0:
            not_run[kind] = o.log.errors()[-1][2].split("initialisation failed: ", 1)[-1]
            o.free()
            continue
        observers[kind] = o
    if not observers:
        sys.exit("demo_fmpy: no observer could be initialised: " + "; ".join(f"{k}: {v}" for k, v in not_run.items()))
    G = measurement_matrix(next(iter(observers.values())))
    p = len(G)

    steps = int(round(args.duration / DT))
    rng = np.random.default_rng(args.seed)
    y_noise = rng.normal(0.0, SIGMA_Q, size=(steps + 1, p))
    f_noise = rng.normal(0.0, SIGMA_F, size=steps + 1)
    f_fine = chapter7_force(np.arange(steps * SUBSTEPS + 1) * h)

    # Preallocated ctypes buffers and entry points.
    rp = Raw(plant)
    p_x = vr_array(plant, plant.names("q", n) + plant.names("u", n))
    p_f = vr_array(plant, ["f[1]"])
    p_c = vr_array(plant, plant.names("contact", m))
    x_buf = (ctypes.c_double * (2 * n))()
    f_buf = (ctypes.c_double * 1)()
    c_buf = (ctypes.c_int * m)()
    raw = {k: Raw(o) for k, o in observers.items()}
    o_in = {k: vr_array(o, o.names("y", p) + ["f[1]"]) for k, o in observers.items()}
    o_c = {k: vr_array(o, o.names("contact", m)) for k, o in observers.items()}
    o_out = {k: vr_array(o, o.names("q_hat", n) + o.names("u_hat", n) + ["estimate_time"]) for k, o in observers.items()}
    in_buf = (ctypes.c_double * (p + 1))()
    oc_buf = (ctypes.c_int * m)()
    est_buf = (ctypes.c_double * (2 * n + 1))()

    truth = np.zeros((steps + 1, 2 * n))
    # est[kind][j] = estimate of x(t_j): an estimate is filed under the time
    # it refers to (`estimate_time`), so each observer's latency is honoured.
    est = {k: np.full((steps + 2, 2 * n), np.nan) for k in observers}
    for k, o in observers.items():
        check(raw[k].get_real(raw[k].c, o_out[k], 2 * n + 1, est_buf), "fmi2GetReal")
        est[k][0] = est_buf[: 2 * n]
    contact = [0] * m
    impacts = 0
    t_loop = time.perf_counter()
    report = max(steps // 10, 1)
    for k in range(steps + 1):
        t = k * DT
        check(rp.get_real(rp.c, p_x, 2 * n, x_buf), "plant fmi2GetReal")
        x = truth[k]
        x[:] = x_buf[:]
        for i in range(p):
            in_buf[i] = sum(G[i][j] * x[j] for j in range(2 * n)) + y_noise[k, i]
        in_buf[p] = f_fine[k * SUBSTEPS] + f_noise[k]
        for j in range(m):
            oc_buf[j] = contact[j]
        for kind, r in raw.items():
            r.set_real(r.c, o_in[kind], p + 1, in_buf)
            r.set_bool(r.c, o_c[kind], m, oc_buf)
            check(r.do_step(r.c, t, DT, 1), f"{kind} fmi2DoStep at t = {t}")
            r.get_real(r.c, o_out[kind], 2 * n + 1, est_buf)
            est[kind][int(round(est_buf[2 * n] / DT))] = est_buf[: 2 * n]
        if k == steps:
            break
        contact = [0] * m
        for s in range(SUBSTEPS):
            i = k * SUBSTEPS + s
            f_buf[0] = f_fine[i]
            rp.set_real(rp.c, p_f, 1, f_buf)
            check(rp.do_step(rp.c, i * h, h, 1), f"plant fmi2DoStep at t = {i * h}")
            rp.get_bool(rp.c, p_c, m, c_buf)
            for j in range(m):
                if c_buf[j] and not contact[j]:
                    contact[j] = 1
        impacts += any(contact)
        if k % report == 0 and k:
            print(f"  {100 * k // steps:3d} %  t = {t:6.1f} s  ({time.perf_counter() - t_loop:.1f} s)", flush=True)
    loop_time = time.perf_counter() - t_loop

    # Performance measures (7.6), (7.7) over every sample with an estimate.
    q_norm = np.linalg.norm(truth[:, :n], axis=1)
    u_norm = np.linalg.norm(truth[:, n:], axis=1)
    rows = []
    for kind in ORDER:
        if kind not in observers:
            continue
        e = est[kind][: steps + 1]
        ok = ~np.isnan(e[:, 0])
        eq = np.linalg.norm(e[ok, :n] - truth[ok, :n], axis=1)
        eu = np.linalg.norm(e[ok, n:] - truth[ok, n:], axis=1)
        rows.append({
            "observer": kind,
            "inputs": INPUTS[kind],
            "e_q": float(eq.mean()),
            "e_u": float(eu.mean()),
            "e_q_rel": float(eq.mean() / q_norm.max()),
            "e_u_rel": float(eu.mean() / u_norm.max()),
            "samples": int(ok.sum()),
        })

    print()
    print(f"Virtual chapter-7 experiment through FMUs (fmpy): {args.duration:g} s, plant FMU (nominal Paoli-Schatzman) "
          f"at {1 / h / 1e3:.0f} kHz, observer FMUs at Δt = {DT} s, noise σ_q = {SIGMA_Q:.1e} m, σ_f = {SIGMA_F:.1e} N, "
          f"seed {args.seed}; {impacts} observer steps with contact")
    w = 18
    print(f"{'':<14}" + "".join(f"{TITLE[r['observer']]:>{w}}" for r in rows))
    print(f"{'Inputs':<14}" + "".join(f"{', '.join(r['inputs']):>{w}}" for r in rows))
    print(f"{'Estimates':<14}" + "".join(f"{'u^' if r['observer'] == 'tanwani-reduced' else 'q^, u^':>{w}}" for r in rows))
    print(f"{'e_q^rel [%]':<14}" + "".join(f"{100 * r['e_q_rel']:>{w}.3f}" for r in rows))
    print(f"{'e_u^rel [%]':<14}" + "".join(f"{100 * r['e_u_rel']:>{w}.3f}" for r in rows))
    print(f"{'e_q [mm]':<14}" + "".join(f"{1e3 * r['e_q']:>{w}.4f}" for r in rows))
    print(f"{'e_u [m/s]':<14}" + "".join(f"{r['e_u']:>{w}.4f}" for r in rows))
    print()
    print("Seed's Table 7.2 (real setup) for the first four columns:")
    for i, label in enumerate(["e_q^rel [%]", "e_u^rel [%]", "e_q [mm]", "e_u [m/s]"]):
        print(f"{label:<14}" + "".join(f"{(str(SEED[r['observer']][i]) if r['observer'] in SEED else '-'):>{w}}" for r in rows))
    print("(Tanwani reduced outputs the measured positions: its e_q is the position noise.)")
    for kind, reason in not_run.items():
        print(f"not run: {kind}: {reason}")

    wall = time.perf_counter() - wall0
    obs_steps = (steps + 1) * len(observers)
    plant_steps = steps * SUBSTEPS
    print(f"\nwall time {wall:.1f} s (co-simulation loop {loop_time:.1f} s: {plant_steps} plant doSteps and "
          f"{obs_steps} observer doSteps through fmpy/ctypes)")

    (out / "table.json").write_text(json.dumps({
        "source": "scripts/demo_fmpy.py (FMUs driven by fmpy)",
        "duration": args.duration, "dt": DT, "plant_h": h, "seed": args.seed,
        "sigma_q": SIGMA_Q, "sigma_f": SIGMA_F,
        "rows": rows, "not_run": not_run, "wall_time_s": wall,
    }, indent=2))
    figure(out / "fmpy_demo.png", truth, est, rows, n, steps)
    print(f"wrote {out / 'table.json'} and {out / 'fmpy_demo.png'}")


def figure(path, truth, est, rows, n, steps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(steps + 1) * DT
    kinds = [r["observer"] for r in rows]
    fig, ax = plt.subplots(3, 1, figsize=(10, 10))
    first = t <= min(0.3, t[-1])
    ax[0].plot(t[first], 1e3 * truth[first, 1], "k", lw=2, label="plant (truth)")
    ax[1].plot(t[first], truth[first, n + 1], "k", lw=2, label="plant (truth)")
    for k in kinds:
        e = est[k][: steps + 1]
        ax[0].plot(t[first], 1e3 * e[first, 1], lw=1, label=TITLE[k])
        ax[1].plot(t[first], e[first, n + 1], lw=1, label=TITLE[k])
    ax[0].set_ylabel("q2 [mm]")
    ax[1].set_ylabel("u2 [m/s]")
    ax[1].set_xlabel("t [s] (initial transient, cf. Fig. 7.6)")
    ax[0].legend(fontsize=7, ncol=2)
    window = max(int(round(1.0 / DT)), 1)
    for k in kinds:
        e = est[k][: steps + 1]
        err = np.linalg.norm(e[:, n:] - truth[:, n:], axis=1)
        err = np.where(np.isnan(err), 0.0, err)
        if len(err) >= window:
            mov = np.convolve(err, np.ones(window) / window, mode="valid")
            ax[2].semilogy(t[window - 1:], mov, lw=1, label=TITLE[k])
    ax[2].set_ylabel("e_u^mov [m/s] (1 s window, 7.8)")
    ax[2].set_xlabel("t [s] (cf. Fig. 7.8)")
    ax[2].legend(fontsize=7, ncol=2)
    fig.suptitle("impactobs FMUs in fmpy: plant FMU → noise → observer FMUs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
