"""scripts/demo_fmpy.py (the `make demo` co-simulation) on a short run:
it writes its table and figure, reports why an observer does not apply,
and one number has a closed-form reference: Tanwani (reduced) outputs the
measured positions, so its e_q is the mean norm of the 2-D position noise,
σ √(π/2)."""

import json
import math
import subprocess
import sys

from fmuharness import REPO


def test_demo_runs_and_its_noise_floor_is_right(tmp_path, default_fmus):
    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "demo_fmpy.py"), "--fmu-dir", str(default_fmus["observer"].parent),
         "--out", str(out), "--duration", "3"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "Seed's Table 7.2" in r.stdout
    table = json.loads((out / "table.json").read_text())
    rows = {row["observer"]: row for row in table["rows"]}
    assert set(rows) == {"simulation", "baumann-leine", "tanwani-reduced", "tanwani-full", "passivity", "extended-passivity"}
    assert "P-matrix" in table["not_run"]["deadbeat"]
    for row in rows.values():
        assert all(math.isfinite(row[k]) and row[k] >= 0 for k in ("e_q", "e_u", "e_q_rel", "e_u_rel"))
        assert row["samples"] >= 3000
    sigma = table["sigma_q"]
    assert abs(rows["tanwani-reduced"]["e_q"] / (sigma * math.sqrt(math.pi / 2)) - 1) < 0.05
    assert (out / "fmpy_demo.png").stat().st_size > 10_000
