"""A parameter sweep of 8 designs in a ProcessPoolExecutor (spawned
workers: arguments and results cross process boundaries by pickle) returns
the same designs as sequential calls; Model and Design pickle exactly."""

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pyharness import MODELS, io  # noqa: F401 (fixtures)


def test_model_and_design_pickle_exactly(io):
    m = io.Model.from_file(MODELS / "two-mass-friction.toml")
    m2 = pickle.loads(pickle.dumps(m))
    assert m2 == m and m2.to_toml() == m.to_toml()
    for a in ["mass", "damping", "stiffness", "force_input", "output", "w", "offsets", "restitution", "friction_w", "friction_mu_normal"]:
        assert np.array_equal(getattr(m2, a), getattr(m, a)), a
    d = io.design(io.Model.from_file(MODELS / "two-mass.toml"), "passivity", 1e-3)
    d2 = pickle.loads(pickle.dumps(d))
    assert d2.report == d.report and d2.certified and np.array_equal(d2.P, d.P)
    assert all(np.array_equal(d2.gains[k], d.gains[k]) for k in d.gains)


def test_sweep_in_a_process_pool_equals_sequential_calls(io):
    model = io.Model.from_file(MODELS / "two-mass.toml")
    dts = [2e-3, 1.5e-3, 1e-3, 8e-4, 6e-4, 5e-4, 4e-4, 3e-4]
    sequential = [io.design(model, "passivity", dt) for dt in dts]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as ex:
        pooled = list(ex.map(io.design, [model] * len(dts), ["passivity"] * len(dts), dts))
    assert len(pooled) == 8
    for s, p in zip(sequential, pooled):
        assert p.report == s.report
        assert all(np.array_equal(p.gains[k], s.gains[k]) for k in s.gains)
    assert sum(d.certified for d in pooled) >= 6
