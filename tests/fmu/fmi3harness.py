"""The FMI 3.0 FMUs through fmpy's FMU3Slave: array variables by name, log
messages recorded, FMI errors as return values when asked for, and the
closed loop plant -> observer of fmuharness.closed_loop for FMI 3.0."""

import ctypes

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave, fmi3Byte, fmi3FMUState

from fmuharness import extracted

READ = {"Float64": "getFloat64", "Boolean": "getBoolean", "Int32": "getInt32", "UInt64": "getUInt64"}
WRITE = {"Float64": "setFloat64", "Boolean": "setBoolean", "Int32": "setInt32", "UInt64": "setUInt64"}
CAST = {"Float64": float, "Boolean": bool, "Int32": int, "UInt64": int}


class Fmu3:
    """One instance of an impactobs FMI 3.0 FMU."""

    def __init__(self, path, name="instance", early_return=False, logging_on=False):
        self.path = str(path)
        self.md = read_model_description(self.path)
        assert self.md.fmiVersion == "3.0"
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = []
        self.slave = FMU3Slave(
            guid=self.md.guid,
            unzipDirectory=extracted(self.path),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.slave.instantiate(loggingOn=logging_on, earlyReturnAllowed=early_return, logMessage=self._log)
        self.alive = True

    def _log(self, env, status, category, message):
        self.messages.append((status, category.decode(), message.decode()))

    def errors(self):
        return [m for m in self.messages if m[0] >= 3]

    def size(self, name):
        """Number of elements of array `name` (product of its structural parameters)."""
        n = 1
        for d in self.vars[name].dimensions:
            n *= self.slave.getUInt64([d.valueReference])[0]
        return n

    def get(self, name):
        v = self.vars[name]
        vals = getattr(self.slave, READ[v.type])([v.valueReference], self.size(name))
        return vals if v.dimensions else vals[0]

    def set(self, values):
        """Set a dict name -> value or list (arrays row-major)."""
        for name, x in values.items():
            v = self.vars[name]
            xs = list(x) if isinstance(x, (list, tuple)) else [x]
            getattr(self.slave, WRITE[v.type])([v.valueReference], [CAST[v.type](e) for e in xs])

    def status(self, fn, *args):
        try:
            fn(*args)
            return 0
        except FMICallException as e:
            return e.status

    def init(self, params=None, start=0.0, stop=None):
        if params:
            self.set(params)
        self.slave.enterInitializationMode(startTime=start, stopTime=stop)
        self.slave.exitInitializationMode()

    def deserialize(self, data):
        """fmi3DeserializeFMUState into a new FMU state (fmpy's wrapper drops it)."""
        state = fmi3FMUState()
        buf = ctypes.create_string_buffer(data, size=len(data))
        self.slave.fmi3DeserializeFMUState(self.slave.component, ctypes.cast(buf, ctypes.POINTER(fmi3Byte)), len(data), ctypes.byref(state))
        return state

    def free(self):
        if self.alive:
            self.slave.freeInstance()
            self.alive = False


def closed_loop3(plant, obs, duration, dt, substeps, force):
    """fmuharness.closed_loop for one FMI 3.0 observer: the same sequence of
    calls and the same arithmetic, on arrays. Returns (truth, estimates)."""
    n = plant.size("q")
    m = plant.size("contact") if "contact" in plant.vars else 0
    q, u = plant.vars["q"].valueReference, plant.vars["u"].valueReference
    G = [list(map(float, obs.vars["measurement.output"].start.split()))]
    cols = 2 * n
    G = [G[0][k * cols:(k + 1) * cols] for k in range(len(G[0]) // cols)]
    vy, vf = obs.vars["y"].valueReference, obs.vars["f"].valueReference
    vc = obs.vars["contact"].valueReference if m else None
    vqh, vuh, vt = (obs.vars[k].valueReference for k in ("q_hat", "u_hat", "estimate_time"))
    pf, pc = plant.vars["f"].valueReference, plant.vars["contact"].valueReference if m else None
    h = dt / substeps
    steps = int(round(duration / dt))
    truth, est = [], []
    contact = [False] * m
    for k in range(steps + 1):
        t = k * dt
        x = plant.slave.getFloat64([q, u], 2 * n)
        truth.append(x)
        y = [sum(g * xi for g, xi in zip(row, x)) for row in G]
        f = force(t)
        obs.slave.setFloat64([vy, vf], list(y) + list(f))
        if m:
            obs.slave.setBoolean([vc], contact)
        obs.slave.doStep(t, dt)
        est.append(obs.slave.getFloat64([vqh, vuh, vt], 2 * n + 1))
        if k == steps:
            break
        contact = [False] * m
        for j in range(substeps):
            ts = t + j * h
            plant.slave.setFloat64([pf], list(force(ts)))
            _, _, early, _ = plant.slave.doStep(ts, h)
            assert not early
            if m:
                contact = [a or b for a, b in zip(contact, plant.slave.getBoolean([pc], m))]
    return truth, est
