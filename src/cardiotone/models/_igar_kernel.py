"""Compiled per-interval kernel of InverseGaussianAR (Barbieri et al. 2005).

For theta row b and interval m: mu = theta0 + sum_j theta_j RR_{m-j}; the interval has the
inverse-Gaussian law IG(mu, kappa), with

    G(t) = Phi(a) + E,   1 - G(t) = Phi(-a) - E,   E = exp(2 kappa / mu) Phi(-b),
    a = sqrt(kappa / t) (t / mu - 1),   b = sqrt(kappa / t) (t / mu + 1),

E taken as phi(a) Mills(b) for large b (b^2 - a^2 = 4 kappa / mu, so no overflow) and from
log Phi(-b) otherwise (the helpers of :mod:`._kernels`). A bin's probability is G(hi) - G(lo)
where G(hi) <= 1/2 and (1 - G(lo)) - (1 - G(hi)) above, as ``thresholds.log_difference``
does. Its numpy twin is ``InverseGaussianAR._terms`` (``method="direct"``); the tests hold
them equal.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._kernels import _HALF_LOG_2PI, _MILLS, _mills, _phi_pair, as_f64, log_ndtr

__all__ = ["igar_terms"]


@numba.njit(cache=True, nogil=True)
def _cdf_sf(t, mu, kappa):
    """(G(t), 1 - G(t)) of IG(mu, kappa) at t > 0."""
    sq = math.sqrt(kappa / t)
    a = sq * (t / mu - 1.0)
    b = sq * (t / mu + 1.0)
    pa, pma = _phi_pair(a)
    if b >= _MILLS:
        e = math.exp(-0.5 * a * a - _HALF_LOG_2PI) * _mills(b)
    else:
        e = math.exp(2.0 * kappa / mu + log_ndtr(-b))
    return pa + e, max(pma - e, 0.0)


@numba.njit(cache=True, nogil=True)
def _kernel(r, X, theta0, theta, kappa, half):
    B, M, p = theta.shape[0], r.shape[0], X.shape[1]
    out = np.empty((B, M))
    for b in range(B):
        k = kappa[b]
        for m in range(M):
            mu = theta0[b]
            for j in range(p):
                mu += theta[b, j] * X[m, j]
            if mu <= 0.0:
                out[b, m] = -math.inf
                continue
            if half == 0.0:
                t = r[m]
                out[b, m] = 0.5 * math.log(k / (2.0 * math.pi * t**3)) - k * (t - mu) ** 2 / (
                    2.0 * mu * mu * t
                )
                continue
            f_lo, s_lo = _cdf_sf(max(r[m] - half, 1e-12), mu, k)
            f_hi, s_hi = _cdf_sf(r[m] + half, mu, k)
            d = s_lo - s_hi if f_hi > 0.5 else f_hi - f_lo
            out[b, m] = math.log(d) if d > 0.0 else -math.inf
    return out


def igar_terms(r, X, theta0, theta, kappa, half: float) -> np.ndarray:
    """log p (``half`` = 0) or log bin probability of every interval for every row.

    Parameters
    ----------
    r : ndarray (M,)
        The modelled intervals (s).
    X : ndarray (M, p)
        Their past intervals RR_{m-j}.
    theta0, kappa : ndarray (B,)
    theta : ndarray (B, p)
    half : float
        Half the bin width (censored); 0 for the density.

    Returns
    -------
    ndarray (B, M); -inf where mu <= 0 or the probability is 0.
    """
    return _kernel(
        *as_f64(r, X, theta0, theta, kappa),
        float(half),
    )
