"""impactobs: state observers for mechanical systems with impacts.

Equation numbers are the seed monograph's. Arrays are float64 (contact
flags bool), C-contiguous, one row per sample. Bad input raises TypeError
(wrong type or dtype) or ValueError (shape, non-finite numbers, model file
problems, with the core's message); numerical failures raise RuntimeError.
"""

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

F64Array = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
ArrayLike1 = Union[F64Array, Sequence[float]]

class Model:
    """Linear mechanical model (5.3)/(6.1): M u' + D u + K q = force_input f,
    unilateral constraints g = Wᵀq + offset ≥ 0 with Newton restitution,
    optional non-opening Coulomb contacts (5.3)–(5.5), (7.2), output
    y = G x, x = (q, u) (6.14d). Validated as the CLI validates model files.
    Picklable (as its TOML text, exact)."""

    @staticmethod
    def from_file(path: Union[str, PathLike[str]]) -> Model:
        """Read and validate a TOML model file (ValueError naming the field
        and line; a directory, device or FIFO is refused)."""
    @staticmethod
    def from_toml(text: str) -> Model:
        """Parse and validate TOML model text."""
    @staticmethod
    def thesis_oscillator() -> Model:
        """The chapter-7 impact oscillator (7.1)–(7.2), the CLI's default."""
    def to_toml(self) -> str:
        """The model as model-file text (round-trips exactly)."""
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int:
        """n, degrees of freedom."""
    @property
    def num_constraints(self) -> int:
        """m, unilateral constraints."""
    @property
    def num_inputs(self) -> int:
        """s, force inputs."""
    @property
    def num_outputs(self) -> int:
        """p, rows of G."""
    @property
    def num_friction(self) -> int: ...
    @property
    def mass(self) -> F64Array:
        """M (n, n)."""
    @property
    def damping(self) -> F64Array:
        """D (n, n)."""
    @property
    def stiffness(self) -> F64Array:
        """K (n, n)."""
    @property
    def force_input(self) -> F64Array:
        """(n, s): generalised force = force_input · f."""
    @property
    def output(self) -> F64Array:
        """G (p, 2n) of (6.14d)."""
    @property
    def w(self) -> F64Array:
        """W (n, m): constraint directions, g = Wᵀq + offsets."""
    @property
    def offsets(self) -> F64Array:
        """(m,)."""
    @property
    def restitution(self) -> F64Array:
        """(m,) restitution coefficients."""
    @property
    def friction_w(self) -> F64Array:
        """(n, friction contacts): tangential directions, γ_T = wᵀu."""
    @property
    def friction_mu_normal(self) -> F64Array:
        """(2, friction contacts): μ and the known normal force."""

def simulate(
    model: Model,
    dt: float,
    steps: int,
    x0: Optional[ArrayLike1] = None,
    force: Optional[Union[F64Array, Sequence[float]]] = None,
    scheme: str = "paoli-schatzman",
    every: int = 1,
) -> dict[str, F64Array]:
    """Time-step `model` as `impactobs simulate` does: the Paoli–Schatzman
    scheme (3.63)–(3.67), (6.4)–(6.5) (scheme="paoli-schatzman", forces at
    t_k, q₋₁ = q₀ − dt u₀) or Moreau's midpoint scheme (3.59)–(3.62)
    (scheme="moreau", forces at t_k + dt/2).

    x0: (2n,) initial state (q, u), default zeros. force: None (zero), a
    constant (s,) vector, or a (steps, s) array whose row k drives the step
    from t_k to t_{k+1}. Keeps rows k = 0, every, 2·every, …

    Returns {"t": (N,), "q": (N, n), "u": (N, n), "gaps": (N, m),
    "impulses": (N, m)}: row k is the state at t = k·dt, its gaps and the
    normal percussions of the step that ended there (0 in row 0) — the
    columns t, q, u, g, p of the CLI's CSV/.npy, bit for bit. The loop runs
    in Rust with the GIL released. RuntimeError when a step fails or the
    state diverges (|x| > 1e100)."""

class Design:
    """A gain design: `report` is what `impactobs design --json` prints
    (observer, dt, objective, feasible, certified, certificate, noise,
    observability (rank of O, P-matrix test of (6.24)), gains, mu,
    friction_channels). Picklable (as its report)."""

    @property
    def report(self) -> dict[str, Any]: ...
    @property
    def observer(self) -> str: ...
    @property
    def feasible(self) -> bool:
        """The LMI (6.41) (or its extended analogue) was found feasible."""
    @property
    def certified(self) -> bool:
        """A certificate P of (6.40) holds, checked independently of the solver."""
    @property
    def gains(self) -> dict[str, F64Array]:
        """L1 (2n, p), L2 (c, p) of (6.34); L3..L6 for the extended observer
        (6.42)–(6.45); physical coordinates x = (q, u), w = P_k. Empty
        without gains."""
    @property
    def P(self) -> Optional[F64Array]:
        """Certificate P (2n, 2n) of (6.40), None when uncertified."""
    @property
    def mu(self) -> float:
        """Decay rate μ of (6.40)."""
    @staticmethod
    def from_report(report: Mapping[str, Any]) -> Design:
        """The design a report describes (the inverse of `report`)."""

def design(
    model: Model,
    observer: str,
    dt: float,
    objective: str = "small-gains",
    sigma_y: Optional[float] = None,
    sigma_f: Optional[float] = None,
    model_error: Optional[float] = None,
) -> Design:
    """Gains for the passivity-based observer (6.34) (observer="passivity")
    or the extended one (6.42)–(6.45) ("extended-passivity") at step dt, as
    `impactobs design --json`: objective "feasibility" or "small-gains" (the
    LMI (6.41), §6.5 scaling), "kalman" (steady-state Kalman gains for the
    noise levels, certified only if a P of (6.40) is found) or "robust"
    (certified ℓ2 bound γ). Noise defaults: σ_y = 2 µm, σ_f = 0.05 N, model
    error 0.3 N (the virtual chapter-7 experiment). Infeasible is a result
    (feasible False), not an error. The SDP runs with the GIL released."""

class Observer:
    """An observer of chapters 5–6, driven by the measurement stream y_k =
    G x_k (+ noise), forces f_k and contact flags χ of (t_{k−1}, t_k]:

    kind: "simulation" (open loop), "baumann-leine" (5.8)–(5.9), (5.13),
    (5.19), "tanwani-reduced" (5.22)–(5.23), (7.4), "tanwani-full"
    (5.26)–(5.27), (7.5), "passivity" (6.34), "extended-passivity"
    (6.42)–(6.45), "deadbeat" (6.24)–(6.27).

    gains: None (the seed's Tanwani gains of §7.3; passivity types get gains
    designed with the default objective), a Design, or a dict with keys
    "L", "L1".."L6", "P", "mu". q0, u0: initial estimate (default zeros);
    t0: time of the first sample."""

    def __init__(
        self,
        model: Model,
        kind: str,
        dt: float,
        gains: Optional[Union[Design, Mapping[str, Any]]] = None,
        q0: Optional[ArrayLike1] = None,
        u0: Optional[ArrayLike1] = None,
        t0: float = 0.0,
        contact_threshold: Optional[float] = None,
    ) -> None: ...
    def run(
        self, y: F64Array, f: Optional[F64Array] = None, contact: Optional[BoolArray] = None
    ) -> dict[str, F64Array]:
        """Steps through N samples: y (N, p), f (N, s) (None: zero), contact
        (N, m) bool (None: no contact). Continues from the current state.
        Returns {"t": (N,), "x_hat": (N, 2n)}: estimate k = (q̂, û) after
        sample k and the time it refers to (t0 + (k + offset)·dt, offset +1
        for the predictor (6.34), as the FMU's estimate_time). The loop runs
        in Rust with the GIL released. A bad row (NaN, …) raises ValueError
        naming it; the rows before it were taken."""
    def step(
        self, y: ArrayLike1, f: Optional[ArrayLike1] = None, contact: Optional[Sequence[bool]] = None
    ) -> F64Array:
        """One sample; returns the new estimate (2n,)."""
    def reset(self, q0: Optional[ArrayLike1] = None, u0: Optional[ArrayLike1] = None) -> None:
        """Restart from the initial estimate (or the given one)."""
    def get_state(self) -> bytes:
        """The complete internal state (the core's saved-state bytes)."""
    def set_state(self, state: bytes, samples: Optional[int] = None) -> None:
        """Restore a state of an observer of the same kind and model."""
    @property
    def x_hat(self) -> F64Array: ...
    @property
    def t(self) -> float:
        """Time of the current estimate."""
    @property
    def samples(self) -> int: ...
    @property
    def estimate_offset(self) -> int: ...
    @property
    def certified(self) -> Optional[bool]: ...
    @property
    def kind(self) -> str: ...
    @property
    def dt(self) -> float: ...

def compare(
    model: Optional[Union[Model, str, PathLike[str]]] = None,
    duration: float = 100.0,
    seed: int = 1,
    dt6: Optional[float] = None,
    model_error: Optional[float] = None,
    spring_mode: bool = False,
    out: Optional[Union[str, PathLike[str]]] = None,
    args: Sequence[str] = (),
    binary: Optional[Union[str, PathLike[str]]] = None,
) -> dict[str, Any]:
    """The virtual chapter-7 experiment (§7.5, Table 7.2): runs `impactobs
    compare` and returns its table.json (rows with e_q, e_u, e_q_rel,
    e_u_rel of (7.6)–(7.7), ...). `args` are passed on to the CLI; `out`
    keeps the figures. The CLI is `binary`, else $IMPACTOBS_BIN, else the
    one built beside this module, else `impactobs` on PATH."""
