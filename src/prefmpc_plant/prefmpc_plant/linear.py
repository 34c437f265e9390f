"""Linear time-invariant plant models: the paper's oscillating masses (eq:lin_sys) and YAML files.

A plant is x(t+1) = A x(t) + B u(t), y(t) = C x(t) (eq:sys, eq:lin_sys) with the input box U, the
state box X (eq:prefMPC:constr:x; +-inf entries mean "no bound") and the box X0 from which initial
states are drawn (the paper's cal X_0). A `LinearPlant` is also the MPC's model of every other
plant (`prefmpc_plant.nonlinear`): the linearization at its operating point. Its states, outputs
and inputs carry names and units (for the labelling page, docs/plants.md) and it may carry the
learning defaults that suit it (`LEARNING_DEFAULTS`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.linalg

MODELS_DIR = Path(__file__).resolve().parent / "models"
DEFAULT_PLANT = "oscillating_masses"

_BOX_KEYS = ("u_min", "u_max", "x_min", "x_max", "x0_min", "x0_max")
NAME_FIELDS = {
    "state_names": ("nx", "x"),
    "output_names": ("ny", "y"),
    "input_names": ("nu", "u"),
    "state_units": ("nx", ""),
    "output_units": ("ny", ""),
    "input_units": ("nu", ""),
}
"""Per-component labels of a plant: field -> (its size, the default: prefix + index, or "")."""
LEARNING_DEFAULTS = ("horizon", "n_steps", "eps", "c0_log10_range")
"""The learning settings a plant may choose for itself (its ``defaults``): the MPC's horizon, the
steps of an episode, the settling band and the decades of the C^0 weights. What suits one plant
does not suit another (a fast unstable pole wants a short period and more steps); the graph and
the experiment take them unless the user sets them."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)  # always a private copy
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """Discrete-time LTI plant x+ = A x + B u, y = C x with boxes U, X and X0 (eq:lin_sys).

    Arrays are stored as read-only float64 copies. ``x_min``/``x_max`` may hold +-inf (no state
    bound); every other array must be finite.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ts: float
    u_min: np.ndarray
    u_max: np.ndarray
    x_min: np.ndarray
    x_max: np.ndarray
    x0_min: np.ndarray
    x0_max: np.ndarray
    name: str = "plant"
    state_names: Sequence[str] = ()
    output_names: Sequence[str] = ()
    input_names: Sequence[str] = ()
    state_units: Sequence[str] = ()
    output_units: Sequence[str] = ()
    input_units: Sequence[str] = ()
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        for field in ("A", "B", "C", *_BOX_KEYS):
            try:
                value = _readonly(getattr(self, field))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"plant {field} is not a numeric array: {exc}") from exc
            object.__setattr__(self, field, value)
        A, B, C = self.A, self.B, self.C
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ValueError(f"plant A must be a non-empty square matrix, got shape {A.shape}")
        nx = A.shape[0]
        if B.ndim != 2 or B.shape[0] != nx or B.shape[1] == 0:
            raise ValueError(f"plant B must have shape ({nx}, nu) with nu >= 1, got {B.shape}")
        if C.ndim != 2 or C.shape[1] != nx or C.shape[0] == 0:
            raise ValueError(f"plant C must have shape (ny, {nx}) with ny >= 1, got {C.shape}")
        nu = B.shape[1]
        for field, n in (("u_min", nu), ("u_max", nu), ("x_min", nx), ("x_max", nx)):
            self._check_vector(field, n)
        for field in ("x0_min", "x0_max"):
            self._check_vector(field, nx)
        for field in ("A", "B", "C", "u_min", "u_max", "x0_min", "x0_max"):
            if not np.all(np.isfinite(getattr(self, field))):
                raise ValueError(f"plant {field} must be finite, got {getattr(self, field)}")
        if np.any(np.isnan(self.x_min)) or np.any(np.isnan(self.x_max)):
            raise ValueError("plant x_min/x_max must not contain NaN (use +-inf for no bound)")
        for lo, hi in (("u_min", "u_max"), ("x_min", "x_max"), ("x0_min", "x0_max")):
            bad = np.flatnonzero(getattr(self, lo) > getattr(self, hi))
            if bad.size:
                raise ValueError(f"plant {lo} > {hi} at index {bad.tolist()}")
        if np.any(self.x0_min < self.x_min) or np.any(self.x0_max > self.x_max):
            raise ValueError("plant X0 box [x0_min, x0_max] must lie inside X [x_min, x_max]")
        try:
            Ts = float(self.Ts)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"plant Ts must be a number, got {self.Ts!r}") from exc
        if not np.isfinite(Ts) or Ts <= 0.0:
            raise ValueError(f"plant Ts must be a positive finite number of seconds, got {Ts}")
        object.__setattr__(self, "Ts", Ts)
        object.__setattr__(self, "name", str(self.name))
        for key, (size, default) in NAME_FIELDS.items():
            texts = labels(key, getattr(self, key), getattr(self, size), default)
            object.__setattr__(self, key, texts)
        object.__setattr__(self, "defaults", learning_defaults(self.defaults))

    def _check_vector(self, field: str, n: int) -> None:
        value = getattr(self, field)
        if value.ndim == 0:  # scalars broadcast
            value = _readonly(np.full(n, value))
            object.__setattr__(self, field, value)
        if value.shape != (n,):
            raise ValueError(f"plant {field} must have shape ({n},), got {value.shape}")

    @property
    def nx(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        return self.B.shape[1]

    @property
    def ny(self) -> int:
        return self.C.shape[0]

    @property
    def has_state_box(self) -> bool:
        """True if any component of X is bounded."""
        return bool(np.any(np.isfinite(self.x_min)) or np.any(np.isfinite(self.x_max)))

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """x+ = A x + B u (eq:lin_sys:x); x (..., nx), u (..., nu) broadcast over leading dims."""
        return np.asarray(x) @ self.A.T + np.asarray(u) @ self.B.T

    def recoverable(self, x: np.ndarray) -> np.ndarray:
        """Whether the plant can still be brought back from x (..., nx): everywhere, for a linear
        plant (a nonlinear one may leave its recoverable region, `prefmpc_plant.nonlinear`)."""
        return np.ones(np.shape(x)[:-1], dtype=bool)

    def output(self, x: np.ndarray) -> np.ndarray:
        """y = C x (eq:lin_sys:y) for x of shape (..., nx)."""
        return np.asarray(x) @ self.C.T

    def sample_x0(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` initial states drawn uniformly, element by element, from X0; shape (n, nx)."""
        return rng.uniform(self.x0_min, self.x0_max, size=(int(n), self.nx))

    def contains_x0(self, x: np.ndarray, tol: float = 1e-12) -> bool | np.ndarray:
        """Whether x (..., nx) lies in X0 enlarged by ``tol``; one bool per leading index."""
        x = np.asarray(x, dtype=np.float64)
        inside = (x >= self.x0_min - tol) & (x <= self.x0_max + tol)
        result = np.all(inside, axis=-1)
        return bool(result) if result.ndim == 0 else result

    def equals(self, other: LinearPlant) -> bool:
        """Exact equality of every matrix, box, Ts, name, label and default."""
        return (
            self.name == other.name
            and self.Ts == other.Ts
            and all(getattr(self, f) == getattr(other, f) for f in NAME_FIELDS)
            and dict(self.defaults) == dict(other.defaults)
            and all(
                np.array_equal(getattr(self, f), getattr(other, f))
                for f in ("A", "B", "C", *_BOX_KEYS)
            )
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LinearPlant):
            return NotImplemented
        return self.equals(other)

    __hash__ = None  # type: ignore[assignment]


def labels(what: str, values: Sequence[str], n: int, default: str) -> tuple[str, ...]:
    """``values`` as n strings; none given: ``default`` + "1".."n" for names, "" for units."""
    if isinstance(values, str):
        raise ValueError(f"plant {what} must be a list of {n} strings, got the string {values!r}")
    out = tuple(str(v) for v in values)
    if not out:
        return tuple(f"{default}{i + 1}" if default else "" for i in range(n))
    if len(out) != n:
        raise ValueError(f"plant {what} must have {n} entries, got {len(out)}: {list(out)}")
    return out


def learning_defaults(values: Mapping[str, Any]) -> Mapping[str, Any]:
    """A plant's learning defaults, checked: only `LEARNING_DEFAULTS`, each of its kind."""
    if not isinstance(values, Mapping):
        raise ValueError(f"plant defaults must be a mapping, got {type(values).__name__}")
    unknown = sorted(set(values) - set(LEARNING_DEFAULTS))
    if unknown:
        raise ValueError(f"plant defaults {unknown}: a plant may set {list(LEARNING_DEFAULTS)}")
    out: dict[str, Any] = {}
    for key, value in values.items():
        if key in ("horizon", "n_steps"):
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"plant default {key} must be a positive integer, got {value!r}")
            out[key] = int(value)
        elif key == "eps":
            if not (np.isfinite(float(value)) and float(value) > 0):
                raise ValueError(f"plant default eps must be positive, got {value!r}")
            out[key] = float(value)
        else:
            lo, hi = (float(v) for v in value)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"plant default c0_log10_range must be [lo, hi], got {value!r}")
            out[key] = (lo, hi)
    return MappingProxyType(out)


def discretize(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization: expm([[Ac, Bc], [0, 0]] Ts) = [[A, B], [0, I]]."""
    Ac = np.asarray(Ac, dtype=np.float64)
    Bc = np.asarray(Bc, dtype=np.float64)
    if Ac.ndim != 2 or Ac.shape[0] != Ac.shape[1]:
        raise ValueError(f"Ac must be square, got shape {Ac.shape}")
    if Bc.ndim != 2 or Bc.shape[0] != Ac.shape[0]:
        raise ValueError(f"Bc must have shape ({Ac.shape[0]}, nu), got {Bc.shape}")
    if not (np.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be positive and finite, got {Ts}")
    nx, nu = Bc.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx] = Ac
    M[:nx, nx:] = Bc
    E = scipy.linalg.expm(M * Ts)
    return E[:nx, :nx].copy(), E[:nx, nx:].copy()


def oscillating_masses_continuous(
    masses: tuple[float, ...] = (1.0, 0.5, 1.0), k: float = 2.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ac, Bc, C) of masses in a chain with springs of stiffness k to each other and both walls.

    State (p_1..p_n, v_1..v_n), inputs: a force on the first and on the last mass, y = positions.
    """
    m = np.asarray(masses, dtype=np.float64)
    n = m.size
    if n < 2 or np.any(m <= 0) or not np.all(np.isfinite(m)):
        raise ValueError(f"need at least two positive finite masses, got {masses}")
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"spring stiffness k must be positive, got {k}")
    K = k * (-2.0 * np.eye(n) + np.eye(n, k=1) + np.eye(n, k=-1))
    F = np.zeros((n, 2))
    F[0, 0] = 1.0
    F[-1, 1] = 1.0
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [K / m[:, None], np.zeros((n, n))]])
    Bc = np.vstack([np.zeros((n, 2)), F / m[:, None]])
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    return Ac, Bc, C


def oscillating_masses(
    masses: tuple[float, ...] = (1.0, 0.5, 1.0),
    k: float = 2.0,
    Ts: float = 0.2,
    u_max: float = 2.0,
) -> LinearPlant:
    """The paper's oscillating masses (sec:results): |u| <= u_max, X0 = {|p|<=0.2, |v|<=0.05}."""
    Ac, Bc, C = oscillating_masses_continuous(masses, k)
    A, B = discretize(Ac, Bc, Ts)
    n = len(masses)
    x0_max = np.concatenate([np.full(n, 0.2), np.full(n, 0.05)])
    return LinearPlant(
        A=A,
        B=B,
        C=C,
        Ts=Ts,
        u_min=np.full(2, -u_max),
        u_max=np.full(2, u_max),
        x_min=np.full(2 * n, -np.inf),
        x_max=np.full(2 * n, np.inf),
        x0_min=-x0_max,
        x0_max=x0_max,
        name="oscillating_masses",
        state_names=(*(f"p{i + 1}" for i in range(n)), *(f"v{i + 1}" for i in range(n))),
        output_names=tuple(f"p{i + 1}" for i in range(n)),
        input_names=("F1", "F2"),
        state_units=("m",) * n + ("m/s",) * n,
        output_units=("m",) * n,
        input_units=("N", "N"),
    )


def _yaml_array(data: dict[str, Any], key: str, path: str) -> np.ndarray:
    try:
        return np.asarray(data[key], dtype=np.float64)
    except KeyError:
        raise ValueError(f"{path}: missing key {key!r}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: key {key!r} is not a numeric array: {exc}") from exc


def _yaml_bound(data: dict[str, Any], key: str, path: str, default: float | None) -> Any:
    if key not in data:
        if default is None:
            raise ValueError(f"{path}: missing key {key!r}")
        return default
    value = data[key]
    if isinstance(value, str):  # YAML writes infinity as .inf; accept "inf"/"-inf" strings too
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"{path}: key {key!r} is not a number: {value!r}") from None
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: key {key!r} is not numeric: {exc}") from exc


YAML_KEYS = frozenset(
    {"name", "Ts", "A", "B", "Ac", "Bc", "C", *_BOX_KEYS, *NAME_FIELDS, "defaults"}
)
"""The keys of the YAML format (any other is refused: a misspelt bound would go unnoticed)."""


def plant_from_dict(data: dict[str, Any], source: str = "<dict>") -> LinearPlant:
    """Build a plant from a mapping in the YAML format (see models/oscillating_masses.yaml).

    Either discrete ``A, B, C`` (``Ts`` optional, default 1.0) or continuous ``Ac, Bc, C, Ts``
    (discretized with zero-order hold). Boxes ``u_min, u_max, x0_min, x0_max`` are required,
    ``x_min, x_max`` default to -inf/+inf; scalars broadcast to every component. Optional:
    the labels `NAME_FIELDS` (lists of strings) and ``defaults`` (`LEARNING_DEFAULTS`).
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping at top level, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - YAML_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown keys {unknown}; the format has {sorted(YAML_KEYS)}")
    has_discrete = "A" in data or "B" in data
    has_continuous = "Ac" in data or "Bc" in data
    if has_discrete and has_continuous:
        raise ValueError(f"{source}: give either discrete A, B or continuous Ac, Bc, not both")
    if has_continuous:
        if "Ts" not in data:
            raise ValueError(f"{source}: missing key 'Ts' (required with continuous Ac, Bc)")
        Ts = data["Ts"]
        try:
            A, B = discretize(_yaml_array(data, "Ac", source), _yaml_array(data, "Bc", source), Ts)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from exc
    elif has_discrete:
        A, B = _yaml_array(data, "A", source), _yaml_array(data, "B", source)
        Ts = data.get("Ts", 1.0)
    else:
        raise ValueError(f"{source}: missing key 'A' (discrete A, B) or 'Ac' (continuous Ac, Bc)")
    C = _yaml_array(data, "C", source)
    boxes = {
        "u_min": _yaml_bound(data, "u_min", source, None),
        "u_max": _yaml_bound(data, "u_max", source, None),
        "x_min": _yaml_bound(data, "x_min", source, -np.inf),
        "x_max": _yaml_bound(data, "x_max", source, np.inf),
        "x0_min": _yaml_bound(data, "x0_min", source, None),
        "x0_max": _yaml_bound(data, "x0_max", source, None),
    }
    extra = {key: data[key] for key in (*NAME_FIELDS, "defaults") if key in data}
    name = str(data.get("name", Path(source).stem))
    try:
        return LinearPlant(A=A, B=B, C=C, Ts=Ts, name=name, **boxes, **extra)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from exc


def load_plant(path: str | Path) -> LinearPlant:
    """Read a plant from a YAML file (format of :func:`plant_from_dict`)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read plant file {path}: {exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: invalid YAML: {exc}") from exc
    return plant_from_dict(data, str(path))


def resampled(model: str, plant: LinearPlant, ts: float) -> LinearPlant:
    """The linear `plant` that `model` names, sampled at ``ts`` instead (continuous models)."""
    import yaml

    if model == DEFAULT_PLANT:
        return oscillating_masses(Ts=ts)
    path = Path(model)
    if path.suffix not in (".yaml", ".yml") or not path.exists():
        path = MODELS_DIR / f"{model}.yaml"
    data = yaml.safe_load(path.read_text()) if path.exists() else None
    if not isinstance(data, dict) or "Ac" not in data:
        raise ValueError(f"{model} is a discrete-time model sampled at {plant.Ts} s; ts={ts}")
    return plant_from_dict({**data, "Ts": ts}, str(path))
