"""Piecewise-constant intensities within one RR interval: exact time-rescaling kernels.

Within an interval starting at a beat (time since that beat ``w >= 0``), the three rates are
constant on pieces ``[start_q, start_{q+1})``; the last real piece extends to infinity and
padding pieces start at +inf. With Lam_q = sum_i lam_iq and the integrated intensity
Lambda(w) = C_q + Lam_q (w - start_q) on piece q (C_q = Lambda(start_q)), the RR law of
MODELS.md Case II/III is

    p(r) = sum_i lam_i(r - T_i) exp(-Lambda(r - T_i)) H(r - T_i)
    F(r) = sum_i sum_q (lam_iq / Lam_q) exp(-C_q) (1 - exp(-Lam_q len_q(r - T_i)))

with len_q(w) = clip(w - start_q, 0, start_{q+1} - start_q): every integral is exact. Arrays:
``starts`` (..., P) and ``lam`` (..., P, 3), broadcasting over leading (theta, interval) axes;
``T`` (..., 3). With one piece these reduce to Eq. 16 (tested against ``_eq16``).

Random threshold times (MODELS.md, "Random threshold times"): the first spike, at w with hazard
Lam(w), comes from channel i with probability lam_i(w) / Lam(w) and RR = w + T, T ~ G_i. Then

    p(r) = sum_i sum_q lam_iq D_iq(r),   D_iq(x) = integral over w in piece q, w < x, of
           exp(-Lambda(w)) g_i(x - w) dw = exp(-C_q) (I_iq(x - a_q) - exp(-Lam_q (b_q - a_q))
           I_iq(x - b_q))

with [a_q, b_q) the part of piece q below x and I_iq(t) = integral_0^t g_i(s) exp(-Lam_q
(t - s)) ds the Case I convolution of ``thresholds.log_conv`` (exponential tilting for the
inverse Gaussian, quadrature where it does not apply). Integrating by parts within each piece,

    F(x) = sum_iq P_iq [exp(-Lambda(a_q)) G_i(x - a_q) - exp(-Lambda(b_q)) G_i(x - b_q) - D_iq(x)]
    1 - F(x) = exp(-Lambda(x)) + sum_iq P_iq [exp(-Lambda(a_q)) (1 - G_i(x - a_q))
               - exp(-Lambda(b_q)) (1 - G_i(x - b_q)) + D_iq(x)],   P_iq = lam_iq / Lam_q,

so every integral is again exact (:func:`random_kernels`; ``shape`` (..., 3) holds kappa or
alpha). The pieces must cover w in [0, x]: the rates up to the largest x evaluated matter.
"""

from __future__ import annotations

from functools import partial
from types import SimpleNamespace

import numpy as np

from . import thresholds as _thresholds

__all__ = [
    "cumulative",
    "log_bin_prob",
    "logpdf",
    "cdf",
    "merge_breakpoints",
    "invert",
    "random_kernels",
]


def _lengths(starts):
    ends = np.concatenate([starts[..., 1:], np.full(starts.shape[:-1] + (1,), np.inf)], axis=-1)
    with np.errstate(invalid="ignore"):
        return ends, np.where(np.isfinite(starts), ends - starts, 0.0)


def cumulative(starts, Lam):
    """C_q = Lambda(start_q): the integrated intensity at each piece start (inf for padding)."""
    _, length = _lengths(starts)
    with np.errstate(invalid="ignore"):
        seg = np.where(length > 0, Lam * length, 0.0)
    C = np.zeros(np.broadcast_shapes(seg.shape, Lam.shape))
    C[..., 1:] = np.cumsum(seg[..., :-1], axis=-1)
    return np.where(np.isfinite(starts), C, np.inf)


def _logsumexp(terms, axis):
    m = np.max(terms, axis=axis, keepdims=True)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        s = np.log(np.sum(np.exp(terms - m_safe), axis=axis, keepdims=True)) + m_safe
    return np.squeeze(np.where(np.isfinite(m), s, -np.inf), axis=axis)


def logpdf(r, starts, lam, T):
    """log p(r) for intervals of length ``r`` (shape = batch shape)."""
    Lam = lam.sum(axis=-1)
    C = cumulative(starts, Lam)
    w = r[..., None] - T  # (..., 3)
    q = np.sum(starts[..., None, :] <= w[..., :, None], axis=-1) - 1  # (..., 3)
    qc = np.maximum(q, 0)
    take = np.take_along_axis
    st = take(np.broadcast_to(starts, C.shape), qc, axis=-1)
    Lq = take(np.broadcast_to(Lam, C.shape), qc, axis=-1)
    Cq = take(C, qc, axis=-1)
    lam_i = take(np.broadcast_to(lam, (*C.shape, 3)), qc[..., None, :], axis=-2)[..., 0, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.log(lam_i) - (Cq + Lq * (w - st))
    return _logsumexp(np.where(w >= 0, terms, -np.inf), axis=-1)


def _piece_terms(x_lo, x_hi, starts, lam, T):
    """Per channel i and piece q: log[(lam_iq/Lam_q)(exp(-Lambda(a)) - exp(-Lambda(b)))] with
    a, b the parts of [x_lo - T_i, x_hi - T_i] inside piece q; -inf where empty."""
    Lam = lam.sum(axis=-1)
    C = cumulative(starts, Lam)
    ends, _ = _lengths(starts)
    st = starts[..., None, :]  # (..., 1, P) against channels (..., 3, 1)
    en = ends[..., None, :]
    a = np.minimum(np.maximum((x_lo[..., None] - T)[..., :, None], st), en)
    b = np.minimum(np.maximum((x_hi[..., None] - T)[..., :, None], st), en)
    L = Lam[..., None, :]
    lam_iq = np.swapaxes(lam, -1, -2)  # (..., 3, P)
    with np.errstate(divide="ignore", invalid="ignore"):
        lt = np.log(lam_iq / L) - (C[..., None, :] + L * (a - st)) + np.log(-np.expm1(-L * (b - a)))
    return np.where(b > a, lt, -np.inf)


def log_bin_prob(lo, hi, starts, lam, T):
    """log(F(hi) - F(lo)) without cancellation: each channel's share of the bin, summed over
    the (usually one or two) pieces that its spike-time range [lo - T_i, hi - T_i] meets."""
    Lam = lam.sum(axis=-1)
    C = cumulative(starts, Lam)
    ends, _ = _lengths(starts)
    batch = np.broadcast_shapes(C.shape[:-1], np.shape(lo), np.shape(hi), T.shape[:-1])
    shape = (*batch, C.shape[-1])
    C = np.broadcast_to(C, shape)
    st, en = np.broadcast_to(starts, shape), np.broadcast_to(ends, shape)
    lam_b = np.broadcast_to(lam, (*shape, 3))
    a = np.maximum(lo[..., None] - T, 0.0)  # (..., 3)
    b = np.maximum(hi[..., None] - T, 0.0)
    qa = np.sum(starts[..., None, :] <= a[..., :, None], axis=-1) - 1
    qb = np.sum(starts[..., None, :] < b[..., :, None], axis=-1) - 1
    qb = np.maximum(qb, qa)
    take = np.take_along_axis
    terms = []
    for k in range(int(np.max(qb - qa)) + 1):
        q = np.minimum(qa + k, shape[-1] - 1)
        s_q, e_q, c_q, L_q = (take(x, q, axis=-1) for x in (st, en, C, np.broadcast_to(Lam, shape)))
        lam_q = take(lam_b, q[..., None, :], axis=-2)[..., 0, :]
        x_lo = np.minimum(np.maximum(a, s_q), e_q)
        x_hi = np.minimum(np.maximum(b, s_q), e_q)
        with np.errstate(divide="ignore", invalid="ignore"):
            lt = (
                np.log(lam_q / L_q)
                - (c_q + L_q * (x_lo - s_q))
                + np.log(-np.expm1(-L_q * (x_hi - x_lo)))
            )
        terms.append(np.where((qa + k <= qb) & (x_hi > x_lo), lt, -np.inf))
    lt = np.concatenate(terms, axis=-1)
    return _logsumexp(lt, axis=-1)


def cdf(x, starts, lam, T):
    """F(x) for intervals (x broadcast against the batch shape)."""
    lt = _piece_terms(np.zeros(np.shape(x)), x, starts, lam, T)
    return np.exp(lt).sum(axis=(-2, -1))


def _random_parts(x, starts, lam, T, shape, kind):
    """Per piece q and channel i (..., P, 3) for the RR value(s) ``x``: log P_iq,
    Lambda(a_q), Lambda(b_q) and log D_iq(x) (module docstring; pieces starting at or after x
    get P_iq = 0 and D_iq = 0), Lambda(x), and ``tail(fn)``: the threshold law's ``fn``
    (threshold_logcdf / threshold_logsf) at x - a_q and x - b_q, on the real pieces only."""
    Lam = lam.sum(axis=-1)  # (..., P)
    C = cumulative(starts, Lam)
    ends, _ = _lengths(starts)
    x = np.asarray(x, dtype=np.float64)[..., None]
    valid = starts < x  # padding pieces start at +inf
    a = np.where(valid, starts, 0.0)
    span = np.where(valid, np.minimum(ends, x) - a, 0.0)  # b - a
    C_a = np.where(valid, C, np.inf)
    C_b = C_a + Lam * span
    t_a, t_b = (np.where(valid, t, 0.0)[..., None] for t in (x - a, x - a - span))
    Ti, si, Li = T[..., None, :], shape[..., None, :], Lam[..., None]
    # evaluated on the real pieces only (most intervals have fewer than the padded P)
    mask = np.broadcast_to(valid[..., None], np.broadcast_shapes(t_a.shape, Ti.shape, si.shape))
    on = _thresholds._on_mask  # -inf off the mask: P_iq = 0 there
    conv = partial(_thresholds.log_conv, kind=kind)
    log_ia = on(conv, mask, t_a, Li, Ti, si)
    log_ib = on(conv, mask, t_b, Li, Ti, si) - (Lam * span)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        log_d = log_ia + np.log1p(-np.exp(np.minimum(log_ib - log_ia, 0.0)))
        log_p = np.where(valid[..., None], np.log(lam / Li), -np.inf)
    log_d = np.where(mask & (log_ib < log_ia), log_d - C_a[..., None], -np.inf)

    def tail(fn):
        return tuple(on(partial(fn, kind=kind), mask, t, Ti, si) for t in (t_a, t_b))

    return log_p, C_a[..., None], C_b[..., None], log_d, np.sum(Lam * span, axis=-1), tail


def random_cdf_sf(x, starts, lam, T, shape, *, kind):
    """F(x) and 1 - F(x) for random threshold times: the sums of exact per-piece terms of the
    module docstring, clipped to [0, 1]."""
    log_p, C_a, C_b, log_d, L_x, tail = _random_parts(x, starts, lam, T, shape, kind)
    (lg_a, lg_b), (ls_a, ls_b) = (
        tail(_thresholds.threshold_logcdf),
        tail(_thresholds.threshold_logsf),
    )
    p, d = np.exp(log_p), np.exp(log_d)
    f = np.sum(p * (np.exp(lg_a - C_a) - np.exp(lg_b - C_b) - d), axis=(-2, -1))
    s = np.exp(-L_x) + np.sum(p * (np.exp(ls_a - C_a) - np.exp(ls_b - C_b) + d), axis=(-2, -1))
    return np.clip(f, 0.0, 1.0), np.clip(s, 0.0, 1.0)


def random_logpdf(r, starts, lam, T, shape, *, kind):
    """log p(r) = log sum_iq lam_iq D_iq(r) for random threshold times."""
    log_d = _random_parts(r, starts, lam, T, shape, kind)[3]
    with np.errstate(divide="ignore"):
        terms = np.log(lam) + log_d
    return _logsumexp(terms.reshape(*terms.shape[:-2], -1), axis=-1)


def random_log_bin_prob(lo, hi, starts, lam, T, shape, *, kind):
    """log(F(hi) - F(lo)) for random threshold times (differences of F in the lower half of
    the law, of 1 - F in the upper half)."""
    f_lo, s_lo = random_cdf_sf(lo, starts, lam, T, shape, kind=kind)
    f_hi, s_hi = random_cdf_sf(hi, starts, lam, T, shape, kind=kind)
    return _thresholds.log_difference(f_lo, s_lo, f_hi, s_hi)


def random_kernels(kind: str) -> SimpleNamespace:
    """``logpdf``, ``cdf`` and ``log_bin_prob`` of this module for random threshold times of
    ``kind`` ("inverse_gaussian" or "pareto"), taking the extra ``shape`` array last."""

    def cdf(x, starts, lam, T, shape):
        return random_cdf_sf(x, starts, lam, T, shape, kind=kind)[0]

    return SimpleNamespace(
        logpdf=partial(random_logpdf, kind=kind),
        cdf=cdf,
        log_bin_prob=partial(random_log_bin_prob, kind=kind),
    )


def merge_breakpoints(bp_s, m0_s, bp_v, m0_v):
    """Merge the sympathetic and vagal breakpoints of each row into pieces.

    ``bp_*`` (R, K) are times since the interval start at which channel's sensed interval
    advances by one (ascending, +inf padded); ``m0_*`` (R,) the sensed interval index at the
    start. Returns ``starts`` (R, P) and the sensed indices ``idx_s``, ``idx_v`` (R, P) of each
    piece (padding pieces repeat the last real index).
    """
    allbp = np.sort(np.concatenate([bp_s, bp_v], axis=1), axis=1)
    starts = np.concatenate([np.zeros((allbp.shape[0], 1)), allbp], axis=1)
    last = np.maximum.accumulate(np.where(np.isfinite(starts), starts, -np.inf), axis=1)
    ref = np.where(np.isfinite(starts), starts, last)
    idx_s = m0_s[:, None] + np.sum(bp_s[:, None, :] <= ref[:, :, None], axis=-1)
    idx_v = m0_v[:, None] + np.sum(bp_v[:, None, :] <= ref[:, :, None], axis=-1)
    return starts, idx_s, idx_v


def invert(E, starts, lam):
    """Time rescaling: the w with Lambda(w) = E (E ~ Exp(1)) and the piece it falls in.

    Returns ``w`` and ``q``, shape = batch shape.
    """
    Lam = lam.sum(axis=-1)
    C = cumulative(starts, Lam)
    q = np.sum(E[..., None] >= C, axis=-1) - 1
    Cq = np.take_along_axis(C, q[..., None], axis=-1)[..., 0]
    Lq = np.take_along_axis(Lam, q[..., None], axis=-1)[..., 0]
    st = np.take_along_axis(starts, q[..., None], axis=-1)[..., 0]
    return st + (E - Cq) / Lq, q
