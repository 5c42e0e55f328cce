"""Thousands of instantiate/free cycles (with initialisation, steps and FMU
states in between) must not grow the process: resident set size measured
from /proc after a warm-up and at the end."""

import pathlib

import pytest

from fmuharness import Fmu


def rss_bytes():
    pages = int(pathlib.Path("/proc/self/statm").read_text().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE")


def cycle(f, observer):
    s = f.slave
    c = s.fmi2Instantiate(b"cycle", 1, f.md.guid.encode(), pathlib.Path(f.unzip, "resources").as_uri().encode(), f.log.callbacks, 0, 0)
    assert c
    s.component = c
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    h = 1e-3 if observer else 5e-5
    for k in range(3):
        s.doStep(k * h, h)
    st = s.getFMUstate()
    blob = s.serializeFMUstate(st)
    st2 = s.deSerializeFMUstate(blob)
    s.setFMUstate(st2)
    s.freeFMUstate(st)
    s.freeFMUstate(st2)
    s.fmi2FreeInstance(c)
    s.component = None


@pytest.mark.parametrize("kind", ["plant", "observer"])
def test_instantiate_free_cycles_do_not_grow_memory(default_fmus, kind):
    f = Fmu(default_fmus[kind], instantiate=False)
    for _ in range(300):
        cycle(f, kind == "observer")
    before = rss_bytes()
    for _ in range(3000):
        cycle(f, kind == "observer")
    grown = rss_bytes() - before
    # One leaked instance would be tens of kB, so 3000 would be ~100 MB.
    assert grown < 2 * 2**20, f"RSS grew by {grown / 2**20:.1f} MiB over 3000 cycles"
    assert not f.log.errors()
