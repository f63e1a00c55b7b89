"""Compiled per-interval likelihood kernels of the race with history (fixed and
inverse-Gaussian thresholds).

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

Inverse-Gaussian thresholds (:func:`history_ig`): RR_k - s_k has the Case I law with IG
thresholds, so the kernel evaluates :mod:`.thresholds` per element, F = sum_i P_i (G_i - I_i)
and 1 - F = sum_i P_i (1 - G_i + I_i) at both edges combined as ``log_difference`` does (or
log sum_i lam_i I_i for the density): I_i by the tilting closed form where z_i < 1, else by the
same two 64-node Gauss-Legendre panels as ``_ig_log_conv_quad``. Sums are formed in linear
space from one erfc per pair Phi(x), Phi(-x) (``log_ndtr`` is a scipy-equivalent log Phi for
the remaining logs). Exact shortcuts only: G = 1.0 where a_i > 9; 1 - G_i dropped where its
bound is 40 e-folds below I_i; a channel deep in its left tail (a_i < -8 at the upper edge)
left out while its bound 2 P_i G_i <= 4 P_i phi(a_i) / |a_i| is below 1e-17 of the result.
Equal to the direct route to 1e-12 relative except where the route's differences are
ill-conditioned (~1% of the test grid: bins in a left tail, most with probabilities < 1e-50,
or next to a kappa = 1e5 threshold law sharper than the bin), up to 2e-10 there; against
80-digit mpmath the kernel and the direct route are off by like amounts at such entries, and
the tests bound them by the direct route's rounding.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import thresholds as _thresholds

__all__ = ["history_eq16", "history_eq16_cdf", "history_ig", "log_ndtr"]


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


def as_f64(*arrays) -> tuple[np.ndarray, ...]:
    """The kernels' array arguments as C-contiguous float64 (numba compiles one signature)."""
    return tuple(np.ascontiguousarray(v, dtype=np.float64) for v in arrays)


@numba.njit(cache=True, nogil=True)
def _shift(a, X, b, m):  # s = sum_j a_bj x_mj, the threshold shift of interval m under row b
    s = 0.0
    for j in range(X.shape[1]):
        s += a[b, j] * X[m, j]
    return s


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
    B, M = a.shape[0], r.shape[0]
    out = np.empty((B, M))
    for b in range(B):
        Lam = lam[b, 0] + lam[b, 1] + lam[b, 2]
        t0, t1, t2 = T[b, 0], T[b, 1], T[b, 2]
        full_bin = _log1mexp(Lam * 2.0 * half) - math.log(Lam) if half > 0 else 0.0
        for m in range(M):
            s = _shift(a, X, b, m)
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
    return _kernel(
        *as_f64(r, X, a, lam, T),
        _log_c(lam, T),
        float(half),
        half == 0,
    )


@numba.njit(cache=True, nogil=True)
def _cdf_kernel(y, X, a, lam, T):
    B, M = a.shape[0], y.shape[0]
    out = np.empty((B, M))
    for b in range(B):
        Lam = lam[b, 0] + lam[b, 1] + lam[b, 2]
        for m in range(M):
            s = _shift(a, X, b, m)
            tot = 0.0
            for i in range(3):
                w = y[m] - s - T[b, i]
                if w > 0.0:
                    tot -= lam[b, i] * math.expm1(-Lam * w)
            out[b, m] = tot / Lam
    return out


def history_eq16_cdf(y, X, a, lam, T) -> np.ndarray:
    """F_k(y_k) of every interval under HistoryRates (fixed thresholds, constant rates):
    Eq. 16's CDF sum_i (lam_i / Lam) (1 - exp(-Lam (y_k - s_k - T_i)_+)) at the shifted
    argument, for every row; arguments as :func:`history_eq16`, ``y`` (M,) the points.
    Returns ndarray (B, M)."""
    return _cdf_kernel(
        *as_f64(y, X, a, lam, T),
    )


# ----------------------------------------------------------------- inverse-Gaussian thresholds
_SQRT1_2 = 0.7071067811865476
_HALF_LOG_2PI = 0.9189385332046728
_SPLIT = _thresholds.SPLIT
_MAXLOG = 709.782712893384  # log of the largest double
_A_RIGHT = 9.0  # above it Phi(-a) < 2e-19: G rounds to 1
_LOG_A_RIGHT = math.log(_A_RIGHT)
_A_LEFT = -8.0  # below it a channel's G <= 2 phi(a) / |a| < 1.4e-15 may be left out
_MILLS = 20.0  # from it Mills' ratio by its asymptotic series (terms below 1e-17 by the 10th)
_ASYMPTOTIC = -36.0  # below it log Phi by its asymptotic series (erfc would underflow near -38)


@numba.njit(cache=True, nogil=True)
def _log_ndtr_tail(x):
    """log Phi(x) for x <= _ASYMPTOTIC: -x^2/2 - log(-x) - log(2 pi)/2 + log(1 - 1/x^2 +
    3/x^4 - ...), the series cut where its terms fall below 1e-17."""
    w = 1.0 / (x * x)
    term = 1.0
    tot = 0.0
    k = 1
    while True:
        term *= -(2.0 * k - 1.0) * w
        tot += term
        if abs(term) < 1e-17:
            break
        k += 1
    return -0.5 * x * x - math.log(-x) - _HALF_LOG_2PI + math.log1p(tot)


@numba.njit(cache=True, nogil=True)
def _erfc(t):
    """erfc(t) for t >= 0, 0 where exp(-t^2) would underflow (as scipy's cephes erfc, so
    log_ndtr is -0.0 exactly where scipy's is, instead of a subnormal)."""
    return 0.0 if t * t > _MAXLOG else math.erfc(t)


@numba.njit(cache=True, nogil=True)
def log_ndtr(x):
    """log Phi(x), the log of the standard normal CDF, as scipy.special.log_ndtr: log1p of
    -erfc(x / sqrt 2) / 2 for x >= -1, the log of erfc(-x / sqrt 2) / 2 below, and the
    asymptotic series where that erfc would underflow."""
    if x >= -1.0:
        return math.log1p(-0.5 * _erfc(x * _SQRT1_2))
    if x > _ASYMPTOTIC:
        return math.log(0.5 * math.erfc(-x * _SQRT1_2))
    return _log_ndtr_tail(x)


@numba.njit(cache=True, nogil=True)
def _logaddexp(x, y):  # as numpy.logaddexp
    if x == y:
        return x + 0.6931471805599453
    d = x - y
    if d > 0.0:
        return x + math.log1p(math.exp(-d))
    if d <= 0.0:
        return y + math.log1p(math.exp(d))
    return x + y


@numba.njit(cache=True, nogil=True)
def _ig_logpdf_at(t, log_t, mu, kappa):
    """log IG(mu, kappa) density at t > 0, given log t (the quadratures' nodes have it)."""
    return (
        0.5 * math.log(kappa / (2.0 * math.pi))
        - 1.5 * log_t
        - kappa * (t - mu) ** 2 / (2.0 * mu * mu * t)
    )


@numba.njit(cache=True, nogil=True)
def _ig_logcdf(t, mu, kappa):
    """log G(t) of IG(mu, kappa) at t > 0, as thresholds.ig_logcdf."""
    s = math.sqrt(kappa / t)
    return _logaddexp(
        log_ndtr(s * (t / mu - 1.0)), 2.0 * kappa / mu + log_ndtr(-s * (t / mu + 1.0))
    )


@numba.njit(cache=True, nogil=True)
def _gl_logsum_a(r, Lam, mu, kappa, lo, hi, x_n, logw_n):
    """Panel a of thresholds._ig_log_conv_quad: u = log t on [lo, hi]."""
    half = 0.5 * (hi - lo)
    if not half > 0.0:
        return -math.inf
    mid = lo + half
    n = x_n.shape[0]
    terms = np.empty(n)
    m = -math.inf
    for k in range(n):
        u = mid + half * x_n[k]
        t = math.exp(u)
        terms[k] = u + _ig_logpdf_at(t, u, mu, kappa) - Lam * (r - t) + logw_n[k]
        m = max(m, terms[k])
    if not math.isfinite(m):
        return -math.inf
    tot = 0.0
    for k in range(n):
        tot += math.exp(terms[k] - m)
    return math.log(tot) + m + math.log(half)


@numba.njit(cache=True, nogil=True)
def _gl_logsum_b(r, Lam, mu, kappa, hi, x_n, logw_n):
    """Panel b of thresholds._split_conv: s = r - t on [0, hi]."""
    half = 0.5 * hi
    if not half > 0.0:
        return -math.inf
    n = x_n.shape[0]
    terms = np.empty(n)
    m = -math.inf
    for k in range(n):
        x = half + half * x_n[k]
        t = r - x  # > 0: x < 2 half = r - t_s
        terms[k] = _ig_logpdf_at(t, math.log(t), mu, kappa) - Lam * x + logw_n[k]
        m = max(m, terms[k])
    if not math.isfinite(m):
        return -math.inf
    tot = 0.0
    for k in range(n):
        tot += math.exp(terms[k] - m)
    return math.log(tot) + m + math.log(half)


@numba.njit(cache=True, nogil=True)
def _ig_log_conv_quad(r, Lam, mu, kappa, x_n, logw_n):
    """log I(r) for r > 0 by the two panels of thresholds._ig_log_conv_quad."""
    t_s = max(max(0.0, r - _SPLIT / Lam), min(r, 1.0 / Lam))
    lo = math.log(kappa) - 7.0
    hi = max(math.log(t_s), lo) if t_s > 0.0 else lo
    pa = _gl_logsum_a(r, Lam, mu, kappa, lo, hi, x_n, logw_n)
    return _logaddexp(pa, _gl_logsum_b(r, Lam, mu, kappa, r - t_s, x_n, logw_n))


@numba.njit(cache=True, nogil=True)
def _ig_consts(lam, T, kappa, log_lam, p, closed, log_m, mu_t):
    """Lam and, per channel, log lam_i, P_i, whether z_i < 1 (closed form), log M_i and the
    tilted mean mu_i' (filled in place), as thresholds._ig_log_conv and _channels form them."""
    Lam = lam[0] + lam[1] + lam[2]
    log_big = math.log(Lam)
    for i in range(3):
        log_lam[i] = math.log(lam[i]) if lam[i] > 0.0 else -math.inf
        p[i] = math.exp(log_lam[i] - log_big)
        mu = T[i]
        z = 2.0 * mu * mu * Lam / kappa[i]
        closed[i] = z < 1.0
        root = math.sqrt(1.0 - z) if z < 1.0 else 1.0
        log_m[i] = 2.0 * mu * Lam / (1.0 + root)
        mu_t[i] = mu / root
    return Lam


@numba.njit(cache=True, nogil=True)
def _ig_log_conv(r, Lam, i, T, kappa, closed, log_m, mu_t, x_n, logw_n):
    """log I_i(r) for r > 0: the tilting closed form, else quadrature."""
    if closed[i]:
        return -Lam * r + log_m[i] + _ig_logcdf(r, mu_t[i], kappa[i])
    return _ig_log_conv_quad(r, Lam, T[i], kappa[i], x_n, logw_n)


@numba.njit(cache=True, nogil=True)
def _mills(b):
    """Mills' ratio Phi(-b) / phi(b) for b >= _MILLS: (1 - 1/b^2 + 3/b^4 - ...) / b, cut where
    its terms fall below 1e-17. exp(2 kappa / mu) Phi(-b) = phi(a) Mills(b) (b^2 - a^2 =
    4 kappa / mu), which spares the erfc and the log of exp(2 kappa / mu + log Phi(-b)) and
    the cancellation of its exponent's two large terms."""
    w = 1.0 / (b * b)
    term = 1.0
    tot = 1.0
    k = 1
    while abs(term) >= 1e-17:
        term *= -(2.0 * k - 1.0) * w
        tot += term
        k += 1
    return tot / b


@numba.njit(cache=True, nogil=True)
def _phi_pair(x):
    """(Phi(x), Phi(-x)) from one erfc; Phi(x) by its asymptotic log where erfc underflows
    (subnormal values, as numpy's exp of scipy's log_ndtr gives)."""
    e = _erfc(abs(x) * _SQRT1_2)  # 2 Phi(-|x|)
    if x >= 0.0:
        return 1.0 - 0.5 * e, 0.5 * e
    return (0.5 * e if e > 0.0 else math.exp(_log_ndtr_tail(x))), 1.0 - 0.5 * e


@numba.njit(cache=True, nogil=True)
def _ig_channel(r, Lam, mu, kappa, closed, log_m, mu_t, x_n, logw_n):
    """G(r) - I(r) and 1 - G(r) + I(r) of one channel at r > 0 (the summands of
    thresholds._cdf_sf), in linear space: G = Phi(a) + E, 1 - G = max(Phi(-a) - E, 0) with
    E = exp(2 kappa / mu + log Phi(-b)), and I = exp(-Lam r) M G'(r) (tilted) or quadrature.
    Where a > _A_RIGHT, G is 1.0 in double (Phi(-a) < 2e-19) and 1 - G is dropped when its
    bound phi(a) / a < phi(a) / _A_RIGHT lies 40 e-folds below I; likewise G' = 1 where
    a' > _A_RIGHT."""
    sq = math.sqrt(kappa / r)
    if closed:
        e0 = -Lam * r + log_m
        a_t = sq * (r / mu_t - 1.0)
        if a_t > _A_RIGHT:
            li = e0
            big_i = math.exp(e0)
        else:
            b_t = sq * (r / mu_t + 1.0)
            if b_t >= _MILLS:
                tail = math.exp(e0 - 0.5 * a_t * a_t - _HALF_LOG_2PI) * _mills(b_t)
            else:
                tail = math.exp(e0 + 2.0 * kappa / mu_t + log_ndtr(-b_t))
            if a_t > -30.0:
                big_i = math.exp(e0) * _phi_pair(a_t)[0] + tail
            else:
                big_i = math.exp(e0 + log_ndtr(a_t)) + tail
            li = math.nan  # log(big_i), formed below only if needed
    else:
        li = _ig_log_conv_quad(r, Lam, mu, kappa, x_n, logw_n)
        big_i = math.exp(li)
    a = sq * (r / mu - 1.0)
    if a > _A_RIGHT:
        if math.isnan(li):
            li = math.log(big_i) if big_i > 0.0 else -math.inf
        if -0.5 * a * a - _LOG_A_RIGHT - _HALF_LOG_2PI < li - 40.0:
            return 1.0 - big_i, big_i
    pa, pma = _phi_pair(a)
    b = sq * (r / mu + 1.0)
    if b >= _MILLS:
        e = math.exp(-0.5 * a * a - _HALF_LOG_2PI) * _mills(b)
    else:
        e = math.exp(2.0 * kappa / mu + log_ndtr(-b))
    return pa + e - big_i, max(pma - e, 0.0) + big_i


@numba.njit(cache=True, nogil=True)
def _ig_sums(r, Lam, T, kappa, p, closed, log_m, mu_t, skip, want, x_n, logw_n):
    """The sums over the channels with skip[i] == want of P_i (G_i - I_i) and
    P_i (1 - G_i + I_i) at r, whose totals are F(r) (before clipping to [0, 1]) and
    1 - F(r) (thresholds._cdf_sf)."""
    f = 0.0
    s = 0.0
    for i in range(3):
        if p[i] == 0.0 or skip[i] != want:
            continue
        if not r > 0.0:
            s += p[i]
            continue
        c, d = _ig_channel(r, Lam, T[i], kappa[i], closed[i], log_m[i], mu_t[i], x_n, logw_n)
        f += p[i] * c
        s += p[i] * d
    return f, s


@numba.njit(cache=True, nogil=True)
def _left_bounds(y, T, kappa, w, skip):
    """Mark the channels whose threshold law is in its far left tail at y > 0 (a < _A_LEFT)
    and return sum_i w_i * 2 phi(a_i) / |a_i| over them, a bound on their G_i(y) >= I_i(y)
    (Phi(a) <= phi(a) / |a| and exp(2 kappa / mu) Phi(-b) <= phi(a) / b <= phi(a) / |a|)."""
    bound = 0.0
    for i in range(3):
        skip[i] = False
        if w[i] == 0.0 or not y > 0.0:
            continue
        a = math.sqrt(kappa[i] / y) * (y / T[i] - 1.0)
        if a < _A_LEFT:
            skip[i] = True
            bound += w[i] * 2.0 * math.exp(-0.5 * a * a - _HALF_LOG_2PI) / -a
    return bound


@numba.njit(cache=True, nogil=True)
def _ig_log_bin(lo, hi, Lam, T, kappa, p, closed, log_m, mu_t, skip, x_n, logw_n):
    """log(F(hi) - F(lo)) as thresholds.log_difference forms it. Channels far in their left
    tail at hi are left out while the bound on what they add, 2 P_i G_i(hi) (to either
    difference), stays below 1e-17 of the result (and cannot flip the F(hi) > 1/2 choice)."""
    bound = 2.0 * _left_bounds(hi, T, kappa, p, skip)
    args = (Lam, T, kappa, p, closed, log_m, mu_t, skip)
    f_hi, s_hi = _ig_sums(hi, *args, False, x_n, logw_n)
    f_lo, s_lo = _ig_sums(lo, *args, False, x_n, logw_n)
    if skip[0] or skip[1] or skip[2]:
        rest = 0.0  # the left-out channels' P_i, their 1 - F share as G = I = 0
        for i in range(3):
            rest += p[i] if skip[i] else 0.0
        upper = f_hi > 0.5
        diff = s_lo - s_hi if upper else f_hi - f_lo
        if diff > 0.0 and bound <= 1e-17 * diff and abs(f_hi - 0.5) > bound:
            s_hi += rest
            s_lo += rest
        else:  # not negligible after all: add them exactly
            f_b, s_b = _ig_sums(hi, *args, True, x_n, logw_n)
            f_hi, s_hi = f_hi + f_b, s_hi + s_b
            f_b, s_b = _ig_sums(lo, *args, True, x_n, logw_n)
            f_lo, s_lo = f_lo + f_b, s_lo + s_b
    f_hi, f_lo = min(max(f_hi, 0.0), 1.0), min(max(f_lo, 0.0), 1.0)
    diff = s_lo - s_hi if f_hi > 0.5 else f_hi - f_lo
    return math.log(diff) if diff > 0.0 else -math.inf


@numba.njit(cache=True, nogil=True)
def _ig_logpdf_rr(y, Lam, T, kappa, lam, log_lam, closed, log_m, mu_t, skip, x_n, logw_n):
    """log p(y) = log sum_i lam_i I_i(y) (thresholds.logpdf); channels far in their left tail
    left out while lam_i times the bound on their I_i stays below 1e-17 of the sum."""
    if not y > 0.0:
        return -math.inf
    bound = _left_bounds(y, T, kappa, lam, skip)
    terms = np.empty(3)
    for _ in range(2):
        m = -math.inf
        for i in range(3):
            terms[i] = -math.inf
            if log_lam[i] > -math.inf and not skip[i]:
                terms[i] = log_lam[i] + _ig_log_conv(
                    y, Lam, i, T, kappa, closed, log_m, mu_t, x_n, logw_n
                )
            m = max(m, terms[i])
        pruned = skip[0] or skip[1] or skip[2]
        if not math.isfinite(m):
            if not pruned:
                return -math.inf
        else:
            tot = 0.0
            for i in range(3):
                tot += math.exp(terms[i] - m)
            if not pruned or bound <= 1e-17 * tot * math.exp(m):
                return math.log(tot) + m
        skip[:] = False
    return -math.inf


@numba.njit(cache=True, nogil=True)
def _ig_kernel(r, X, a, lam, T, kappa, half, x_n, logw_n):
    B, M = a.shape[0], r.shape[0]
    per_element = lam.shape[1] > 1
    out = np.empty((B, M))
    log_lam, pr, log_m, mu_t = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    closed = np.empty(3, dtype=np.bool_)
    skip = np.empty(3, dtype=np.bool_)
    for b in range(B):
        Tb, kb, lam_b = T[b], kappa[b], lam[b, 0]
        Lam = _ig_consts(lam_b, Tb, kb, log_lam, pr, closed, log_m, mu_t)
        for m in range(M):
            if per_element:
                lam_b = lam[b, m]
                Lam = _ig_consts(lam_b, Tb, kb, log_lam, pr, closed, log_m, mu_t)
            if not math.isfinite(Lam):
                out[b, m] = -math.inf
                continue
            s = _shift(a, X, b, m)
            if half == 0.0:
                out[b, m] = _ig_logpdf_rr(
                    r[m] - s, Lam, Tb, kb, lam_b, log_lam, closed, log_m, mu_t, skip, x_n, logw_n
                )
                continue
            lo = max(r[m] - half, 0.0) - s
            hi = r[m] + half - s
            out[b, m] = _ig_log_bin(lo, hi, Lam, Tb, kb, pr, closed, log_m, mu_t, skip, x_n, logw_n)
    return out


def history_ig(r, X, a, lam, T, kappa, half: float) -> np.ndarray:
    """log p or log bin probability of every interval under HistoryRates with
    inverse-Gaussian thresholds, for every row.

    Parameters
    ----------
    r : ndarray (M,)
        The modelled intervals (s).
    X : ndarray (M, p)
        Their centred histories x_kj = RR_{k-j} - c.
    a : ndarray (B, p)
        Shift filters of the rows.
    lam : ndarray (B, 3) or (B, M, 3)
        Rates (>= 0, positive sum) of the rows, or of every interval of every row (rate
        feedback; a non-finite sum gives -inf).
    T, kappa : ndarray (B, 3)
        Means and shapes of the IG threshold times of the rows.
    half : float
        Half the bin width (censored); 0 for the density.

    Returns
    -------
    ndarray (B, M); -inf where the probability is 0.
    """
    lam = np.asarray(lam, dtype=np.float64)
    if lam.ndim == 2:
        lam = lam[:, None, :]
    return _ig_kernel(
        *as_f64(r, X, a, lam, T, kappa),
        float(half),
        _thresholds._X,
        _thresholds._LOG_W,
    )
