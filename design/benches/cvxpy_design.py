"""The design LMI of design/src/lmi/mod.rs (module docs) through cvxpy + Clarabel,
for the README comparison: reads the JSON files written by
`DESIGN_TABLE=1 DESIGN_EXPORT=DIR cargo bench -p impactobs-design --bench design`
and solves phase 1 (largest margin) and phase 2 (small gains at margin
max(t*/2, -margin)) for each, printing wall times (cvxpy's compilation included)
and Clarabel's own solve times.

usage: python cvxpy_design.py DIR/*.json   (needs cvxpy, clarabel, numpy)
"""
import json
import sys
import time

import cvxpy as cp
import numpy as np


def constraints(d, P, S, L, t):
    nx, m, q = d["nx"], d["m"], d["q"]
    A = np.array(d["A"]).reshape(nx, nx)
    B = np.array(d["B"]).reshape(nx, m)
    C = np.array(d["C"]).reshape(m, nx)
    D = np.array(d["D"]).reshape(m, m)
    G = np.array(d["Gbar"]).reshape(q, nx)
    J = np.array(d["J"]).reshape(q, m)
    mu, delta = d["mu"], d["delta"]
    DD = D + D.T
    Cb = C - L @ G
    X31 = P @ A - S @ G
    X32 = P @ B - S @ J
    M22 = -(DD - L @ J - J.T @ L.T)
    Phi = cp.bmat([
        [-(1 - mu) * P - t * delta * np.eye(nx), -Cb.T, X31.T],
        [-Cb, M22 - t * DD, X32.T],
        [X31, X32, -P - t * delta * np.eye(nx)],
    ])
    sym = (Phi + Phi.T) / 2
    return [sym << 0, P >> delta * np.eye(nx)]


def solve(path):
    d = json.load(open(path))
    nx, m, q = d["nx"], d["m"], d["q"]
    t0 = time.perf_counter()
    c0 = time.process_time()
    P = cp.Variable((nx, nx), symmetric=True)
    S = cp.Variable((nx, q))
    L = cp.Variable((m, q))
    t = cp.Variable()
    p1 = cp.Problem(cp.Minimize(t), constraints(d, P, S, L, t) + [t >= -d["cap"]])
    p1.solve(solver=cp.CLARABEL)
    t1 = time.perf_counter()
    s1 = p1.solver_stats.solve_time
    tstar = t.value
    t2 = max(0.5 * tstar, -d["margin"])
    g = cp.Variable()
    P2 = cp.Variable((nx, nx), symmetric=True)
    S2 = cp.Variable((nx, q))
    L2 = cp.Variable((m, q))
    p2 = cp.Problem(cp.Minimize(g), constraints(d, P2, S2, L2, t2) + [cp.abs(S2) <= g, cp.abs(L2) <= g])
    p2.solve(solver=cp.CLARABEL)
    t2w = time.perf_counter()
    cpu = time.process_time() - c0
    s2 = p2.solver_stats.solve_time
    print(f"{path}: t* = {tstar:.4e} ({p1.status}), g* = {g.value:.4e} ({p2.status}); "
          f"wall phase 1 {t1 - t0:.3f} s, phase 1+2 {t2w - t0:.3f} s (CPU {cpu:.2f} s); clarabel solve {s1:.3f} + {s2:.3f} s")
    sys.stdout.flush()


if __name__ == "__main__":
    for f in sys.argv[1:]:
        solve(f)
