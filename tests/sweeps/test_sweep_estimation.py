"""scripts/sweep_estimation.py (docs/sweeps.md's tables) on a small case:
three measurements of part a (one a seeded random row), one seed, 3 s,
and part c (the LCM node's replay of a 20 kHz log against compare).

What is checked is the machinery and the claims the script makes, not the
accuracy numbers of 100 s runs: every design compare offers runs without
diverging or a non-finite estimate; the random row passes the
observability test; every number of the markdown table is the one of the
run it names (table.json); a rerun takes everything from the cache and
writes the same tables; the node reads the script's measurement log
(lcm-gen's fingerprint, every sample used) and the script's (7.7) of the
node's estimates agrees with compare's own metric for the same observer
on the same truth (--decimate last: the sample at t_k, as compare's
recording, and for a Kalman default compare's tuned level; only the noise
draws differ).
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "sweep_estimation.py"
BIN = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target")) / "release"
sys.path.insert(0, str(SCRIPT.parent))
import sweep_estimation as sweep  # noqa: E402

ARGS = ["--parts", "a,c", "--seeds", "1", "--outputs", "1", "--fixed", "q,q1+q2", "--bc-outputs", "q",
        "--duration", "3", "--jobs", "2", "--bin-dir", str(BIN)]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    if not (BIN / "impactobs").is_file() or not (BIN / "impactobs-lcm").is_file():
        pytest.fail(f"the CLIs are not built in {BIN}: run `cargo build --release --workspace`")
    out = tmp_path_factory.mktemp("sweeps")
    md = out / "tables.md"
    r = subprocess.run([sys.executable, str(SCRIPT), *ARGS, "--out", str(out), "--markdown", str(md)],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out, md, r.stdout


def tables_of(out: Path, part: str):
    return {p.parent.parent.name: json.loads(p.read_text()) for p in (out / "d3" / part).glob("*/seed1/table.json")}


def test_no_design_diverges_and_the_random_row_is_observable(swept):
    out, md, stdout = swept
    tabs = tables_of(out, "a")
    assert len(tabs) == 3, sorted(tabs)
    random_rows = [k for k in tabs if k.startswith("r01")]
    assert len(random_rows) == 1, sorted(tabs)
    for name, t in tabs.items():
        offered = [r for r in t["rows"] + t["not_run"] if r["observer"] in sweep.CHAPTER6]
        # every design at both Δt: 2 observers × 4 objectives + deadbeat
        assert len(offered) == 2 * 9, (name, len(offered))
        for r in t["not_run"]:
            assert not r["reason"].startswith("diverged"), (name, r)
        for r in t["rows"]:
            assert np.isfinite(r["e_u_rel"]) and np.isfinite(r["e_q_rel"]), (name, r)
            assert isinstance(r["resets"], int), (name, r)
        assert {r["observer"] for r in t["rows"]} <= {"simulation", *sweep.CHAPTER6}, "compare ran rows the sweep does not need"
    claims = json.loads((out / "claims.json").read_text())
    assert claims["a"]["fail"] == []
    # The random row's model file passes the observability test by itself.
    model = next((out / "models").glob("r01*.toml"))
    r = subprocess.run([str(BIN / "impactobs"), "design", "--model", str(model), "--observer", "passivity",
                        "--dt", "1e-3", "--json"], capture_output=True, text=True)
    obs = json.loads(r.stdout)["observability"]
    assert obs["rank"] == obs["states"] == 4
    a, b = (float(x) for x in re.findall(r"[+-]\d\.\d{4}", random_rows[0]))
    assert max(abs(a), abs(b)) == 1.0 and f"output = [[{a!r}, {b!r}, 0.0, 0.0]]" in model.read_text()


def test_the_table_is_made_from_the_runs(swept):
    out, md, _ = swept
    text = md.read_text()
    tabs = tables_of(out, "a")
    # The first table: Δt = 1 ms, whole run; its open-loop cell is "mean (worst)" of the run.
    first = text.split("**Δt = 0.001 s, e_u^rel [%] over the whole run")[1].split("\n\n")[1]
    lines = [l for l in first.splitlines() if l.startswith("| ") and not l.startswith("| measurement")]
    assert len(lines) == 3, first
    for line in lines:
        cells = [c.strip() for c in line.strip("|").split("|")]
        t = tabs[sweep.slug(cells[0])]
        ol = sweep.row_of(t, "simulation", 1e-3)["e_u_rel"]
        assert cells[1] == f"{sweep.pct(ol)} ({sweep.pct(ol)})", (cells, ol)
        dflt = sweep.default_rows(t, 1e-3, sweep.node_default_objective_from(sweep.help_text(BIN)))["passivity"]
        assert cells[2] == (f"{sweep.pct(dflt['e_u_rel'])} ({sweep.pct(dflt['e_u_rel'])})" if dflt else "not run"), cells
        # the "loses" flag says what the numbers say
        loses = dflt is None or not dflt["e_u_rel"] < ol
        assert ("**P** 1/1" in cells[-1]) == loses, cells


def test_a_rerun_takes_every_run_from_the_cache(swept):
    out, md, _ = swept
    again = out / "again.md"
    r = subprocess.run([sys.executable, str(SCRIPT), *ARGS, "--out", str(out), "--markdown", str(again)],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    steps = [l for l in r.stdout.splitlines() if l.startswith("[")]
    assert steps and all(": cached (" in l for l in steps), steps
    assert again.read_text().splitlines()[1:] == md.read_text().splitlines()[1:]


def test_the_node_replays_the_scripts_log_as_compare_measures(swept):
    out, md, _ = swept
    base = out / "d3" / "bc" / "nominal" / "q" / "seed1"
    table = json.loads((base / "compare" / "table.json").read_text())
    checked = 0
    for kind in ["simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "extended-passivity"]:
        (path,) = base.glob(f"replay_{kind}_dt0.001_decimate_last*.json")
        res = json.loads(path.read_text())
        assert res["exit"] == 0, res["stderr"]
        s = res["summary"]
        # every sample of the 3 s log read and used: the fingerprint and layout are the node's
        assert s["received"] == s["used"] == 60001 and s["dropped_total"] == 0 and s["replay"]["complete"], s
        assert res["finite"] and res["instants"] >= 2999, res
        objective = sweep.node_default_objective_from(sweep.help_text(BIN))
        row = sweep.default_rows(table, 1e-3, objective)[kind] if kind in sweep.PASSIVITY_TYPE else sweep.row_of(table, kind, 1e-3)
        rel = abs(res["whole"]["e_u_rel"] - row["e_u_rel"]) / row["e_u_rel"]
        # other noise draws of the same truth: a few per cent at most over 3 s
        assert rel < 0.05, (kind, res["whole"], row["e_u_rel"])
        checked += 1
    assert checked == 5
    assert "### c. The node at 1 ms" in md.read_text()


def test_log_writer_and_reader_round_trip(tmp_path):
    t = np.arange(5) * 5e-5
    y, f, c = np.arange(10.0).reshape(5, 2), np.ones((5, 1)), np.array([[0], [1], [0], [0], [1]])
    sweep.write_measurement_log(tmp_path / "m.lcmlog", t, y, f, c)
    data = (tmp_path / "m.lcmlog").read_bytes()
    # 28-byte event header + channel + 8 fingerprint + 8 + 4 + 16 + 4 + 8 + 4 + 1
    assert len(data) == 5 * (28 + 21 + 53)
    assert data[:4] == bytes.fromhex("EDA1DA01") and data[49:57] == bytes.fromhex("9AC80966620A44C3")
    assert sweep.rust_e(5e-5) == "5e-5" and sweep.rust_e(2.5e-4) == "2.5e-4" and sweep.rust_e(1e-3) == "1e-3"


def test_diagnosis_recomputes_compares_metric_from_the_dump(tmp_path):
    # --diagnose's (7.7) from the dumped truth and estimates equals compare's
    # own numbers for the same rows; the phases of t >= 1 s share all of it.
    r = subprocess.run([sys.executable, str(SCRIPT), "--diagnose", "q", "--diagnose-dt", "1e-3", "--duration", "3",
                        "--diagnose-rows", "passivity:kalman", "--bin-dir", str(BIN), "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    base = tmp_path / "d3" / "diagnose" / "q" / "nominal" / "dt0.001_seed1"
    numbers = json.loads((base / "diagnosis.json").read_text())
    table = json.loads((base / "compare" / "table.json").read_text())
    for label, kind, obj in [("simulation", "simulation", None), ("passivity:kalman", "passivity", "kalman")]:
        row = sweep.row_of(table, kind, 1e-3, obj)
        for key in ["e_u_rel", "e_u_rel_after_transient"]:
            assert abs(numbers[label][key] - row[key]) <= 1e-9 * row[key], (label, key, numbers[label][key], row[key])
        assert abs(sum(numbers[label]["shares"]) - 1.0) < 1e-9, numbers[label]
    assert not (base / "dump").exists(), "the dump is removed after the diagnosis"
