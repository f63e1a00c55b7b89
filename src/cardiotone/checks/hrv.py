"""Time- and frequency-domain heart-rate-variability indices (numpy/scipy only)."""

from __future__ import annotations

import numpy as np

__all__ = ["rmssd", "sdnn"]


def sdnn(rr) -> np.ndarray:
    """Standard deviation of the intervals (ddof=1), per row of a 1-D or 2-D array."""
    return np.std(np.asarray(rr, dtype=float), axis=-1, ddof=1)


def rmssd(rr, *, differences: bool = False) -> np.ndarray:
    """Root mean square of successive differences, per row.

    With ``differences=True`` the input already holds the successive differences (so that
    gaps left by cleaning can be excluded by the caller).
    """
    x = np.asarray(rr, dtype=float)
    d = x if differences else np.diff(x, axis=-1)
    return np.sqrt(np.mean(d * d, axis=-1))
