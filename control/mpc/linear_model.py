"""Linear state-space models, exact zero-order-hold discretization and the
relative-state reduction of thesis section 4.2.

All models here are time-invariant continuous ``x' = A x + B u`` or discrete
``x+ = A x + B u``; times are in seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class LinearModel:
    """A state-space model with named states and inputs.

    ``dt`` is ``None`` for a continuous-time model and the sample time (s) for a
    discrete one.
    """

    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    dt: float | None = None

    def __post_init__(self):
        A = np.asarray(self.A, dtype=float)
        B = np.asarray(self.B, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"LinearModel.A must be square, got shape {A.shape}")
        if B.ndim != 2 or B.shape[0] != A.shape[0]:
            raise ValueError(f"LinearModel.B must have {A.shape[0]} rows, got shape {B.shape}")
        if len(self.states) != A.shape[0]:
            raise ValueError(f"LinearModel.states has {len(self.states)} names for {A.shape[0]} states")
        if len(self.inputs) != B.shape[1]:
            raise ValueError(f"LinearModel.inputs has {len(self.inputs)} names for {B.shape[1]} inputs")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"LinearModel.dt must be positive, got {self.dt}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    def index(self, name: str) -> int:
        """Index of a state by name (ValueError naming the state if absent)."""
        try:
            return self.states.index(name)
        except ValueError:
            raise ValueError(f"state {name!r} not in model states {self.states}") from None

    def input_index(self, name: str) -> int:
        try:
            return self.inputs.index(name)
        except ValueError:
            raise ValueError(f"input {name!r} not in model inputs {self.inputs}") from None


def c2d_zoh(model: LinearModel, dt: float) -> LinearModel:
    """Exact ZOH discretization: Ad = e^{A dt}, Bd = int_0^dt e^{A s} ds B.

    Uses the block matrix exponential expm([[A, B], [0, 0]] dt), which is exact
    also for singular A (integrators), unlike A^{-1}(Ad - I)B.
    """
    if model.dt is not None:
        raise ValueError("c2d_zoh expects a continuous-time model (dt=None)")
    if not dt > 0:
        raise ValueError(f"sample time must be positive, got {dt}")
    nx, nu = model.nx, model.nu
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx] = model.A
    M[:nx, nx:] = model.B
    E = expm(M * dt)
    return LinearModel(E[:nx, :nx], E[:nx, nx:], model.states, model.inputs, dt)


def block_diag_models(a: LinearModel, b: LinearModel, prefix_a: str = "", prefix_b: str = "") -> LinearModel:
    """Stack two decoupled models: x = [x_a; x_b], u = [u_a; u_b]."""
    if (a.dt is None) != (b.dt is None) or (a.dt is not None and abs(a.dt - b.dt) > 1e-12):
        raise ValueError("block_diag_models: both models must share the same time base")
    A = np.zeros((a.nx + b.nx,) * 2)
    B = np.zeros((a.nx + b.nx, a.nu + b.nu))
    A[: a.nx, : a.nx] = a.A
    A[a.nx :, a.nx :] = b.A
    B[: a.nx, : a.nu] = a.B
    B[a.nx :, a.nu :] = b.B
    states = tuple(prefix_a + s for s in a.states) + tuple(prefix_b + s for s in b.states)
    inputs = tuple(prefix_a + s for s in a.inputs) + tuple(prefix_b + s for s in b.inputs)
    return LinearModel(A, B, states, inputs, a.dt)


@dataclass(frozen=True)
class RelativeReduction:
    """The N matrix of section 4.2: x_bar = N x.

    The positions of the two vehicles (drone pos_a, platform pos_b, each pair of
    indices in the stacked state) are replaced by their differences
    (delta = pos_a - pos_b) placed first; all other states follow in order.
    """

    N: np.ndarray
    states: tuple[str, ...]
    keep: tuple[int, ...] = field(default=())

    def reduce(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float) @ self.N.T


def relative_reduction(model: LinearModel, pos_a: tuple[str, ...], pos_b: tuple[str, ...],
                       rel_names: tuple[str, ...] = ("dx", "dy")) -> RelativeReduction:
    """Build N that maps the stacked state to [delta positions, other states]."""
    if len(pos_a) != len(pos_b) or len(pos_a) != len(rel_names):
        raise ValueError("relative_reduction: pos_a, pos_b and rel_names must have equal length")
    ia = [model.index(n) for n in pos_a]
    ib = [model.index(n) for n in pos_b]
    rest = [i for i in range(model.nx) if i not in ia and i not in ib]
    nr = len(ia) + len(rest)
    N = np.zeros((nr, model.nx))
    for r, (i, j) in enumerate(zip(ia, ib)):
        N[r, i] = 1.0
        N[r, j] = -1.0
    for r, i in enumerate(rest, start=len(ia)):
        N[r, i] = 1.0
    states = tuple(rel_names) + tuple(model.states[i] for i in rest)
    return RelativeReduction(N, states, tuple(rest))


def reduce_model(model: LinearModel, red: RelativeReduction) -> LinearModel:
    """Reduced model x_bar+ = A_bar x_bar + B_bar u with A_bar = N A N^+, B_bar = N B.

    Valid when the absolute positions do not feed back into the dynamics (they
    are pure integrators), i.e. when N A = A_bar N holds exactly; this is checked.
    """
    Np = np.linalg.pinv(red.N)
    A_bar = red.N @ model.A @ Np
    B_bar = red.N @ model.B
    err = np.abs(red.N @ model.A - A_bar @ red.N).max()
    if err > 1e-9 * max(1.0, np.abs(model.A).max()):
        raise ValueError(f"reduce_model: dynamics depend on absolute positions (residual {err:.3g}); "
                         "the relative reduction is not exact for this model")
    return LinearModel(A_bar, B_bar, red.states, model.inputs, model.dt)


def numerical_jacobians(f, x0: np.ndarray, u0: np.ndarray, eps: float = 1e-6):
    """Central-difference Jacobians (df/dx, df/du) of f(x, u) at (x0, u0).

    Used to check the analytic linearizations against the nonlinear models.
    """
    x0 = np.asarray(x0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    f0 = np.asarray(f(x0, u0), dtype=float)
    A = np.zeros((f0.size, x0.size))
    B = np.zeros((f0.size, u0.size))
    for i in range(x0.size):
        d = np.zeros_like(x0)
        d[i] = eps
        A[:, i] = (np.asarray(f(x0 + d, u0)) - np.asarray(f(x0 - d, u0))) / (2 * eps)
    for i in range(u0.size):
        d = np.zeros_like(u0)
        d[i] = eps
        B[:, i] = (np.asarray(f(x0, u0 + d)) - np.asarray(f(x0, u0 - d))) / (2 * eps)
    return A, B


def rk4_step(f, x: np.ndarray, u: np.ndarray, dt: float, substeps: int = 10, t: float = 0.0, **kw) -> np.ndarray:
    """Integrate x' = f(x, u, t=..., **kw) over dt with the input held (ZOH), RK4 substeps."""
    h = dt / substeps
    x = np.asarray(x, dtype=float).copy()
    for i in range(substeps):
        ti = t + i * h
        k1 = f(x, u, t=ti, **kw)
        k2 = f(x + 0.5 * h * k1, u, t=ti + 0.5 * h, **kw)
        k3 = f(x + 0.5 * h * k2, u, t=ti + 0.5 * h, **kw)
        k4 = f(x + h * k3, u, t=ti + h, **kw)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
