"""Exact fractional Gaussian noise by circulant embedding (Davies-Harte): ground truth of
known Hurst exponent for the fractal estimators.

References
----------
.. [1] R. B. Davies and D. S. Harte, "Tests for Hurst effect", Biometrika 74 (1987) 95-101.
.. [2] A. T. A. Wood and G. Chan, "Simulation of stationary Gaussian processes in [0, 1]^d",
   J. Comput. Graph. Stat. 3 (1994) 409-432.
.. [3] P. F. Craigmile, "Simulating a class of stationary Gaussian processes using the
   Davies-Harte algorithm", J. Time Ser. Anal. 24 (2003) 505-511 (the embedding is
   non-negative definite for fGn at every H).
"""

from __future__ import annotations

import numpy as np

from ._validate import as_rng
from .errors import BadInput

__all__ = ["fgn", "fgn_autocovariance"]


def fgn_autocovariance(k, H: float) -> np.ndarray:
    """Autocovariance of unit-variance fGn at lag ``k``:
    gamma(k) = (|k+1|^{2H} - 2|k|^{2H} + |k-1|^{2H}) / 2."""
    k = np.abs(np.asarray(k, dtype=float))
    h2 = 2.0 * H
    return 0.5 * (np.abs(k + 1) ** h2 - 2.0 * k**h2 + np.abs(k - 1) ** h2)


def fgn(n: int, H: float, *, size: int | None = None, rng=None) -> np.ndarray:
    """Exact samples of unit-variance fractional Gaussian noise with Hurst exponent ``H``.

    The covariance matrix of (X_1..X_n) is embedded in a circulant matrix of order 2n whose
    eigenvalues are the FFT of (gamma(0), ..., gamma(n), gamma(n-1), ..., gamma(1)) [1, 2]; with
    complex standard normal Z, ``FFT(sqrt(eigenvalues / 2n) * Z)`` has real and imaginary parts
    that are two independent exact draws (both are used).

    Parameters
    ----------
    n : int
        Length of each series (>= 1).
    H : float
        Hurst exponent, 0 < H < 1 (0.5 is white noise).
    size : int, optional
        Number of independent series; None returns one series of shape (n,), otherwise an array
        of shape (size, n).
    rng : None, int or numpy.random.Generator
        Random source.

    Returns
    -------
    ndarray
        The samples; partial sums S_k have Var(S_k) = k^{2H} exactly.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise BadInput(f"n must be a positive integer, got {n!r}")
    if not (0.0 < H < 1.0):
        raise BadInput(f"H must lie in (0, 1), got {H!r}")
    if size is not None and (
        isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1
    ):
        raise BadInput(f"size must be None or a positive integer, got {size!r}")
    gen = as_rng(rng)
    gamma = fgn_autocovariance(np.arange(n + 1), H)
    row = np.concatenate([gamma, gamma[-2:0:-1]])
    eig = np.fft.fft(row).real
    if eig.min() < -1e-9 * eig.max():  # cannot happen for fGn [3]; guards against misuse
        raise BadInput(f"circulant embedding is not non-negative definite for H={H!r}")
    scale = np.sqrt(np.clip(eig, 0.0, None) / row.size)
    count = 1 if size is None else int(size)
    pairs = (count + 1) // 2
    z = gen.standard_normal((pairs, row.size)) + 1j * gen.standard_normal((pairs, row.size))
    y = np.fft.fft(scale * z, axis=-1)[:, :n]
    out = np.concatenate([y.real, y.imag])[:count]
    return out[0] if size is None else out
