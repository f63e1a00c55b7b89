"""Input handling shared by the fractal and HRV measures: one series per row."""

from __future__ import annotations

import numpy as np

from .._validate import finite_array
from ..errors import BadInput

__all__ = ["as_rows", "masked_line_fit", "shaped"]


def as_rows(x, name: str = "x") -> tuple[np.ndarray, bool]:
    """Return ``x`` as a finite float64 array of shape (rows, N) and whether it was 1-D.

    Raises
    ------
    BadInput
        ``x`` is not numeric, not 1-D or 2-D, or holds NaN/inf (naming the first bad index).
    """
    if hasattr(x, "rr") and not isinstance(x, np.ndarray):  # an RRSeries
        x = x.rr
    a = finite_array(x, name)
    if a.ndim not in (1, 2):
        raise BadInput(
            f"{name} must be 1-D (one series) or 2-D (one series per row), got {a.shape}"
        )
    return (a[np.newaxis, :], True) if a.ndim == 1 else (a, False)


def shaped(values: np.ndarray, one_d: bool):
    """Undo :func:`as_rows` on a per-row result: a NumPy scalar for a 1-D input."""
    return values[0] if one_d else values


def masked_line_fit(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line ``y = slope * x + intercept`` for each row of ``y``, ignoring NaN.

    ``x`` has shape (k,), ``y`` shape (rows, k). Equal to ``np.polyfit(x[ok], y[ok], 1)`` row by
    row; rows with fewer than two finite points give NaN.
    """
    ok = np.isfinite(y)
    w = ok.astype(float)
    yz = np.where(ok, y, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        sw = w.sum(axis=-1)
        xbar = (w * x).sum(axis=-1) / sw
        ybar = yz.sum(axis=-1) / sw
        dx = (x - xbar[:, None]) * w
        slope = (dx * (yz - ybar[:, None])).sum(axis=-1) / (dx * dx).sum(axis=-1)
        intercept = ybar - slope * xbar
    few = sw < 2
    slope[few] = np.nan
    intercept[few] = np.nan
    return slope, intercept
