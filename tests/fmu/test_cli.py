"""`impactobs fmu` on bad input: a clear message and a non-zero exit, never
a backtrace; and the bundled library must need only the C runtime."""

import pathlib
import subprocess

from fmuharness import impactobs_bin


def run(*args):
    return subprocess.run([str(impactobs_bin()), "fmu", *args], capture_output=True, text=True)


def test_bad_arguments_give_clear_errors(tmp_path):
    bad_model = tmp_path / "bad.toml"
    bad_model.write_text("[system]\nmass = [[1.0]]\ndamping = [[0.1]]\nstiffness = [[1.0]]\n[[constraint]]\nw = [1.0]\nrestitution = 1.5\n")
    cases = [
        (["--model", str(bad_model), "--out", str(tmp_path / "o1")], "restitution"),
        (["--model", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o2")], "cannot read"),
        (["--out", str(tmp_path / "o3"), "--observer", "kalman"], "unknown observer"),
        (["--out", str(tmp_path / "o4"), "--dt=-1e-3"], "--dt must be a positive number of seconds"),
        (["--out", str(tmp_path / "o5"), "--so", str(tmp_path / "nope.so")], "cannot read the FMU library"),
    ]
    for args, says in cases:
        r = run(*args)
        assert r.returncode != 0, args
        assert says in r.stderr, (args, r.stderr)
        assert "panicked" not in r.stderr and "RUST_BACKTRACE" not in r.stderr


def test_refuses_a_library_that_needs_more_than_the_c_runtime(tmp_path):
    # Any shared library with extra dependencies will do: the system OpenBLAS
    # (needs libgfortran), which is what would leak in if the FMU crate
    # linked impactobs-design.
    lib = next(p for p in [pathlib.Path("/usr/lib/x86_64-linux-gnu/libopenblas.so.0"), pathlib.Path("/usr/lib/x86_64-linux-gnu/libgfortran.so.5")] if p.exists())
    r = run("--out", str(tmp_path / "o"), "--so", str(lib))
    assert r.returncode != 0
    assert "beyond the C runtime" in r.stderr and "cargo build --release --workspace" in r.stderr
    assert not (tmp_path / "o" / "impactobs_observer.fmu").exists()


def test_refuses_a_default_observer_that_cannot_initialise(tmp_path):
    """Issue 10 item 24: case II (y = q1) has no feasible basic passivity LMI,
    so an FMU defaulting to it could never initialise: refused, naming the
    observers that do run."""
    from fmuharness import REPO

    out = tmp_path / "o"
    # The seed's objective by name: its LMI is infeasible in case II (§6.5).
    r = run("--model", str(REPO / "core/models/two-mass-case2.toml"), "--observer", "passivity", "--objective", "small-gains", "--out", str(out))
    assert r.returncode != 0
    msg = r.stderr
    assert "the passivity observer cannot run on model" in msg and "infeasible" in msg, msg
    assert "observers that can:" in msg and "extended-passivity" in msg and "deadbeat" in msg, msg
    assert "--observer" in msg
    assert not (out / "impactobs_observer.fmu").exists()
    # A kind that runs is accepted.
    r = run("--model", str(REPO / "core/models/two-mass-case2.toml"), "--observer", "deadbeat", "--objective", "small-gains", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "default observer: deadbeat" in r.stdout
    # With the default design (Kalman gains that pass the contact-mode test)
    # the basic observer runs in case II, labelled uncertified.
    r = run("--model", str(REPO / "core/models/two-mass-case2.toml"), "--observer", "passivity", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "passivity: UNCERTIFIED kalman gains embedded" in r.stdout and "default observer: passivity" in r.stdout, r.stdout
