"""Elementwise kernels of the constant-rate RR law, Eq. 16 of the paper.

For rates ``lam`` (..., 3) and thresholds ``T`` (..., 3), with Lam = sum(lam),

    p(r) = sum_i lam_i exp(-Lam (r - T_i)) H(r - T_i)                                  [16]
    F(r) = sum_i (lam_i / Lam) (1 - exp(-Lam (r - T_i))) H(r - T_i)

These kernels are the single place the formulas live: Case I evaluates them once per theta
row, Case III (``beats`` delays) once per interval with that interval's rates. Every function
broadcasts ``r`` (shape ``S``) against the batch shape ``lam.shape[:-1]`` and works in log
space where it matters, so rates of exactly zero (denervation) are allowed. ``Lam`` must be
> 0 (the caller's support check).
"""

from __future__ import annotations

import numpy as np

__all__ = ["cdf", "log_bin_prob", "logpdf", "origin_weights"]


def _prep(lam, T, *values):
    """Broadcast ``values`` against the batch shape of lam/T; return (*values, lam, T, Lam)."""
    lam = np.asarray(lam, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    values = [np.asarray(v, dtype=np.float64) for v in values]
    shape = np.broadcast_shapes(lam.shape[:-1], T.shape[:-1], *(v.shape for v in values))
    lam = np.broadcast_to(lam, (*shape, 3))
    T = np.broadcast_to(T, (*shape, 3))
    return (*(np.broadcast_to(v, shape) for v in values), lam, T, lam.sum(axis=-1))


def _logsumexp3(terms):
    """log(sum(exp(terms), axis=-1)) tolerant of rows that are all -inf."""
    m = np.max(terms, axis=-1)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        s = np.log(np.sum(np.exp(terms - m_safe[..., None]), axis=-1))
    return np.where(np.isfinite(m), s + m_safe, -np.inf)


def _log_terms_pdf(r, lam, T, Lam):
    x = r[..., None] - T
    with np.errstate(divide="ignore"):
        lt = np.log(lam) - Lam[..., None] * x
    return np.where(x >= 0, lt, -np.inf)


def logpdf(r, lam, T):
    """log p(r) of Eq. 16 (-inf below T_1)."""
    r, lam, T, Lam = _prep(lam, T, r)
    return _logsumexp3(_log_terms_pdf(r, lam, T, Lam))


def cdf(r, lam, T):
    """F(r) of Eq. 16."""
    r, lam, T, Lam = _prep(lam, T, r)
    x = np.maximum(r[..., None] - T, 0.0)
    return np.sum(lam / Lam[..., None] * -np.expm1(-Lam[..., None] * x), axis=-1)


def log_bin_prob(lo, hi, lam, T):
    """log(F(hi) - F(lo)) for lo < hi, computed without cancellation.

    F(hi) - F(lo) = sum_i (lam_i / Lam) exp(-Lam a_i) (1 - exp(-Lam (b_i - a_i))) with
    a_i = max(lo - T_i, 0), b_i = max(hi - T_i, 0); terms with b_i = 0 vanish.
    """
    lo, hi, lam, T, Lam = _prep(lam, T, lo, hi)
    a = np.maximum(lo[..., None] - T, 0.0)
    b = np.maximum(hi[..., None] - T, 0.0)
    L = Lam[..., None]
    with np.errstate(divide="ignore"):
        lt = np.log(lam / L) - L * a + np.log(-np.expm1(-L * (b - a)))
    return _logsumexp3(np.where(b > a, lt, -np.inf))


def origin_weights(r, lam, T):
    """Probability that the beat ending an interval of length r came from channel i:
    w_i = lam_i exp(-Lam (r - T_i)) H(r - T_i) / p(r), shape (..., 3); NaN where p(r) = 0."""
    r, lam, T, Lam = _prep(lam, T, r)
    lt = _log_terms_pdf(r, lam, T, Lam)
    tot = _logsumexp3(lt)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(tot)[..., None], np.exp(lt - tot[..., None]), np.nan)
