"""A thin layer over fmpy's FMU2Slave for the impactobs FMUs: variables by
name, log messages recorded per instance, FMI errors as return values when
asked for. Used by the pytest suite and by scripts/demo_fmpy.py."""

import atexit
import collections.abc
import ctypes
import itertools
import math
import weakref
import os
import pathlib
import re
import shutil
import tempfile

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy import calloc, free

REPO = pathlib.Path(__file__).resolve().parents[2]

# The 3-DOF fixture both FMU harnesses use (Python here, Rust in fmu/tests).
THREE_DOF_FILE = REPO / "core" / "models" / "three-dof-two-stops.toml"
THREE_DOF_MODEL = THREE_DOF_FILE.read_text()

STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

def observer_indices(md):
    """The `observer` parameter's value of each observer kind, as an observer
    FMU's modelDescription.xml documents it ("0 simulation, 1 baumann-leine, ...")."""
    desc = next(v.description for v in md.modelVariables if v.name == "observer")
    found = {name: int(i) for i, name in re.findall(r"(\d+) ([a-z][a-z-]*)", desc)}
    if not found:
        raise ValueError(f"{md.modelName}: the `observer` parameter's description lists no kinds: {desc!r}")
    return found


class ObserverIndices(collections.abc.Mapping):
    """OBSERVERS[kind]: the value of the `observer` parameter for `kind`,
    read from the first observer FMU bundled (conftest.bundle) or opened
    (Fmu); every later one must agree."""

    def __init__(self):
        self._by_name = None

    def load(self, fmu_path):
        self.load_md(read_model_description(str(fmu_path)))

    def load_md(self, md):
        found = observer_indices(md)
        if self._by_name is not None and found != self._by_name:
            raise AssertionError(f"{md.modelName} numbers the observers {found}, an earlier FMU {self._by_name}")
        self._by_name = found

    def _table(self):
        if self._by_name is None:
            raise RuntimeError("OBSERVERS is read from an observer FMU's modelDescription.xml: open or bundle one first")
        return self._by_name

    def __getitem__(self, kind):
        return self._table()[kind]

    def __iter__(self):
        return iter(self._table())

    def __len__(self):
        return len(self._table())


OBSERVERS = ObserverIndices()


def impactobs_bin():
    """The impactobs CLI (see conftest.py for the search order)."""
    env = os.environ.get("IMPACTOBS_BIN")
    if env:
        p = pathlib.Path(env)
    elif os.environ.get("CARGO_TARGET_DIR"):
        p = pathlib.Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "impactobs"
    else:
        p = REPO / "target" / "release" / "impactobs"
    if not p.is_file():
        raise RuntimeError(
            f"impactobs CLI not found at {p}: run `cargo build --release --workspace`, or set IMPACTOBS_BIN"
        )
    return p


_recorders = weakref.WeakValueDictionary()
_next_key = itertools.count(1)


def _dispatch(env, instance, status, category, message):
    rec = _recorders.get(env or 0)
    text = (STATUS[status] if 0 <= status < len(STATUS) else str(status), category, message)
    if rec is None:
        print("[%s] %s: %s" % (text[0], category.decode("utf-8"), message.decode("utf-8")))
    else:
        rec.record(status, category.decode("utf-8"), message.decode("utf-8"))


# fmpy's logger proxy (which formats the variadic message in C) keeps ONE
# Python logger for the whole process, so every recorder registers this same
# function and is told apart by componentEnvironment.
_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


class LogRecorder:
    """fmi2CallbackFunctions whose logger records (status, category, message)."""

    def __init__(self, echo=False):
        from fmpy.logging import addLoggerProxy

        self.messages = []
        self.echo = echo
        self.key = next(_next_key)
        _recorders[self.key] = self
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _DISPATCH
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks.componentEnvironment = self.key
        addLoggerProxy(ctypes.byref(self.callbacks))

    def record(self, status, category, message):
        self.messages.append((status, category, message))
        if self.echo:
            print(f"[{STATUS[status]}] {category}: {message}")

    def errors(self):
        return [m for m in self.messages if m[0] >= 3]

    def clear(self):
        self.messages.clear()


_extracted = {}


def extracted(path):
    """Extract each FMU once per process."""
    path = str(path)
    if path not in _extracted:
        d = tempfile.mkdtemp(prefix="impactobs_fmu_")
        atexit.register(shutil.rmtree, d, True)
        _extracted[path] = extract(path, unzipdir=d)
    return _extracted[path]


class Fmu:
    """One instance of an impactobs FMU, driven through fmpy."""

    def __init__(self, path, name="instance", logging_on=False, echo=False, instantiate=True):
        self.path = str(path)
        self.md = read_model_description(self.path)
        self.unzip = extracted(self.path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        if "observer" in self.vars:
            OBSERVERS.load_md(self.md)
        self.log = LogRecorder(echo=echo)
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.alive = False
        if instantiate:
            self.slave.instantiate(callbacks=self.log.callbacks, loggingOn=logging_on)
            self.alive = True

    # -------------------------------------------------------------- names
    def vr(self, name):
        return self.vars[name].valueReference

    def names(self, prefix, count):
        return [f"{prefix}[{i}]" for i in range(1, count + 1)]

    def count(self, prefix):
        n = 0
        while f"{prefix}[{n + 1}]" in self.vars:
            n += 1
        return n

    # ---------------------------------------------------------- get / set
    def set(self, values):
        """Set a dict name -> value (types from the modelDescription)."""
        by_type = {}
        for name, value in values.items():
            v = self.vars[name]
            by_type.setdefault(v.type, ([], []))
            by_type[v.type][0].append(v.valueReference)
            by_type[v.type][1].append(value)
        for t, (vrs, vals) in by_type.items():
            if t == "Real":
                self.slave.setReal(vrs, [float(x) for x in vals])
            elif t == "Integer":
                self.slave.setInteger(vrs, [int(x) for x in vals])
            elif t == "Boolean":
                self.slave.setBoolean(vrs, [bool(x) for x in vals])
            else:
                raise ValueError(t)

    def get(self, names):
        if isinstance(names, str):
            return self.get([names])[0]
        out = []
        for name in names:
            v = self.vars[name]
            if v.type == "Real":
                out.append(self.slave.getReal([v.valueReference])[0])
            elif v.type == "Integer":
                out.append(self.slave.getInteger([v.valueReference])[0])
            else:
                out.append(self.slave.getBoolean([v.valueReference])[0])
        return out

    def get_reals(self, vrs):
        return self.slave.getReal(vrs)

    def status(self, fn, *args):
        """Call fn(*args); return the FMI status (0 on success) instead of raising."""
        try:
            fn(*args)
            return 0
        except FMICallException as e:
            return e.status

    # ---------------------------------------------------------- lifecycle
    def init(self, params=None, start=0.0, stop=None):
        self.slave.setupExperiment(startTime=start, stopTime=stop)
        if params:
            self.set(params)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def free(self):
        if self.alive:
            self.slave.fmi2FreeInstance(self.slave.component)
            self.alive = False


def measurement_matrix(obs):
    """G (p×2n) from the observer FMU's `measurement.output` parameters."""
    p, n = obs.count("y"), obs.count("q_hat")
    return [[float(obs.vars[f"measurement.output[{k + 1},{c + 1}]"].start) for c in range(2 * n)] for k in range(p)]


def closed_loop(plant, observers, duration, dt, substeps, force, noise=None, on_step=None):
    """Plant FMU -> (noise) -> observer FMUs, all initialised by the caller.

    Per observer step k (t_k = k dt): read the plant state x_k and its
    contact flags (which cover (t_{k-1}, t_k]), form y_k = G x_k (+ noise),
    set y_k, f_k = force(t_k) and the flags on every observer and step it
    over [t_k, t_k + dt]; then step the plant over the same interval in
    `substeps` communication steps, each with the force at its start.
    `noise(y, f)` may return noisy copies. Returns the true states on the
    observer grid and, per observer, (estimate_time, estimate) rows.
    """
    n = plant.count("q")
    m = plant.count("contact")
    s = plant.count("f")
    x_vr = [plant.vr(v) for v in plant.names("q", n) + plant.names("u", n)]
    pc_vr = [plant.vr(v) for v in plant.names("contact", m)]
    pf_vr = [plant.vr(v) for v in plant.names("f", s)]
    G = measurement_matrix(observers[0])
    o_in = [[o.vr(v) for v in o.names("y", len(G)) + o.names("f", s)] for o in observers]
    o_c = [[o.vr(v) for v in o.names("contact", m)] for o in observers]
    o_out = [[o.vr(v) for v in o.names("q_hat", n) + o.names("u_hat", n) + ["estimate_time"]] for o in observers]
    h = dt / substeps
    steps = int(round(duration / dt))
    truth, ests = [], [[] for _ in observers]
    contact = [False] * m
    for k in range(steps + 1):
        t = k * dt
        x = plant.slave.getReal(x_vr)
        truth.append(x)
        y = [sum(g * xi for g, xi in zip(row, x)) for row in G]
        f = force(t)
        if noise is not None:
            y, f = noise(y, f)
        for o, vin, vc, vout, est in zip(observers, o_in, o_c, o_out, ests):
            o.slave.setReal(vin, list(y) + list(f))
            if m:
                o.slave.setBoolean(vc, contact)
            o.slave.doStep(t, dt)
            est.append(o.slave.getReal(vout))
        if on_step is not None:
            on_step(k, x, y, f, contact)
        if k == steps:
            break
        contact = [False] * m
        for j in range(substeps):
            ts = t + j * h
            plant.slave.setReal(pf_vr, list(force(ts)))
            plant.slave.doStep(ts, h)
            if m:
                contact = [a or b for a, b in zip(contact, plant.slave.getBoolean(pc_vr))]
    return truth, ests


# The kinds whose `u_hat` is u(t_k) by the half-step output map (E1) of
# docs/estimate-instant.md rather than the scheme's mean velocity.
INSTANT_KINDS = ("passivity", "extended-passivity", "deadbeat")


def system_matrices(obs):
    """M, D, K (n×n) and force_input B (n×s) from the observer FMU's `system.*` parameters."""
    import numpy as np

    n, s = obs.count("q_hat"), obs.count("f")

    def mat(name, rows, cols):
        return np.array([[float(obs.vars[f"system.{name}[{i + 1},{j + 1}]"].start) for j in range(cols)] for i in range(rows)])

    return mat("mass", n, n), mat("damping", n, n), mat("stiffness", n, n), mat("force_input", n, s)


def instant_reference(obs, kind, dt, force):
    """Maps a plant state x_j = (q_j, u_j) at t_j to what an exact estimate of
    `kind` outputs: x_j itself, or for INSTANT_KINDS (q_j, u(t_j)) with
    u(t_j) = u_j + (dt/2) M⁻¹(B f − D u_j − K q_j), eq. (E1), computed here
    from the plant's state independently of the observer's code. f is the
    newest sample's force: f(t_j), but f(t_{j−1}) for the predictor (6.34)
    (passivity), whose estimate of t_j comes from the sample at t_{j−1}."""
    import numpy as np

    if kind not in INSTANT_KINDS:
        return None
    M, D, K, B = system_matrices(obs)
    minv = np.linalg.inv(M)
    n = M.shape[0]
    lag = 1 if kind == "passivity" else 0

    def ref(j, x):
        q, u = np.array(x[:n]), np.array(x[n:2 * n])
        acc = minv @ (B @ np.array(force((j - lag) * dt)) - D @ u - K @ q)
        return list(q) + list(u + 0.5 * dt * acc)

    return ref


def estimate_errors(truth, est, dt, n, reference=None):
    """(time, |q_hat - q|, |u_hat - u|) for each estimate whose time has a
    true state (the estimate's own time, from `estimate_time`); `reference`
    (from instant_reference) maps the true state to the exact estimate."""
    import math

    rows = []
    for e in est:
        j = int(round(e[-1] / dt))
        if 0 <= j < len(truth):
            x = truth[j] if reference is None else reference(j, truth[j])
            eq = math.sqrt(sum((e[i] - x[i]) ** 2 for i in range(n)))
            eu = math.sqrt(sum((e[n + i] - x[n + i]) ** 2 for i in range(n)))
            rows.append((e[-1], eq, eu))
    return rows


def two_mass_force(t):
    """§6.5: F(t) = a sin(ωt), a = 10 N, ω = 5.25·2π rad/s."""
    return [10.0 * math.sin(5.25 * 2.0 * math.pi * t)]


def assert_converges_exactly(truth, est, dt, n, reference=None, after=2.5):
    """A noise-free loop of the same model on a shared grid: the estimate
    starts off (error > 10 % of the largest |q|) and from `after` seconds on
    equals the plant state (through `reference`) to 1e-9 of the largest |q| and |u|."""
    import numpy as np

    err = np.array(estimate_errors(truth, est, dt, n, reference))
    x = np.array(truth)
    qmax = np.linalg.norm(x[:, :n], axis=1).max()
    umax = np.linalg.norm(x[:, n:], axis=1).max()
    assert err[0, 1] > 0.1 * qmax, (err[0, 1], qmax)
    late = err[err[:, 0] >= after]
    assert late[:, 1].max() < 1e-9 * qmax, (late[:, 1].max(), qmax)
    assert late[:, 2].max() < 1e-9 * umax, (late[:, 2].max(), umax)
