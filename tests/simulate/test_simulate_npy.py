"""`impactobs simulate --out X.npy` read by numpy (issue 11, item 4).

numpy loads the file with no help from us; its values equal the CSV's bit
for bit, where the CSV is parsed by Python's float() (correctly rounded,
independent of the Rust parser), and X.npy.columns names the columns.
The CLI is found as for the FMU tests: $IMPACTOBS_BIN, else
$CARGO_TARGET_DIR/release/impactobs, else <repo>/target/release/impactobs.
"""

import os
import pathlib
import subprocess

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def impactobs_bin():
    if os.environ.get("IMPACTOBS_BIN"):
        p = pathlib.Path(os.environ["IMPACTOBS_BIN"])
    elif os.environ.get("CARGO_TARGET_DIR"):
        p = pathlib.Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "impactobs"
    else:
        p = REPO / "target" / "release" / "impactobs"
    if not p.is_file():
        raise RuntimeError(f"impactobs CLI not found at {p}: run `cargo build --release -p impactobs`")
    return p


def simulate(out, *extra):
    cmd = [
        str(impactobs_bin()), "simulate", "--dt", "1e-4", "--steps", "20000", "--x0", "0.01,-0.002,0.3,0.1",
        "--excitation", "chapter7", "--out", str(out), *extra,
    ]
    subprocess.run(cmd, check=True, capture_output=True)


@pytest.mark.parametrize("scheme", ["paoli-schatzman", "moreau"])
@pytest.mark.parametrize("every", [1, 9])
def test_npy_equals_csv_bit_for_bit(tmp_path, scheme, every):
    csv, npy = tmp_path / "run.csv", tmp_path / "run.npy"
    simulate(csv, "--scheme", scheme, "--every", str(every))
    simulate(npy, "--scheme", scheme, "--every", str(every))
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    from_csv = np.array([[float(x) for x in line.split(",")] for line in lines[1:]], dtype="<f8")

    a = np.load(npy, allow_pickle=False)
    assert a.dtype == np.dtype("<f8")
    assert a.flags["C_CONTIGUOUS"]
    assert a.shape == (20000 // every + 1, len(header)) == from_csv.shape
    assert np.array_equal(a.view(np.uint64), from_csv.view(np.uint64))
    assert (npy.parent / "run.npy.columns").read_text().strip().split(",") == header
    # Rows at t = k·H for k = 0, every, 2·every, …
    k = np.arange(a.shape[0]) * every
    assert np.array_equal(a[:, 0], k * 1e-4)
    assert (a[:, header.index("p1")] > 0).any(), "the run should hit the stop"
