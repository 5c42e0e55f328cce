"""FMI misuse the standard leaves undefined (issue 22 item 20):
fmi2FreeInstance twice, a call on a freed component, fmi2FreeFMUstate /
fmi2SetFMUstate / serialize on a freed (stale copied) state. Each answers
fmi2Error (with a message where an instance is left to log it) instead of
a glibc double-free abort or a read of freed memory.

The misuse runs in a child process, so that an abort fails this test
instead of ending the whole session."""

import pathlib
import subprocess
import sys

SCRIPT = r"""
import sys
sys.path.insert(0, sys.argv[2])
from fmpy.fmi2 import fmi2FMUstate
from fmuharness import Fmu

ERROR = 3
p = Fmu(sys.argv[1])
p.init({"h": 5e-5, "u0[1]": 0.2})

def refused(fn, *args, says):
    p.log.clear()
    st = p.status(fn, *args)
    assert st == ERROR, f"status {st}"
    msgs = [e[2] for e in p.log.errors()]
    assert msgs and says in msgs[-1], msgs

s = p.slave.getFMUstate()
stale = fmi2FMUstate(s.value)
p.slave.freeFMUstate(s)
refused(p.slave.setFMUstate, stale, says="freed")
refused(p.slave.freeFMUstate, fmi2FMUstate(stale.value), says="freed")
refused(p.slave.serializeFMUstate, stale, says="freed")
# The instance is untouched by the refusals.
p.slave.doStep(0.0, 5e-5)
t = p.slave.getFMUstate()
p.slave.setFMUstate(t)
p.slave.freeFMUstate(t)

comp = p.slave.component
p.free()
p.slave.fmi2FreeInstance(comp)
assert p.status(p.slave.fmi2DoStep, comp, 5e-5, 5e-5, 1) == ERROR
p.slave.fmi2FreeInstance(comp)
print("misuse answered")
"""


def test_double_frees_and_stale_states_are_refused_not_a_crash(default_fmus):
    here = pathlib.Path(__file__).parent
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(default_fmus["plant"]), str(here)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "misuse answered" in r.stdout, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert "double free" not in r.stderr, r.stderr
