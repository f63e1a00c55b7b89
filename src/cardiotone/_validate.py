"""Argument checks shared by every module: random generators and numeric arrays."""

from __future__ import annotations

import numpy as np

from .errors import BadInput

__all__ = ["as_rng", "finite_array"]


def as_rng(rng: None | int | np.random.Generator) -> np.random.Generator:
    """Normalise ``rng`` (None, an int seed or a Generator) to a :class:`numpy.random.Generator`."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (int, np.integer)):
        return np.random.default_rng(rng)
    raise BadInput(f"rng must be None, an int seed or a numpy Generator, not {type(rng).__name__}")


def finite_array(x, name: str, *, ndim: int | None = None, positive: bool = False) -> np.ndarray:
    """Return ``x`` as a float64 array, raising :class:`BadInput` naming ``name`` if it is not
    finite (or, with ``positive=True``, not strictly positive)."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BadInput(f"{name} must be numeric: {exc}") from None
    if ndim is not None and a.ndim != ndim:
        raise BadInput(f"{name} must be {ndim}-dimensional, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.ravel()))
        raise BadInput(f"{name} contains {bad.size} non-finite value(s) (first at index {bad[0]})")
    if positive and np.any(a <= 0):
        bad = np.flatnonzero(a.ravel() <= 0)
        raise BadInput(
            f"{name} must be > 0; {bad.size} value(s) are not (first {a.ravel()[bad[0]]!r} "
            f"at index {bad[0]})"
        )
    return a
