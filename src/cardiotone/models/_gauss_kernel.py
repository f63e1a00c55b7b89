"""Compiled per-interval likelihood kernel of the race with history and Gaussian (jittered)
thresholds (``HistoryRates(thresholds="gaussian")``).

Every channel's threshold time is N(T_i + s_k, sigma^2), so with y = RR_k - s_k,
z_i = (y - T_i) / sigma and c = Lam sigma the channel terms are closed forms, G_i = Phi(z_i)
and I_i = exp(-Lam (y - T_i) + c^2 / 2 + log Phi(z_i - c)), summed as
:func:`.thresholds._cdf_sf` sums them (F and 1 - F at both edges, the difference taken on the
side where it does not cancel). The shift and the normal-CDF helpers are those of
:mod:`._kernels`. With rate feedback (``bs``, ``bv``) every interval has rates of its own,
lam_sym exp(b_sym . x), lam_int, lam_vag exp(b_vag . x); a rate that overflows makes the
interval impossible (-inf), as on the numpy route. Equal to the numpy route (the
``thresholds`` closed forms on the shifted edges) to 1e-12.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._kernels import _phi_pair, _shift, as_f64, log_ndtr

__all__ = ["history_gauss", "history_gauss_parts"]


@numba.njit(cache=True, nogil=True)
def _gauss_sums(y, p, T, sigma, Lam):
    """F(y) (before clipping) and 1 - F(y) of the race with Gaussian thresholds, as
    :func:`.thresholds._cdf_sf` forms them for kind "gaussian" (in linear space: both terms
    of 1 - F are positive; Phi(z) and Phi(-z) from one erfc; I_i as exp(e0) Phi(z - c)
    unless Phi(z - c) is far in its left tail, where the log form avoids overflow)."""
    c = Lam * sigma
    f = 0.0
    s = 0.0
    for i in range(3):
        if p[i] == 0.0:
            continue
        z = (y - T[i]) / sigma
        e0 = -Lam * (y - T[i]) + 0.5 * c * c
        if z - c >= -5.0:  # e0 <= 5 c - c^2 / 2 <= 12.5: no overflow in linear space
            big_i = math.exp(e0) * _phi_pair(z - c)[0]
        else:
            big_i = math.exp(e0 + log_ndtr(z - c))
        g, g_sf = _phi_pair(z)
        f += p[i] * (g - big_i)
        s += p[i] * (g_sf + big_i)
    return f, s


@numba.njit(cache=True, nogil=True)
def _gauss_logpdf(y, log_lam, T, sigma, Lam):
    """log p(y) = log sum_i lam_i I_i(y) (thresholds.logpdf, kind "gaussian")."""
    c = Lam * sigma
    terms = np.empty(3)
    m = -math.inf
    for i in range(3):
        terms[i] = -math.inf
        if log_lam[i] > -math.inf:
            z = (y - T[i]) / sigma
            terms[i] = log_lam[i] - Lam * (y - T[i]) + 0.5 * c * c + log_ndtr(z - c)
        m = max(m, terms[i])
    if not math.isfinite(m):
        return -math.inf
    tot = 0.0
    for i in range(3):
        tot += math.exp(terms[i] - m)
    return math.log(tot) + m


@numba.njit(cache=True, nogil=True)
def _fill_rates(l0, l1, l2, p, log_lam):
    """Total rate of the channel rates (l0, l1, l2), their shares into ``p`` and their logs
    into ``log_lam``; the total is inf or NaN where a rate overflowed."""
    Lam = l0 + l1 + l2
    if not math.isfinite(Lam):
        return Lam
    rates = (l0, l1, l2)
    for i in range(3):
        log_lam[i] = math.log(rates[i]) if rates[i] > 0.0 else -math.inf
        p[i] = math.exp(log_lam[i] - math.log(Lam))
    return Lam


@numba.njit(cache=True, nogil=True)
def _interval_rates(lam, bs, bv, X, b, m, p, log_lam):
    """The rates of interval m under row b: with rate feedback (bs, bv of width p > 0)
    lam_sym exp(b_sym . x_m) and lam_vag exp(b_vag . x_m); returns their total."""
    gs = math.exp(_shift(bs, X, b, m))
    gv = math.exp(_shift(bv, X, b, m))
    return _fill_rates(lam[b, 0] * gs, lam[b, 1], lam[b, 2] * gv, p, log_lam)


@numba.njit(cache=True, nogil=True)
def _gauss_bin(lo, hi, p, T, sigma, Lam):
    """F(lo) and F(hi) - F(lo) (clipped to [0, 1]; the difference from the survival
    functions where F(hi) > 1/2, where 1 - F does not cancel)."""
    f_hi, s_hi = _gauss_sums(hi, p, T, sigma, Lam)
    f_lo, s_lo = _gauss_sums(lo, p, T, sigma, Lam)
    f_hi, f_lo = min(max(f_hi, 0.0), 1.0), min(max(f_lo, 0.0), 1.0)
    return f_lo, (s_lo - s_hi if f_hi > 0.5 else f_hi - f_lo)


@numba.njit(cache=True, nogil=True)
def _gauss_kernel(r, X, a, bs, bv, lam, T, sigma, half):
    B, M = a.shape[0], r.shape[0]
    out = np.empty((B, M))
    p, log_lam = np.empty(3), np.empty(3)
    feedback = bs.shape[1] > 0
    for b in range(B):
        Lam = _fill_rates(lam[b, 0], lam[b, 1], lam[b, 2], p, log_lam)
        Tb, sb = T[b], sigma[b]
        for m in range(M):
            if feedback:
                Lam = _interval_rates(lam, bs, bv, X, b, m, p, log_lam)
                if not math.isfinite(Lam):
                    out[b, m] = -math.inf
                    continue
            s = _shift(a, X, b, m)
            if half == 0.0:
                out[b, m] = _gauss_logpdf(r[m] - s, log_lam, Tb, sb, Lam)
                continue
            diff = _gauss_bin(max(r[m] - half, 0.0) - s, r[m] + half - s, p, Tb, sb, Lam)[1]
            out[b, m] = math.log(diff) if diff > 0.0 else -math.inf
    return out


@numba.njit(cache=True, nogil=True)
def _gauss_parts_kernel(r, X, a, bs, bv, lam, T, sigma, half):
    B, M = a.shape[0], r.shape[0]
    lower, mass = np.empty((B, M)), np.zeros((B, M))
    p, log_lam = np.empty(3), np.empty(3)
    feedback = bs.shape[1] > 0
    for b in range(B):
        Lam = _fill_rates(lam[b, 0], lam[b, 1], lam[b, 2], p, log_lam)
        Tb, sb = T[b], sigma[b]
        for m in range(M):
            if feedback:
                Lam = _interval_rates(lam, bs, bv, X, b, m, p, log_lam)
                if not math.isfinite(Lam):
                    lower[b, m] = math.nan
                    continue
            s = _shift(a, X, b, m)
            lo = max(r[m] - half, 0.0) - s
            if half == 0.0:
                lower[b, m] = min(max(_gauss_sums(lo, p, Tb, sb, Lam)[0], 0.0), 1.0)
                continue
            f_lo, diff = _gauss_bin(lo, r[m] + half - s, p, Tb, sb, Lam)
            lower[b, m], mass[b, m] = f_lo, max(diff, 0.0)
    return lower, mass


def _gains(a, bs, bv):
    """The rate-feedback gains, or empty (B, 0) arrays without rate feedback."""
    if bs is None:
        bs = bv = np.empty((np.shape(a)[0], 0))
    return bs, bv


def history_gauss(r, X, a, lam, T, sigma, half: float, bs=None, bv=None) -> np.ndarray:
    """log p or log bin probability of every interval under HistoryRates with Gaussian
    (jittered) thresholds, for every row.

    Parameters
    ----------
    r : ndarray (M,)
        The modelled intervals (s).
    X : ndarray (M, p)
        Their centred histories x_kj = RR_{k-j} - c.
    a : ndarray (B, p)
        Shift filters of the rows.
    lam, T : ndarray (B, 3)
        Rates (>= 0, positive sum) and threshold means of the rows.
    sigma : ndarray (B,)
        The threshold jitter (sd, s) of the rows, common to the three channels.
    half : float
        Half the bin width (censored); 0 for the density.
    bs, bv : ndarray (B, p), optional
        Rate-feedback gains of the sympathetic and vagal rates (1/s per s of x), for
        ``HistoryRates(rate_feedback=True)``; None without rate feedback.

    Returns
    -------
    ndarray (B, M); -inf where the probability is 0 (or a rate overflows).
    """
    bs, bv = _gains(a, bs, bv)
    return _gauss_kernel(*as_f64(r, X, a, bs, bv, lam, T, sigma), float(half))


def history_gauss_parts(
    r, X, a, lam, T, sigma, half: float, bs=None, bv=None
) -> tuple[np.ndarray, np.ndarray]:
    """The PIT parts of every interval under HistoryRates with Gaussian thresholds, for
    every row: F_k at the bin's lower edge max(r - half, 0) and the bin's mass (0 for the
    density, ``half`` = 0, where the lower edge is r itself). Arguments as
    :func:`history_gauss`.

    Returns
    -------
    lower, mass : ndarray (B, M); lower NaN where a rate overflows.
    """
    bs, bv = _gains(a, bs, bv)
    return _gauss_parts_kernel(*as_f64(r, X, a, bs, bv, lam, T, sigma), float(half))
