"""The MPC objective parameters theta = (Q, R, P) of eq:quad_cost: validation, serialisation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

SYMMETRY_RTOL = 1e-9
"""Largest |M - M'| allowed, relative to max |M| (scale 1 if M is tiny)."""
PSD_RTOL = 1e-10
"""Smallest eigenvalue allowed for Q and P is -PSD_RTOL * scale (round-off of a PSD matrix)."""
PD_RTOL = 1e-12
"""Smallest eigenvalue required for R is PD_RTOL * scale (strictly positive)."""


class InvalidThetaError(ValueError):
    """A theta that cannot define the MPC objective; the message says which matrix and why."""


def _matrix(value: Any, name: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidThetaError(f"{name} is not a numeric matrix: {exc}") from exc
    if a.ndim != 2:
        raise InvalidThetaError(f"{name} must be a 2-D matrix, got {a.ndim}-D shape {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Theta:
    """theta = (Q, R, P) of eq:quad_cost: stage state, stage input and terminal weights.

    The matrices are stored as read-only float64 copies. Construction only checks that each is a
    2-D numeric array; :meth:`validate` checks them against a plant's (nx, nu).
    """

    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray

    def __post_init__(self) -> None:
        for name in ("Q", "R", "P"):
            object.__setattr__(self, name, _matrix(getattr(self, name), name))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Theta):
            return NotImplemented
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in ("Q", "R", "P"))

    __hash__ = None  # type: ignore[assignment]

    @property
    def nx(self) -> int:
        return self.Q.shape[0]

    @property
    def nu(self) -> int:
        return self.R.shape[0]

    def validate(self, nx: int, nu: int) -> Theta:
        """Check shapes, finiteness, symmetry, Q, P PSD and R PD; return self or raise.

        Raises:
            InvalidThetaError: naming the matrix and what is wrong with it.
        """
        for name, n in (("Q", nx), ("R", nu), ("P", nx)):
            M = getattr(self, name)
            if M.shape != (n, n):
                raise InvalidThetaError(f"{name} must have shape ({n}, {n}), got {M.shape}")
            if not np.all(np.isfinite(M)):
                bad = np.argwhere(~np.isfinite(M))[0].tolist()
                raise InvalidThetaError(f"{name} has non-finite entries, first at {bad}")
            scale = float(np.max(np.abs(M)))
            asym = float(np.max(np.abs(M - M.T)))
            if asym > SYMMETRY_RTOL * max(scale, 1.0):
                raise InvalidThetaError(
                    f"{name} is not symmetric: max |{name} - {name}'| = {asym:.3g} "
                    f"(tolerance {SYMMETRY_RTOL * max(scale, 1.0):.3g})"
                )
            min_eig = float(np.linalg.eigvalsh(0.5 * (M + M.T))[0])
            if name == "R":
                if not min_eig > PD_RTOL * scale:
                    raise InvalidThetaError(
                        f"R is not positive definite: min eigenvalue {min_eig:.6g}"
                    )
            elif min_eig < -PSD_RTOL * scale:
                raise InvalidThetaError(
                    f"{name} is not positive semidefinite: min eigenvalue {min_eig:.6g}"
                )
        return self

    def symmetrized(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Q, R, P) with each matrix replaced by (M + M') / 2 (exactly symmetric)."""
        Q, R, P = (0.5 * (M + M.T) for M in (self.Q, self.R, self.P))
        return Q, R, P

    def to_dict(self) -> dict[str, list[list[float]]]:
        """{"Q": [[..]], "R": [[..]], "P": [[..]]} of Python floats (exact values)."""
        return {name: getattr(self, name).tolist() for name in ("Q", "R", "P")}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Theta:
        """Inverse of :meth:`to_dict`; raises InvalidThetaError naming a missing key."""
        try:
            return cls(Q=data["Q"], R=data["R"], P=data["P"])
        except KeyError as exc:
            raise InvalidThetaError(f"theta dict is missing key {exc.args[0]!r}") from None
        except TypeError as exc:
            raise InvalidThetaError(f"theta must be a mapping with Q, R, P: {exc}") from exc

    @classmethod
    def diagonal(cls, q: Any, r: Any, p: Any | None = None) -> Theta:
        """Theta with Q = diag(q), R = diag(r), P = diag(p) (P = Q when p is None)."""
        q = np.asarray(q, dtype=np.float64).ravel()
        r = np.asarray(r, dtype=np.float64).ravel()
        p = q if p is None else np.asarray(p, dtype=np.float64).ravel()
        return cls(Q=np.diag(q), R=np.diag(r), P=np.diag(p))

    def to_flat(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row-major flat float64 copies (q, r, p) of Q, R, P, as carried by messages."""
        q, r, p = (np.array(getattr(self, n), dtype=np.float64).ravel() for n in "QRP")
        return q, r, p

    @classmethod
    def from_flat(cls, nx: int, nu: int, q: Any, r: Any, p: Any) -> Theta:
        """Inverse of :meth:`to_flat`; raises InvalidThetaError on a wrong length."""
        mats = {}
        for name, flat, n in (("Q", q, nx), ("R", r, nu), ("P", p, nx)):
            try:
                a = np.asarray(flat, dtype=np.float64).ravel()
            except (TypeError, ValueError) as exc:
                raise InvalidThetaError(f"flat {name} is not numeric: {exc}") from exc
            if a.size != n * n:
                raise InvalidThetaError(
                    f"flat {name} must have {n}*{n} = {n * n} entries, got {a.size}"
                )
            mats[name] = a.reshape(n, n)
        return cls(**mats)
