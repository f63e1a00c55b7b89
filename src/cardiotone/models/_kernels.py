"""Compiled per-interval likelihood kernel of the race with history (fixed thresholds).

With history every interval has its own law, so the sums over distinct values of Case I do
not apply: the cost is (theta rows) x (intervals). For HistoryRates with fixed thresholds and
rates constant per row, interval k is Eq. 16 evaluated at y = RR_k - s_k with the shift
s_k = sum_j a_j x_kj. Write c_j = sum_{i <= j} lam_i exp(Lam T_i). For y in region j
(T_j <= y < T_{j+1}, j = 1..3):

    p(y) = c_j exp(-Lam y),   F(y) = sum_{i <= j} P_i - c_j exp(-Lam y) / Lam,

so a bin [lo, hi] inside one region has log probability
log c_j - Lam lo + log(1 - exp(-Lam (hi - lo))) - log Lam: per element a dot product of length
p, a region lookup and a few flops, no exponential. Bins straddling a threshold use the
three-channel formula of :func:`._eq16.log_bin_prob`. The kernel forms the shift and the edges
itself, so no (rows x intervals) temporaries are allocated. Its numpy twin is the direct route
of :meth:`HistoryRates.log_likelihood` (``method="direct"``, the ``_eq16`` kernels on the
shifted edges); the tests hold the two equal to 1e-12.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["history_eq16"]


def _log_c(lam: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(B, 4): -inf, then log c_1, log c_2, log c_3 (-inf where a region's rates are all 0)."""
    Lam = lam.sum(-1, keepdims=True)
    with np.errstate(divide="ignore"):
        lc = np.logaddexp.accumulate(np.log(lam) + Lam * T, axis=-1)
    return np.concatenate([np.full((lam.shape[0], 1), -np.inf), lc], axis=1)


@numba.njit(cache=True, nogil=True)
def _log1mexp(x):  # log(1 - exp(-x)) for x > 0, accurate at both ends
    return math.log(-math.expm1(-x)) if x < 0.6931471805599453 else math.log1p(-math.exp(-x))


@numba.njit(cache=True, nogil=True)
def _count(y, t0, t1, t2):  # the region: number of thresholds <= y
    return (1 if y >= t0 else 0) + (1 if y >= t1 else 0) + (1 if y >= t2 else 0)


@numba.njit(cache=True, nogil=True)
def _straddle(lo, hi, lam, T, Lam):
    """log(F(hi) - F(lo)) by the three-channel formula of _eq16.log_bin_prob."""
    terms = np.empty(3)
    m = -math.inf
    for i in range(3):
        a = max(lo - T[i], 0.0)
        b = max(hi - T[i], 0.0)
        terms[i] = -math.inf
        if b > a and lam[i] > 0.0:
            terms[i] = math.log(lam[i] / Lam) - Lam * a + _log1mexp(Lam * (b - a))
        m = max(m, terms[i])
    if m == -math.inf:
        return m
    s = 0.0
    for i in range(3):
        s += math.exp(terms[i] - m)
    return m + math.log(s)


@numba.njit(cache=True, nogil=True)
def _kernel(r, X, a, lam, T, lc, half, density):
    B, M, p = a.shape[0], r.shape[0], X.shape[1]
    out = np.empty((B, M))
    for b in range(B):
        Lam = lam[b, 0] + lam[b, 1] + lam[b, 2]
        t0, t1, t2 = T[b, 0], T[b, 1], T[b, 2]
        full_bin = _log1mexp(Lam * 2.0 * half) - math.log(Lam) if half > 0 else 0.0
        for m in range(M):
            s = 0.0
            for j in range(p):
                s += a[b, j] * X[m, j]
            if density:
                y = r[m] - s
                out[b, m] = lc[b, _count(y, t0, t1, t2)] - Lam * y
                continue
            lo_r = max(r[m] - half, 0.0)
            y = lo_r - s
            z = r[m] + half - s
            j = _count(y, t0, t1, t2)
            if _count(z, t0, t1, t2) != j:
                out[b, m] = _straddle(y, z, lam[b], T[b], Lam)
            elif j == 0:
                out[b, m] = -math.inf
            else:
                width = full_bin if lo_r > 0.0 else _log1mexp(Lam * (z - y)) - math.log(Lam)
                out[b, m] = lc[b, j] - Lam * y + width
    return out


def history_eq16(r, X, a, lam, T, half: float) -> np.ndarray:
    """log p or log bin probability of every interval under HistoryRates (fixed thresholds,
    constant rates), for every row.

    Parameters
    ----------
    r : ndarray (M,)
        The modelled intervals (s).
    X : ndarray (M, p)
        Their centred histories x_kj = RR_{k-j} - c.
    a : ndarray (B, p)
        Shift filters of the rows.
    lam, T : ndarray (B, 3)
        Rates (>= 0, positive sum) and ordered thresholds of the rows.
    half : float
        Half the bin width (censored); 0 for the density.

    Returns
    -------
    ndarray (B, M); -inf where the probability is 0.
    """
    f64 = np.float64
    return _kernel(
        np.ascontiguousarray(r, dtype=f64),
        np.ascontiguousarray(X, dtype=f64),
        np.ascontiguousarray(a, dtype=f64),
        np.ascontiguousarray(lam, dtype=f64),
        np.ascontiguousarray(T, dtype=f64),
        _log_c(lam, T),
        float(half),
        half == 0,
    )
