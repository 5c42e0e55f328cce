#!/usr/bin/env python3
"""Issue 17's "must show" sweeps: estimation off the tuning bench.

Runs the built CLIs (`impactobs compare`, `impactobs design`,
`impactobs-lcm replay`) with their defaults and writes the tables of
docs/sweeps.md from the runs' own output:

  a  measurements: y = q, q1, q2, q1 + q2, q1 - 0.5 q2 and N seeded random
     rows [a, b, 0, 0] that pass the observability test, each seed, at
     every --dts (compare --dt LIST): open loop against the default
     chapter-6 design, and the failures of every design compare offers;
  b  truths that differ from the model (compare's --truth-*-scale and
     --noise-scale), y = q and y = q1, through compare and through
     impactobs-lcm replay of a 20 kHz measurement log of the same truth;
  c  the 20 kHz stream replayed at 1 ms with the node's defaults (and
     with --decimate last) against compare at 1 ms, every observer;
  d  the diagnoses of docs/sweeps.md: single cases through compare --dump,
     their velocity error split by phase (--diagnose runs one such case).

Every run's output is cached under --out (a rerun skips what is done:
compare's table.json, the replays' replay_*.json, the diagnoses'
diagnosis.md); the tables name the commits the runs were made at.
Standard library and numpy only.

  .venv/bin/python scripts/sweep_estimation.py --parts a,b,c,d --seeds 1-5 \
      --outputs 20 --duration 100 --jobs 2 --update-doc docs/sweeps.md
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
BASE_MODEL = REPO / "core" / "models" / "thesis-oscillator.toml"
CHAPTER6 = ("passivity", "extended-passivity", "deadbeat")
PASSIVITY_TYPE = ("passivity", "extended-passivity")
ALL_KINDS = ("simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity", "deadbeat")
FINE_DT = 5e-5  # the truth's step: the 20 kHz stream the LCM node replays
GRID_DT = 1e-3  # every error is taken on the 1 ms grid, as compare does
TRANSIENT_END = 1.0  # compare's after-transient window t >= 1 s

# The fixed measurements of part a: (--fixed key, name, output matrix G).
FIXED = [("q", "q", [[1, 0, 0, 0], [0, 1, 0, 0]]), ("q1", "q1", [[1, 0, 0, 0]]), ("q2", "q2", [[0, 1, 0, 0]]),
         ("q1+q2", "q1 + q2", [[1, 1, 0, 0]]), ("q1-0.5q2", "q1 − 0.5 q2", [[1, -0.5, 0, 0]])]
BC_OUTPUTS = {"q": [[1, 0, 0, 0], [0, 1, 0, 0]], "q1": [[1, 0, 0, 0]]}

# The truths of part b: compare's perturbation flags (the observers keep the
# nominal model and noise levels).
TRUTHS = [
    ("nominal", "nominal", []),
    ("mass", "masses +3 %", ["--truth-mass-scale", "1.03"]),
    ("stiffness", "stiffness −3 %", ["--truth-stiffness-scale", "0.97"]),
    ("friction", "friction ×0.5", ["--truth-friction-scale", "0.5"]),
    ("restitution", "restitution ×2", ["--truth-restitution-scale", "2"]),
    ("noise", "noise ×2.5", ["--noise-scale", "2.5"]),
    ("all", "all at once", ["--truth-mass-scale", "1.03", "--truth-stiffness-scale", "0.97", "--truth-friction-scale", "0.5",
                            "--truth-restitution-scale", "2", "--noise-scale", "2.5"]),
]

# docs/sweeps.md's generated part lies between these lines (--update-doc).
BEGIN, END = "<!-- sweep tables: begin -->", "<!-- sweep tables: end -->"

# --- LCM wire format (lcm-bridge/lcmtypes, the lcm-logger file format) -------
# lcm-gen's fingerprints of impactobs.measurement_t and state_estimate_t (the
# node drops messages with another one as `fingerprint`, so a wrong constant
# shows as a replay that uses nothing).
MEASUREMENT_FINGERPRINT = 0x9AC80966620A44C3
LOG_SYNC = 0xEDA1DA01
MEAS_CHANNEL = b"IMPACTOBS_MEASUREMENT"


def write_measurement_log(path: Path, t: np.ndarray, y: np.ndarray, f: np.ndarray, contact: np.ndarray) -> None:
    """measurement_t events, one per sample (utime = t in µs), as lcm-logger writes them."""
    n, p, s, m = len(t), y.shape[1], f.shape[1], contact.shape[1]
    payload = [("fp", ">u8"), ("utime", ">i8"), ("p", ">i4"), ("y", ">f8", (p,)), ("s", ">i4"), ("f", ">f8", (s,)),
               ("m", ">i4"), ("c", "i1", (m,))]
    size = 8 + 8 + 4 + 8 * p + 4 + 8 * s + 4 + m
    dt = np.dtype([("sync", ">u4"), ("ev", ">i8"), ("ts", ">i8"), ("chlen", ">i4"), ("dlen", ">i4"),
                   ("ch", f"S{len(MEAS_CHANNEL)}")] + payload)
    a = np.zeros(n, dtype=dt)
    utime = np.rint(t * 1e6).astype(np.int64)
    a["sync"], a["ev"], a["ts"], a["chlen"], a["dlen"], a["ch"] = LOG_SYNC, np.arange(n), utime, len(MEAS_CHANNEL), size, MEAS_CHANNEL
    a["fp"], a["utime"], a["p"], a["y"], a["s"], a["f"], a["m"], a["c"] = MEASUREMENT_FINGERPRINT, utime, p, y, s, f, m, contact != 0
    a.tofile(path)


def read_estimate_log(path: Path) -> dict:
    """state_estimate_t events of a replay's output log: utime, q, u, estimate_offset, resets."""
    data = path.read_bytes()
    out = {"utime": [], "q": [], "u": [], "offset": [], "resets": []}
    i = 0
    while i < len(data):
        sync, _ev, _ts, chlen, dlen = struct.unpack_from(">IqqII", data, i)
        if sync != LOG_SYNC:
            raise ValueError(f"{path}: no sync word at byte {i}")
        j = i + 28 + chlen
        _fp, utime, n = struct.unpack_from(">Qqi", data, j)
        j += 20
        q = struct.unpack_from(f">{n}d", data, j)
        u = struct.unpack_from(f">{n}d", data, j + 8 * n)
        j += 16 * n
        _obs, offset, _seq, _missed, _dropped, _step_ns, resets = struct.unpack_from(">bbqiqqi", data, j)
        out["utime"].append(utime)
        out["q"].append(q)
        out["u"].append(u)
        out["offset"].append(offset)
        out["resets"].append(resets)
        i += 28 + chlen + dlen
    return {k: np.array(v) for k, v in out.items()}


# --- (7.7), as compare computes it ---------------------------------------------
def rel_errors(tq: np.ndarray, tu: np.ndarray, eq: np.ndarray, eu: np.ndarray) -> dict:
    """(7.6)-(7.7): mean error norm over the instants, relative to the largest true norm there."""
    nq = np.linalg.norm(tq - eq, axis=1)
    nu = np.linalg.norm(tu - eu, axis=1)
    return {"e_q_rel": float(nq.mean() / np.linalg.norm(tq, axis=1).max()),
            "e_u_rel": float(nu.mean() / np.linalg.norm(tu, axis=1).max())}


def evaluate_estimates(est: dict, truth_t: np.ndarray, truth_q: np.ndarray, truth_u: np.ndarray, dt: float) -> dict:
    """The replay's estimates against the truth at the instant each states
    (utime + estimate_offset·dt), on the 1 ms grid: whole run and t >= 1 s."""
    t_est = est["utime"] * 1e-6 + est["offset"] * dt
    k = np.rint(t_est / GRID_DT).astype(np.int64)
    on_grid = np.abs(t_est - k * GRID_DT) < 1e-7
    inside = on_grid & (k >= 0) & (k < len(truth_t))
    k, q, u = k[inside], est["q"][inside], est["u"][inside]
    if len(k) == 0:
        raise ValueError("no estimate on the truth's 1 ms grid")
    res = {"whole": rel_errors(truth_q[k], truth_u[k], q, u), "instants": int(len(k))}
    late = truth_t[k] >= TRANSIENT_END - 0.5 * GRID_DT
    res["after"] = rel_errors(truth_q[k][late], truth_u[k][late], q[late], u[late])
    res["finite"] = bool(np.isfinite(est["q"]).all() and np.isfinite(est["u"]).all())
    return res


# --- running things --------------------------------------------------------------
class Runner:
    def __init__(self, args):
        self.bin = Path(args.bin_dir).resolve()
        self.out = Path(args.out).resolve()
        self.duration = args.duration
        self.lock = threading.Lock()
        self.done = 0
        self.total = 0  # grows as runs are queued
        self.t0 = time.time()
        self.compare_help = self.run([str(self.bin / "impactobs"), "compare", "--help"]).stdout
        self.node_help = self.run([str(self.bin / "impactobs-lcm"), "replay", "--help"]).stdout
        self.commit = commit()
        self.commits: set[str] = set()

    @staticmethod
    def run(cmd, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, **kw)

    def used(self, commit: str):
        """Records the commit a result (cached or new) was made at."""
        with self.lock:
            self.commits.add(commit)

    def add(self, n: int):
        with self.lock:
            self.total += n

    def note(self, what: str, cached: bool, secs: float = 0.0):
        with self.lock:
            self.done += 1
            el = time.time() - self.t0
            print(f"[{self.done}/{self.total}] {what}: {'cached' if cached else f'{secs:.0f} s'} ({el:.0f} s elapsed)", flush=True)

    def compare(self, out: Path, model: Path, seed: int, dts: list[float], extra: list[str], observers: list[str] | None,
                what: str) -> dict:
        """One `impactobs compare` run; its table.json (cached)."""
        table = out / "table.json"
        if table.exists():
            self.used(json.loads((out / "command.json").read_text())["commit"])
            self.note(what, True)
            return json.loads(table.read_text())
        out.mkdir(parents=True, exist_ok=True)
        cmd = [str(self.bin / "impactobs"), "compare", "--model", str(model), "--seed", str(seed), "--duration", f"{self.duration:g}",
               "--dt", ",".join(f"{d:g}" for d in dts), "--out", str(out / "run"), "--progress-every", "1e9"] + extra
        if observers and "--observers" in self.compare_help:
            cmd += ["--observers", ",".join(observers)]
        t = time.time()
        r = self.run(cmd)
        if r.returncode != 0:
            raise RuntimeError(f"{what}: {' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
        # The table and the printed report; the figures are not needed.
        shutil.move(str(out / "run" / "table.json"), table)
        (out / "stdout.txt").write_text(r.stdout)
        (out / "command.json").write_text(json.dumps({"command": cmd, "commit": self.commit, "seconds": time.time() - t}))
        shutil.rmtree(out / "run", ignore_errors=True)
        self.used(self.commit)
        self.note(what, False, time.time() - t)
        return json.loads(table.read_text())


def rust_e(x: float) -> str:
    """x as Rust's `{:e}` writes it (compare's dump file names: 5e-5, 1e-3, 2.5e-4)."""
    import decimal
    _, digits, exp = decimal.Decimal(repr(float(x))).normalize().as_tuple()
    d = "".join(map(str, digits))
    return f"{d[0]}{'.' + d[1:] if len(d) > 1 else ''}e{exp + len(d) - 1}"


def commit() -> str:
    r = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, cwd=REPO)
    h = r.stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    return h + ("+uncommitted" if dirty else "")


def model_file(dirpath: Path, name: str, row: list[list[float]]) -> Path:
    """The thesis oscillator with the output matrix `row` (the model file's [measurement])."""
    text = BASE_MODEL.read_text()
    line = "output = [" + ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in row) + "]"
    new, count = re.subn(r"^output = .*$", line, text, flags=re.M)
    if count != 1:
        raise RuntimeError(f"{BASE_MODEL}: expected one `output = ` line, found {count}")
    new = re.sub(r'^name = ".*"$', f'name = "thesis-oscillator-{slug(name)}"', new, count=1, flags=re.M)
    dirpath.mkdir(parents=True, exist_ok=True)
    path = dirpath / f"{slug(name)}.toml"
    if not path.exists() or path.read_text() != new:
        path.write_text(new)
    return path


def slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", name.replace("−", "-").replace("×", "x").replace("%", "pc")).strip("_")


def observable(runner: Runner, model: Path) -> tuple[bool, str]:
    """The observability test `impactobs design` reports (rank of the
    observability matrix of the LCS's linear part = number of states)."""
    r = runner.run([str(runner.bin / "impactobs"), "design", "--model", str(model), "--observer", "passivity", "--dt", "1e-3", "--json"])
    if r.returncode != 0:
        return False, r.stderr.strip()[-300:]
    o = json.loads(r.stdout)["observability"]
    return o["rank"] == o["states"], f"rank {o['rank']} of {o['states']}"


def measurements(runner: Runner, fixed_keys: list[str], n_random: int, draw_seed: int) -> tuple[list[tuple[str, list]], list[str]]:
    """The fixed rows and n_random seeded draws [a, b, 0, 0] (a, b uniform in
    [-1, 1], scaled so that max(|a|, |b|) = 1, like the fixed rows) that
    pass the observability test; the draws that failed are returned too."""
    fixed = [(name, row) for key, name, row in FIXED if key in fixed_keys]
    rng = np.random.default_rng(draw_seed)
    out, skipped = list(fixed), []
    mdir = runner.out / "models"
    while sum(1 for n, _ in out if n.startswith("r")) < n_random:
        ab = rng.uniform(-1.0, 1.0, 2)
        ab = ab / np.abs(ab).max()
        a, b = (float(f"{x:.4f}") for x in ab)
        name = f"r{len(out) - len(fixed) + 1:02d} [{a:+.4f}, {b:+.4f}]"
        ok, why = observable(runner, model_file(mdir, name, [[a, b, 0, 0]]))
        if ok:
            out.append((name, [[a, b, 0, 0]]))
        else:
            skipped.append(f"[{a:+.4f}, {b:+.4f}]: {why}")
            if len(skipped) > 10 * max(n_random, 1):
                raise RuntimeError(f"too many draws fail the observability test: {skipped[:5]}")
    return out, skipped


def help_text(bin_dir: Path) -> str:
    """`impactobs-lcm replay --help`."""
    return subprocess.run([str(Path(bin_dir) / "impactobs-lcm"), "replay", "--help"], capture_output=True, text=True).stdout


def node_default_objective_from(node_help: str) -> str:
    """The node's default design from its help text: the `--objective`
    default ("[default: X]" from clap, or "Default: X" in the text)."""
    m = re.search(r"--objective <OBJECTIVE>(.*?)(?=\n\s+-{1,2}[a-zA-Z]|\Z)", node_help, flags=re.S)
    block = m.group(1) if m else ""
    d = re.search(r"\[default: ([a-z-]+)\]", block) or re.search(r"Default: ([a-z-]+)", block)
    if not d:
        raise RuntimeError("impactobs-lcm replay --help names no --objective default")
    return d.group(1)


def node_default_objective(runner: Runner) -> str:
    return node_default_objective_from(runner.node_help)


def default_rows(table: dict, dt: float, objective: str) -> dict:
    """The default chapter-6 design's rows at dt: rows table.json marks
    "default" if it does, else each passivity-type observer with the node's
    default objective — for kalman, the small-gains row where the Kalman
    one was refused, as the node's default design falls back
    (design::defaults::default_design). {kind: row or None}."""
    rows = [r for r in table["rows"] if r["dt"] == dt]
    marked = [r for r in rows if r.get("default") and r["observer"] in CHAPTER6]
    if marked:
        return {r["observer"]: r for r in marked}
    out = {}
    for k in PASSIVITY_TYPE:
        r = next((r for r in rows if r["observer"] == k and r["objective"] == objective), None)
        refused = any(x["observer"] == k and x["objective"] == objective and x["dt"] == dt and not x["reason"].startswith("diverged")
                      for x in table["not_run"])
        if r is None and refused and objective == "kalman":
            r = next((r for r in rows if r["observer"] == k and r["objective"] == "small-gains"), None)
        out[k] = r
    return out


def failures(table: dict, dt: float) -> dict:
    """Every chapter-6 design at dt: diverged, non-finite, guard restarts, refused."""
    nr = [r for r in table["not_run"] if r["dt"] == dt and r["observer"] in CHAPTER6]
    div = [r for r in nr if r["reason"].startswith("diverged")]
    return {
        "diverged": sum(1 for r in div if "non-finite" not in r["reason"]),
        "non_finite": sum(1 for r in div if "non-finite" in r["reason"]),
        "resets": sum(int(r.get("resets", 0)) for r in table["rows"] if r["dt"] == dt and r["observer"] in CHAPTER6),
        "refused": len(nr) - len(div),
        "offered": len(nr) + sum(1 for r in table["rows"] if r["dt"] == dt and r["observer"] in CHAPTER6),
        "diverged_names": [f"{r['observer']}:{r['objective']}" for r in div],
    }


def row_of(table: dict, kind: str, dt: float, objective=None) -> dict | None:
    return next((r for r in table["rows"] if r["observer"] == kind and r["dt"] == dt and r["objective"] == objective), None)


def best_chapter6(table: dict, dt: float, key: str) -> dict | None:
    rows = [r for r in table["rows"] if r["dt"] == dt and r["observer"] in CHAPTER6]
    return min(rows, key=lambda r: r[key]) if rows else None


def label(r: dict | None) -> str:
    if r is None:
        return "—"
    short = {"passivity": "P", "extended-passivity": "E", "deadbeat": "D"}.get(r["observer"], r["observer"])
    return short + (f" {r['objective']}" if r.get("objective") else "")


def pct(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    x *= 100
    return f"{x:.3f}" if x < 10 else (f"{x:.1f}" if x < 1e4 else f"{x:.1e}")


# --- part a ---------------------------------------------------------------------
def part_a(runner: Runner, args, pool) -> dict:
    meas, skipped = measurements(runner, args.fixed, args.outputs, args.draw_seed)
    print(f"part a: {len(meas)} measurements ({len(skipped)} draws failed the observability test)", flush=True)
    observers = list(CHAPTER6)  # open loop always runs
    futs = {}
    runner.add(len(meas) * len(args.seeds))
    for name, row in meas:
        model = model_file(runner.out / "models", name, row)
        for seed in args.seeds:
            out = runner.out / f"d{args.duration:g}" / "a" / slug(name) / f"seed{seed}"
            futs[(name, seed)] = pool.submit(runner.compare, out, model, seed, args.dts, [], observers, f"a {name} seed {seed}")
    tables = {}
    for k, f in futs.items():
        try:
            tables[k] = f.result()
        except RuntimeError as e:  # a compare that failed as a whole: a result too
            print(f"FAILED: {e}", flush=True)
            tables[k] = {"error": str(e).splitlines()[-1], "rows": [], "not_run": []}
    return {"measurements": meas, "skipped": skipped, "tables": tables}


def summarize_a(res: dict, args, objective: str) -> tuple[str, dict]:
    lines, claims = [], {"lose": [], "fail": []}
    dflt = f"default design ({objective})" if objective else "default design"
    for dt in args.dts:
        for window, key in (("whole run, (7.7) as the seed defines it", "e_u_rel"), ("t ≥ 1 s, relative to that window's maximum", "e_u_rel_after_transient")):
            lines.append(f"\n**Δt = {dt:g} s, e_u^rel [%] over the {window}**: mean over seeds (worst)\n")
            head = ["measurement", "open loop", f"passivity, {dflt}", f"extended, {dflt}", "best chapter-6 row (mean)", "diverged / non-finite / restarts / refused (of offered)", "loses to open loop"]
            if objective != "kalman":
                head[4:4] = ["passivity, kalman", "extended, kalman"]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "---|" * len(head))
            for name, _ in res["measurements"]:
                tabs = [res["tables"][(name, s)] for s in args.seeds]
                errs = [t["error"] for t in tabs if "error" in t]
                if errs:
                    lines.append(f"| {name} | **compare failed** ({len(errs)} of {len(tabs)} seeds): {errs[0][:120]} |" + " |" * (len(head) - 2))
                    claims["fail"].append((name, dt, errs))
                    continue
                ol = [row_of(t, "simulation", dt)[key] for t in tabs]

                def cell(kind, obj=None, use_default=False):
                    vals = []
                    for t in tabs:
                        r = default_rows(t, dt, objective).get(kind) if use_default else row_of(t, kind, dt, obj)
                        vals.append(r[key] if r else float("nan"))
                    return vals

                def fmt(vals):
                    if all(not math.isfinite(v) for v in vals):
                        return "not run"
                    miss = sum(1 for v in vals if not math.isfinite(v))
                    ok = [v for v in vals if math.isfinite(v)]
                    return f"{pct(np.mean(ok))} ({pct(max(ok))})" + (f", {miss} not run" if miss else "")

                pdef, edef = cell("passivity", use_default=True), cell("extended-passivity", use_default=True)
                cells = [name, f"{pct(np.mean(ol))} ({pct(max(ol))})", fmt(pdef), fmt(edef)]
                if objective != "kalman":
                    cells += [fmt(cell("passivity", "kalman")), fmt(cell("extended-passivity", "kalman"))]
                # The best chapter-6 design by its mean over seeds.
                designs = {}
                for t in tabs:
                    for r in t["rows"]:
                        if r["dt"] == dt and r["observer"] in CHAPTER6:
                            designs.setdefault(label(r), []).append(r[key])
                best = min(((np.mean(v), k) for k, v in designs.items() if len(v) == len(tabs)), default=None)
                cells.append(f"{best[1]} {pct(best[0])}" if best else "—")
                fl = [failures(t, dt) for t in tabs]
                tot = {k: sum(f[k] for f in fl) for k in ("diverged", "non_finite", "resets", "refused", "offered")}
                cells.append(f"{tot['diverged']} / {tot['non_finite']} / {tot['resets']} / {tot['refused']} ({tot['offered']})")
                lose = []
                for kind, vals in (("P", pdef), ("E", edef)):
                    n = sum(1 for v, o in zip(vals, ol) if not (math.isfinite(v) and v < o))
                    if n:
                        lose.append(f"**{kind}** {n}/{len(tabs)}")
                        claims["lose"].append((name, dt, key, kind, n))
                cells.append(", ".join(lose) if lose else "no")
                if tot["diverged"] or tot["non_finite"]:
                    claims["fail"].append((name, dt, [n for f in fl for n in f["diverged_names"]]))
                lines.append("| " + " | ".join(cells) + " |")
    lines[:0] = overview_a(res, args, objective)
    lines.append("")
    lines.append("P, E: the passivity (6.34) and extended (6.42) observers with the default design; "
                 "\"loses\": seeds on which that row is not below open loop (or did not run). "
                 "Restarts: the divergence guard's (compare's `resets`), summed over the designs and seeds.")
    return "\n".join(lines), claims


def overview_a(res: dict, args, objective: str) -> list[str]:
    """Per Δt and window: on how many measurements a row loses to open loop on
    some seed (not below it, or not run), naming them when few."""
    meas = [n for n, _ in res["measurements"]]
    cols = [("passivity, default", "passivity", None), ("extended, default", "extended-passivity", None),
            ("passivity, kalman", "passivity", "kalman"), ("extended, kalman", "extended-passivity", "kalman"),
            ("every chapter-6 design", None, None)]
    out = [f"\n**Overview**: measurements (of {len(meas)}) on which the row is not below open loop on at least one of "
           f"{len(args.seeds)} seed(s) (or did not run); the default design is `{objective}`\n",
           "| Δt, window | " + " | ".join(c[0] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    for dt in args.dts:
        for wname, key in (("whole run", "e_u_rel"), ("t ≥ 1 s", "e_u_rel_after_transient")):
            cells = [f"{dt:g} s, {wname}"]
            for _, kind, obj in cols:
                losers = []
                for name in meas:
                    for seed in args.seeds:
                        t = res["tables"][(name, seed)]
                        if "error" in t:
                            losers.append(name)
                            break
                        ol = row_of(t, "simulation", dt)[key]
                        if kind is None:
                            b = best_chapter6(t, dt, key)
                            r = b
                        elif obj is None:
                            r = default_rows(t, dt, objective).get(kind)
                        else:
                            r = row_of(t, kind, dt, obj)
                        if r is None or not r[key] < ol:
                            losers.append(name)
                            break
                cells.append(f"{len(losers)}" + (f": {', '.join(l.split(' [')[0] for l in losers)}" if 0 < len(losers) <= 8 else ""))
            out.append("| " + " | ".join(cells) + " |")
    return out


# --- parts b and c: compare and the node on the same truth -----------------------------
def truth_log(runner: Runner, base: Path, model: Path, seed: int, extra: list[str], what: str) -> Path:
    """A 20 kHz measurement log and the 1 ms truth of the experiment compare
    runs with these flags (compare --dt 1e-3,5e-5 --dump: the same 20 kHz
    truth at both rates, own noise draws per rate)."""
    log, truth = base / "measurements_20khz.lcmlog", base / "truth_1ms.npy"
    if log.exists() and truth.exists():
        return log
    dump = base / "dump"
    shutil.rmtree(base / "dumprun", ignore_errors=True)  # its cached table has no dump
    runner.compare(base / "dumprun", model, seed, [GRID_DT, FINE_DT], extra + ["--dump", str(dump)], ["simulation"], what + " (20 kHz dump)")
    fine = np.loadtxt(dump / f"truth_dt{rust_e(FINE_DT)}.csv", delimiter=",", skiprows=1)
    coarse = np.loadtxt(dump / f"truth_dt{rust_e(GRID_DT)}.csv", delimiter=",", skiprows=1)
    # The same truth at both rates (compare's promise the replay relies on).
    sub = fine[::round(GRID_DT / FINE_DT)]
    if not (sub.shape == coarse.shape and np.array_equal(sub[:, 1:], coarse[:, 1:]) and np.allclose(sub[:, 0], coarse[:, 0], rtol=0, atol=1e-9)):
        raise RuntimeError(f"{what}: the 20 kHz truth is not the 1 ms truth at the 1 ms instants")
    del fine
    np.save(truth, coarse)
    mpath = dump / f"measurements_dt{rust_e(FINE_DT)}.csv"
    head = mpath.open().readline().strip().split(",")
    meas = np.loadtxt(mpath, delimiter=",", skiprows=1)
    cols = lambda prefix: [i for i, h in enumerate(head) if re.fullmatch(prefix + r"\d+", h)]
    tmp = log.with_suffix(".tmp")
    write_measurement_log(tmp, meas[:, 0], meas[:, cols("y")], meas[:, cols("f")], meas[:, cols("contact")])
    tmp.rename(log)
    shutil.rmtree(dump)
    return log


def replay_stem(kind: str, dt: float, tag: str | None) -> str:
    return f"{kind}_dt{dt:g}" + (f"_{tag}" if tag else "")


def replay_cached(runner: Runner, base: Path, kind: str, dt: float, tag: str | None, flags: list[str]) -> dict | None:
    """The cached replay, if it was made with the node's current default
    design and these flags (else it is stale)."""
    p = base / f"replay_{replay_stem(kind, dt, tag)}.json"
    if not p.exists():
        return None
    res = json.loads(p.read_text())
    ok = res.get("node_objective") == node_default_objective(runner) and res.get("flags", []) == list(flags)
    return res if ok else None


def replay(runner: Runner, base: Path, log: Path, model: Path, kind: str, dt: float, what: str, tag: str | None = None,
           flags: list[str] = ()) -> dict:
    """`impactobs-lcm replay` of the log with the node's defaults (or with
    `flags`, for the diagnosis of part c); its errors (cached)."""
    stem = replay_stem(kind, dt, tag)
    res_path = base / f"replay_{stem}.json"
    objective = node_default_objective(runner)
    res = replay_cached(runner, base, kind, dt, tag, list(flags))
    if res is not None:
        runner.used(res["commit"])
        runner.note(what, True)
        return res
    out, summ = base / f"est_{stem}.lcmlog", base / f"summary_{stem}.json"
    cmd = [str(runner.bin / "impactobs-lcm"), "replay", "--input", str(log), "--output", str(out), "--model", str(model),
           "--observer", kind, "--dt", f"{dt:g}", "--summary", str(summ), "--quiet"] + list(flags)
    t = time.time()
    r = runner.run(cmd)
    res = {"command": cmd, "commit": runner.commit, "node_objective": objective, "flags": list(flags), "exit": r.returncode,
           "stderr": r.stderr[-1500:]}
    if r.returncode == 2 or not out.exists():
        res["refused"] = (r.stderr.strip().splitlines() or ["?"])[-1]
    else:
        truth = np.load(base / "truth_1ms.npy")
        n = (truth.shape[1] - 1) // 2
        est = read_estimate_log(out)
        res.update(evaluate_estimates(est, truth[:, 0], truth[:, 1:1 + n], truth[:, 1 + n:], dt))
        res["resets"] = int(est["resets"].max()) if len(est["resets"]) else 0
        res["startup"] = next((l for l in r.stderr.splitlines() if "observer, dt" in l), "")
        if summ.exists():
            res["summary"] = json.loads(summ.read_text())
        out.unlink()
    res["seconds"] = time.time() - t
    res_path.write_text(json.dumps(res, indent=1))
    runner.used(runner.commit)
    runner.note(what, False, res["seconds"])
    return res


def parts_bc(runner: Runner, args, pool, parts: str) -> dict:
    """Per (truth, output): compare at --dts and the node's replays."""
    outputs = [(o, BC_OUTPUTS[o]) for o in args.bc_outputs]
    truths = [(name, flags) for key, name, flags in TRUTHS if ("b" in parts and key in args.truths) or key == "nominal"]
    cases = []
    for tname, flags in truths:
        for oname, row in outputs:
            for seed in args.bc_seeds:
                kinds = []
                if "b" in parts:
                    kinds += [(k, dt, None) for dt in args.dts for k in ("simulation",) + PASSIVITY_TYPE]
                if "c" in parts and tname == "nominal":
                    # The node's default decimation, and `last` (the sample
                    # at t_k, as compare's recording) to tell why they differ.
                    kinds += [(k, GRID_DT, d) for d in (None, "last") for k in ALL_KINDS if (k, GRID_DT, d) not in kinds]
                cases.append((tname, flags, oname, row, seed, kinds))
                runner.add(2 + len(kinds))

    def one(case):
        tname, flags, oname, row, seed, kinds = case
        model = model_file(runner.out / "models", oname, row)
        base = runner.out / f"d{args.duration:g}" / "bc" / slug(tname) / oname / f"seed{seed}"
        what = f"{tname}, y = {oname}, seed {seed}"
        table = runner.compare(base / "compare", model, seed, args.dts, flags, None, f"b/c compare {what}")
        log = None
        reps = {}
        tuned = {x["dt"]: x["model_error"] for x in table["experiment"].get("model_error_tuned", [])}
        objective = node_default_objective(runner)
        for kind, dt, dec in kinds:
            extra = ["--decimate", dec] if dec else []
            # The diagnostic replay uses compare's sensor (the sample at t_k)
            # and, for the Kalman default, compare's tuned level, so that only
            # the noise draws differ from compare's row.
            if dec and kind in PASSIVITY_TYPE and objective == "kalman" and dt in tuned:
                extra += ["--model-error", f"{tuned[dt]:.6g}"]
            tag = "_".join(x.lstrip("-") for x in extra) or None
            if log is None and replay_cached(runner, base, kind, dt, tag, extra) is None:
                log = truth_log(runner, base, model, seed, flags, what)
            reps[(kind, dt, dec)] = replay(runner, base, log or base / "measurements_20khz.lcmlog", model, kind, dt,
                                           f"replay {kind} at {dt:g} s {' '.join(extra)}, {what}", tag, extra)
        if log is not None and not args.keep_logs:
            log.unlink()
        return (tname, oname, seed), {"table": table, "replays": reps}

    results = dict(pool.map(one, cases))
    return results


def summarize_b(res: dict, args, objective: str) -> tuple[str, list]:
    lines, lose = [], []
    for seed in args.bc_seeds:
        for dt in args.dts:
            for window, key in (("whole run", "e_u_rel"), ("t ≥ 1 s", "e_u_rel_after_transient")):
                rk = "whole" if key == "e_u_rel" else "after"
                lines.append(f"\n**Δt = {dt:g} s, e_u^rel [%], {window}, seed {seed}**: compare / `impactobs-lcm replay` (the node's defaults)\n")
                head = ["truth", "y", "open loop", f"passivity, default ({objective})", f"extended, default ({objective})", "best chapter-6 row in compare", "loses to open loop"]
                lines.append("| " + " | ".join(head) + " |")
                lines.append("|" + "---|" * len(head))
                for _, tname, _ in TRUTHS:
                    for oname in ("q", "q1"):
                        c = res.get((tname, oname, seed))
                        if c is None:
                            continue
                        t, reps = c["table"], c["replays"]
                        ol_c = row_of(t, "simulation", dt)[key]
                        ol_r = reps.get(("simulation", dt, None), {}).get(rk, {}).get("e_u_rel", float("nan"))
                        cells = [tname, oname, f"{pct(ol_c)} / {pct(ol_r)}"]
                        flags = []
                        d = default_rows(t, dt, objective)
                        for kind, short in (("passivity", "P"), ("extended-passivity", "E")):
                            rc = d.get(kind)
                            vc = rc[key] if rc else float("nan")
                            rr = reps.get((kind, dt, None), {})
                            vr = rr.get(rk, {}).get("e_u_rel", float("nan"))
                            extra = f", {rr['resets']} restarts" if rr.get("resets") else ""
                            cells.append(f"{pct(vc)} / {pct(vr)}{extra}" if "refused" not in rr else f"{pct(vc)} / refused")
                            for via, v, o in (("compare", vc, ol_c), ("replay", vr, ol_r)):
                                if not (math.isfinite(v) and v < o):
                                    flags.append(f"**{short}** ({via})")
                                    lose.append((tname, oname, seed, dt, key, short, via))
                        b = best_chapter6(t, dt, key)
                        cells.append(f"{label(b)} {pct(b[key])}" if b else "—")
                        cells.append(", ".join(flags) if flags else "no")
                        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines), lose


def summarize_c(res: dict, args, objective: str) -> tuple[str, list]:
    lines, off = [], []
    for seed in args.bc_seeds:
        for oname in ("q", "q1"):
            c = res.get(("nominal", oname, seed))
            if c is None:
                continue
            t, reps = c["table"], c["replays"]
            lines.append(f"\n**y = {oname}, seed {seed}, Δt = 1 ms, e_u^rel [%] (whole run / t ≥ 1 s)**: compare's row "
                         f"(chapter-6: the {objective} design) against the node's replay of the 20 kHz stream (its defaults)\n")
            lines.append("| observer | compare | replay (default decimation) | relative difference | within 2 % | replay `--decimate last` | relative difference |")
            lines.append("|---|---|---|---|---|---|---|")
            for kind in ALL_KINDS:
                rr, rl = reps.get((kind, GRID_DT, None)), reps.get((kind, GRID_DT, "last"))
                if rr is None:
                    continue
                rc = default_rows(t, GRID_DT, objective)[kind] if kind in PASSIVITY_TYPE else row_of(t, kind, GRID_DT)
                if rc is None and "refused" in rr:
                    lines.append(f"| {kind} | not run | refused | — | — | — | — |")
                    continue
                if rc is None or "refused" in rr:
                    nr = next((r["reason"] for r in t["not_run"] if r["observer"] == kind and r["dt"] == GRID_DT), "")
                    lines.append(f"| {kind} | {'not run: ' + nr[:60] if rc is None else pct(rc['e_u_rel'])} | "
                                 f"{rr.get('refused', '')[:80] or pct(rr['whole']['e_u_rel'])} | — | **no** | — | — |")
                    off.append((oname, seed, kind, float("nan")))
                    continue

                def rel(r):
                    return ((r["whole"]["e_u_rel"] - rc["e_u_rel"]) / rc["e_u_rel"],
                            (r["after"]["e_u_rel"] - rc["e_u_rel_after_transient"]) / rc["e_u_rel_after_transient"])

                def both(r):
                    return f"{pct(r['whole']['e_u_rel'])} / {pct(r['after']['e_u_rel'])}"

                w, a = rel(rr)
                ok = abs(w) <= 0.02 and abs(a) <= 0.02
                if not ok:
                    off.append((oname, seed, kind, w))
                last = f"{both(rl)} | {100 * rel(rl)[0]:+.1f} % / {100 * rel(rl)[1]:+.1f} %" if rl and "whole" in rl else "— | —"
                lines.append(f"| {kind} | {pct(rc['e_u_rel'])} / {pct(rc['e_u_rel_after_transient'])} | {both(rr)} | "
                             f"{100 * w:+.1f} % / {100 * a:+.1f} % | {'yes' if ok else '**no**'} | {last} |")
    return "\n".join(lines), off


# --- diagnosis of one case: where the error is made -------------------------------------
def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    head = path.open().readline().strip().split(",")
    return head, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


# Part d: the cases docs/sweeps.md diagnoses (measurement key or "a,b", Δt, truth, rows).
DIAGNOSES = [
    ("q", 1e-3, "nominal", "passivity:kalman,extended-passivity:kalman,passivity:small-gains"),
    ("0.4377,-1.0", 1e-3, "nominal", "passivity:feasibility,extended-passivity:small-gains,passivity:small-gains"),
    ("q2", 1e-4, "nominal", "passivity:kalman,extended-passivity:kalman,passivity:small-gains"),
    ("q1", 1e-3, "mass", "passivity:kalman,extended-passivity:kalman"),
    ("q", 1e-3, "mass", "passivity:kalman,extended-passivity:kalman"),
]


def diagnose(runner: Runner, args, key=None, dt=None, truth=None, rows=None) -> str:
    """One case through `compare --dump` (open loop and the named rows at one
    Δt): e_u on the 1 ms grid split by phase — the transient (t < 1 s), the
    steps around a contact, the ringing after it, free flight — plus the mean
    velocity error (a bias) in free flight and the delay that best aligns
    the estimate with the truth."""
    key = key or args.diagnose
    dt = dt or args.diagnose_dt
    truth = truth or args.diagnose_truth
    rows = (rows or args.diagnose_rows).split(",")
    known = {k: (n, g) for k, n, g in FIXED}
    if key in known:
        name, row = known[key]
    else:
        ab = [float(x) for x in key.split(",")]
        name, row = f"[{ab[0]:+.4f}, {ab[1]:+.4f}]", [[ab[0], ab[1], 0, 0]]
    model = model_file(runner.out / "models", "diag-" + slug(name), row)
    seed = args.diagnose_seed
    flags = next(f for k, _, f in TRUTHS if k == truth)
    base = runner.out / f"d{args.duration:g}" / "diagnose" / slug(name) / truth / f"dt{dt:g}_seed{seed}"
    dump = base / "dump"
    runner.add(1)
    cached = base / "diagnosis.md"
    if cached.exists():
        runner.used(json.loads((base / "compare" / "command.json").read_text())["commit"])
        runner.note(f"diagnose y = {name}, Δt {dt:g}, truth {truth}", True)
        return cached.read_text()
    shutil.rmtree(base / "compare", ignore_errors=True)  # its dump is gone
    runner.compare(base / "compare", model, seed, sorted({GRID_DT, dt}, reverse=True), flags + ["--dump", str(dump)], rows,
                   f"diagnose y = {name}, Δt {dt:g}, seed {seed}, truth {truth}")
    _, tr = read_csv(dump / f"truth_dt{rust_e(GRID_DT)}.csv")
    mh, meas = read_csv(dump / f"measurements_dt{rust_e(GRID_DT)}.csv")
    n = (tr.shape[1] - 1) // 2
    t, tu = tr[:, 0], tr[:, 1 + n:]
    contact = meas[:, [i for i, h in enumerate(mh) if h.startswith("contact")]].any(axis=1)
    # Steps since the last contact step (large before the first).
    idx = np.where(contact, np.arange(len(t)), -10**9)
    since = np.arange(len(t)) - np.maximum.accumulate(idx)
    until = np.full(len(t), 10**9)
    nxt = 10**9
    for k in range(len(t) - 1, -1, -1):
        nxt = k if contact[k] else nxt
        until[k] = nxt - k
    late = t >= TRANSIENT_END - 0.5 * GRID_DT
    phases = [("t < 1 s", ~late),
              ("≤ 2 ms from a contact step", late & ((since <= 2) | (until <= 2))),
              ("3–20 ms after a contact", late & (since > 2) & (since <= 20) & (until > 2)),
              ("free flight (rest)", late & (since > 20) & (until > 2))]
    lines = [f"\n**Diagnosis: y = {name}, Δt = {dt:g} s, seed {seed}, truth {truth}** "
             f"(e_u on the 1 ms grid; share = that phase's part of Σ‖ũ‖ over t ≥ 1 s)\n"]
    head = ["row", "e_u^rel whole / t ≥ 1 s [%]"] + [f"{p}: mean ‖ũ‖ [mm/s] (share)" for p, _ in phases] + ["free-flight mean of u − û [mm/s]", "best shift s: û(t_k) ≈ u(t_k + s ms)"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    frac = " / ".join(f"{100 * m.mean():.1f} %" for _, m in phases)
    files = [("simulation", dump / f"estimates_simulation_dt{rust_e(dt)}.csv")]
    for r in rows:
        kind, _, obj = r.partition(":")
        files.append((r, dump / f"estimates_{kind}{'_' + obj if obj else ''}_dt{rust_e(dt)}.csv"))
    norm_u = np.linalg.norm(tu, axis=1)
    numbers = {}
    for label_, path in files:
        if not path.exists():
            lines.append(f"| {label_} | not run | " + " | ".join("—" for _ in head[2:]) + " |")
            continue
        _, est = read_csv(path)
        k = np.rint(est[:, 0] / GRID_DT).astype(np.int64)
        keep = (np.abs(est[:, 0] - k * GRID_DT) < 1e-7) & (k >= 0) & (k < len(t))
        k, eu = k[keep], est[keep][:, 1 + n:1 + 2 * n]
        err = np.full((len(t), n), np.nan)
        err[k] = tu[k] - eu
        e = np.linalg.norm(err, axis=1)
        have = np.isfinite(e)
        whole = np.nanmean(e) / norm_u[have].max()
        after = np.nanmean(e[late]) / norm_u[late & have].max()
        total = np.nansum(e[late])
        cells = [label_, f"{pct(whole)} / {pct(after)}"]
        numbers[label_] = {"e_u_rel": float(whole), "e_u_rel_after_transient": float(after), "shares": []}
        for _, m in phases:
            mm = m & have
            share = np.nansum(e[mm]) / total if m is not phases[0][1] else float("nan")
            if math.isfinite(share):
                numbers[label_]["shares"].append(float(share))
            cells.append(f"{1e3 * np.nanmean(e[mm]):.2f}" + (f" ({100 * share:.0f} %)" if math.isfinite(share) else ""))
        ff = phases[-1][1] & have
        cells.append("(" + ", ".join(f"{1e3 * np.mean(err[ff, i]):+.2f}" for i in range(n)) + ")")
        # the shift s (in 1 ms steps, |s| <= 3) minimising the free-flight error against u(t_k + s)
        best = min(range(-3, 4), key=lambda s_: np.nanmean(np.linalg.norm(
            tu[np.clip(np.arange(len(t)) + s_, 0, len(t) - 1)][ff] - (tu[ff] - err[ff]), axis=1)))
        cells.append(f"{best:+d}")
        lines.append("| " + " | ".join(cells) + " |")
    lines.append(f"\nTime in each phase: {frac} (of the whole run). Command: `{' '.join(json.loads((base / 'compare' / 'command.json').read_text())['command'][1:]).replace(str(REPO) + '/', '')}`")
    if not args.keep_logs:
        shutil.rmtree(dump, ignore_errors=True)
    (base / "diagnosis.json").write_text(json.dumps(numbers, indent=1))
    cached.write_text("\n".join(lines))
    return "\n".join(lines)


def parse_seeds(s: str) -> list[int]:
    out = []
    for part in s.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="a,b,c,d", help="which sweeps: a (measurements), b (truths off the model), c (node vs compare), d (the diagnoses of docs/sweeps.md)")
    ap.add_argument("--seeds", default="1-5", help="noise seeds of part a, e.g. 1-5 or 1,3")
    ap.add_argument("--bc-seeds", default="1", help="noise seeds of parts b and c")
    ap.add_argument("--outputs", type=int, default=20, help="random measurement rows [a, b, 0, 0] in part a")
    ap.add_argument("--fixed", default=",".join(k for k, _, _ in FIXED), help="the fixed measurements of part a: " + ", ".join(k for k, _, _ in FIXED))
    ap.add_argument("--bc-outputs", default="q,q1", help="measurements of parts b and c: q, q1")
    ap.add_argument("--truths", default=",".join(k for k, _, _ in TRUTHS[1:]), help="the truths of part b (nominal always): " + ", ".join(k for k, _, _ in TRUTHS[1:]))
    ap.add_argument("--draw-seed", type=int, default=17, help="seed of the random rows' draws")
    ap.add_argument("--duration", type=float, default=100.0, help="simulated seconds per run")
    ap.add_argument("--dts", default="1e-3,1e-4", help="observer steps (compare --dt): every row at each")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time")
    ap.add_argument("--bin-dir", default=str(REPO / os.environ.get("CARGO_TARGET_DIR", "target") / "release"))
    ap.add_argument("--out", default=str(REPO / "out" / "sweeps"), help="cache and output directory")
    ap.add_argument("--markdown", help="write the tables here (markdown)")
    ap.add_argument("--update-doc", help=f"put the tables into this document between {BEGIN!r} and {END!r} (e.g. docs/sweeps.md)")
    ap.add_argument("--keep-logs", action="store_true", help="keep the 20 kHz measurement logs (and --diagnose's dump)")
    ap.add_argument("--diagnose", help="instead of the sweeps: where one case's error comes from; a --fixed key or A,B for [A, B, 0, 0]")
    ap.add_argument("--diagnose-dt", type=float, default=1e-4, help="Δt of the diagnosis")
    ap.add_argument("--diagnose-seed", type=int, default=1)
    ap.add_argument("--diagnose-truth", default="nominal", help="a truth of part b (key), default nominal")
    ap.add_argument("--diagnose-rows", default="passivity:kalman,extended-passivity:kalman,passivity:small-gains",
                    help="compare --observers entries to diagnose (open loop always)")
    args = ap.parse_args(argv)
    args.seeds, args.bc_seeds = parse_seeds(args.seeds), parse_seeds(args.bc_seeds)
    args.dts = [float(x) for x in args.dts.split(",")]
    args.fixed, args.bc_outputs, args.truths = (x.split(",") if x else [] for x in (args.fixed, args.bc_outputs, args.truths))
    for what, got, known in (("--fixed", args.fixed, [k for k, _, _ in FIXED]), ("--bc-outputs", args.bc_outputs, list(BC_OUTPUTS)),
                             ("--truths", args.truths, [k for k, _, _ in TRUTHS[1:]])):
        if any(g not in known for g in got):
            ap.error(f"{what} takes names from {', '.join(known)}, not {','.join(got)}")
    parts = set(args.parts.replace(" ", "").split(","))
    if not parts <= {"a", "b", "c", "d"} or not args.seeds or not args.bc_seeds:
        ap.error("--parts is a list of a, b, c, d; --seeds and --bc-seeds name at least one seed")
    if GRID_DT not in args.dts and "c" in parts:
        ap.error("part c compares at 1 ms: --dts must include 1e-3")

    runner = Runner(args)
    objective = node_default_objective(runner)
    if args.diagnose:
        text = diagnose(runner, args)
        if args.markdown:
            Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
            Path(args.markdown).write_text(text + "\n")
        print(text)
        return 0
    print(f"sweep: parts {','.join(sorted(parts))}, {args.duration:g} s per run, Δt {args.dts}, jobs {args.jobs}, "
          f"commit {runner.commit}, default objective {objective}", flush=True)

    md = [f"<!-- made by: .venv/bin/python scripts/sweep_estimation.py {' '.join(argv if argv is not None else sys.argv[1:])} -->",
          None]  # the header, once the commits of the runs are known
    claims = {}
    with cf.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        if "a" in parts:
            ra = part_a(runner, args, pool)
            text, claims["a"] = summarize_a(ra, args, objective)
            md.append(f"### a. Measurements (seeds {args.seeds[0]}–{args.seeds[-1]}, {len(ra['measurements'])} measurements, "
                      f"{len(ra['skipped'])} random draws skipped by the observability test)\n")
            md.append("Random rows: [a, b, 0, 0] with a, b uniform in [−1, 1] scaled to max(|a|, |b|) = 1 "
                      f"(draw seed {args.draw_seed}).")
            if ra["skipped"]:
                md.append("Skipped: " + "; ".join(ra["skipped"]))
            md.append(text)
        if parts & {"b", "c"}:
            rbc = parts_bc(runner, args, pool, "".join(parts))
            if "b" in parts:
                text, claims["b"] = summarize_b(rbc, args, objective)
                md.append("\n### b. Truths that differ from the model (y = q and y = q1)\n")
                md.append("compare's rows and the node's replays of a 20 kHz measurement log of the same truth "
                          "(compare --dump at 5e-5 s, its own noise draws); flags: " +
                          "; ".join(f"{n}: `{' '.join(f)}`" for _, n, f in TRUTHS[1:]))
                md.append(text)
            if "c" in parts:
                text, claims["c"] = summarize_c(rbc, args, objective)
                md.append("\n### c. The node at 1 ms on a 20 kHz stream against compare at 1 ms\n")
                md.append(text)
        if "d" in parts:
            md.append("\n### d. Diagnoses: where single cases make their error\n")
            for key, dt, truth, rows in DIAGNOSES:
                md.append(diagnose(runner, args, key, dt, truth, rows))
    md[1] = (f"\nRuns made at commit {', '.join(sorted(runner.commits)) or runner.commit}; {args.duration:g} s per run; "
             "e_u^rel (7.7) on the 1 ms grid, every row at its Δt (equal Δt within a table). Default chapter-6 design: "
             f"the rows table.json marks \"default\", else the node's `--objective` default (`{objective}`).\n")
    out_md = "\n".join(md) + "\n"
    (runner.out / "claims.json").write_text(json.dumps(claims, indent=1, default=str))
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(out_md)
        print(f"wrote {args.markdown}")
    if args.update_doc:
        doc = Path(args.update_doc)
        text = doc.read_text()
        if text.count(BEGIN) != 1 or text.count(END) != 1 or text.index(BEGIN) > text.index(END):
            raise SystemExit(f"{doc}: needs one {BEGIN} line followed by one {END} line")
        head, rest = text.split(BEGIN)
        doc.write_text(head + BEGIN + "\n" + out_md + rest[rest.index(END):])
        print(f"updated {doc}")
    if not (args.markdown or args.update_doc):
        print(out_md)
    for part, c in claims.items():
        if part == "a":
            print(f"part a: {len(c['lose'])} (measurement, Δt, window, row) cases lose to open loop; "
                  f"{len(c['fail'])} with diverged/non-finite designs")
        else:
            print(f"part {part}: {len(c)} cases off (b: lose to open loop; c: more than 2 % from compare)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
