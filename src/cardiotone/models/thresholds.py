"""Case I with random threshold times: inverse-Gaussian, Pareto and Gaussian thresholds.

After the winning spike of channel i (probability P_i = lambda_i / Lam [21]) at an Exp(Lam)
waiting time w, the beat follows after a threshold time T ~ G_i drawn afresh, so RR = w + T and
(MODELS.md, "Random threshold times")

    p(r) = sum_i lambda_i I_i(r),   I_i(r) = integral_0^r g_i(t) exp(-Lam (r - t)) dt,
    F(r) = sum_i P_i (G_i(r) - I_i(r)),   1 - F(r) = sum_i P_i (1 - G_i(r) + I_i(r)).

Inverse Gaussian g_i = IG(mean mu_i, shape kappa_i): exponential tilting gives the closed form
I_i(r) = exp(-Lam r) M_i F_IG(r; mu_i', kappa_i), mu_i' = mu_i / sqrt(1 - z_i),
log M_i = (kappa_i / mu_i)(1 - sqrt(1 - z_i)), z_i = 2 mu_i^2 Lam / kappa_i, valid for z_i < 1;
for z_i >= 1, Gauss-Legendre quadrature. Pareto g_i (scale T_i, shape alpha_i): quadrature in
u = log(t / T_i), where the integrand alpha exp(-alpha u - Lam (r - T_i e^u)) is smooth.
Gaussian g_i = N(T_i, sigma_i^2) (a threshold jittered beat to beat; the integral runs over the
whole line, so a model using it must keep T_i many sigma_i above 0): w + T is exponentially
modified Gaussian, I_i(r) = exp(-Lam (r - T_i) + (Lam sigma_i)^2 / 2) Phi((r - T_i) / sigma_i
- Lam sigma_i), in closed form everywhere; as sigma_i -> 0 the law tends to Eq. 16.

The functions mirror :mod:`._eq16` (same names, broadcasting and log-space care) with a
third parameter array ``shape`` (kappa or alpha, trailing axis of 3) and ``kind``.
"""

from __future__ import annotations

from functools import partial
from types import SimpleNamespace

import numpy as np
from scipy.special import log_ndtr

from ._eq16 import _logsumexp3

__all__ = [
    "KINDS",
    "cdf",
    "ig_logcdf",
    "ig_logpdf",
    "ig_logsf",
    "kernels",
    "log_bin_prob",
    "log_conv",
    "log_difference",
    "logpdf",
    "origin_weights",
    "sf",
    "threshold_logcdf",
    "threshold_logsf",
]

KINDS = ("inverse_gaussian", "pareto", "gaussian")
N_QUAD = 64  # Gauss-Legendre nodes: agrees with adaptive quadrature to ~1e-13 (tests)
_X, _W = np.polynomial.legendre.leggauss(N_QUAD)
_LOG_W = np.log(_W)
SPLIT = 40.0  # e-folds of exp(-Lam (r - t)) integrated in the panel next to t = r


# ----------------------------------------------------------------- threshold-time laws
def ig_logpdf(t, mu, kappa):
    """log density of the inverse Gaussian IG(mean mu, shape kappa) at t > 0."""
    with np.errstate(divide="ignore", invalid="ignore"):
        val = 0.5 * np.log(kappa / (2.0 * np.pi * t**3)) - kappa * (t - mu) ** 2 / (2.0 * mu**2 * t)
    return np.where(t > 0, val, -np.inf)


def _ig_args(t, mu, kappa):
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(kappa / t)
        return s * (t / mu - 1.0), s * (t / mu + 1.0)


def ig_logcdf(t, mu, kappa):
    """log F_IG(t) = log(Phi(a) + exp(2 kappa / mu) Phi(-b)), both terms in log space."""
    a, b = _ig_args(t, mu, kappa)
    with np.errstate(invalid="ignore"):
        val = np.logaddexp(log_ndtr(a), 2.0 * kappa / mu + log_ndtr(-b))
    return np.where(t > 0, val, -np.inf)


def ig_logsf(t, mu, kappa):
    """log(1 - F_IG(t)) = log Phi(-a) + log(1 - exp(2 kappa / mu + log Phi(-b) - log Phi(-a)))."""
    a, b = _ig_args(t, mu, kappa)
    with np.errstate(invalid="ignore", divide="ignore"):
        lpa = log_ndtr(-a)
        val = lpa + np.log1p(-np.minimum(np.exp(2.0 * kappa / mu + log_ndtr(-b) - lpa), 1.0))
    return np.where(t > 0, val, 0.0)


def _pareto_logsf(t, scale, alpha):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(t > scale, alpha * np.log(scale / t), 0.0)


def threshold_logcdf(t, T, shape, *, kind):
    """log G_i(t) of the threshold time (IG mean T / Pareto scale T / Gaussian mean T, shape
    kappa / alpha / sd sigma)."""
    if kind == "inverse_gaussian":
        return ig_logcdf(t, T, shape)
    if kind == "gaussian":
        return log_ndtr((t - T) / shape)
    with np.errstate(divide="ignore"):
        return np.log(-np.expm1(_pareto_logsf(t, T, shape)))


def threshold_logsf(t, T, shape, *, kind):
    """log(1 - G_i(t)) of the threshold time."""
    if kind == "inverse_gaussian":
        return ig_logsf(t, T, shape)
    if kind == "gaussian":
        return log_ndtr((T - t) / shape)
    return _pareto_logsf(t, T, shape)


# ----------------------------------------------------------------- the convolution I_i(r)
def _on_mask(fn, mask, *arrays):
    """fn evaluated on the entries where ``mask`` holds (arrays broadcast to mask.shape);
    -inf elsewhere. Keeps quadrature off the entries a closed form already covers."""
    out = np.full(mask.shape, -np.inf)
    if mask.any():
        out[mask] = fn(*(np.broadcast_to(a, mask.shape)[mask] for a in arrays))
    return out


def _gl_logsum(log_f, lo, hi):
    """log integral_lo^hi exp(log_f(x)) dx by Gauss-Legendre (nodes on a trailing axis)."""
    half = 0.5 * (hi - lo)
    x = (lo + half)[..., None] + half[..., None] * _X
    terms = log_f(x) + _LOG_W
    m = terms.max(axis=-1)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        s = np.log(np.exp(terms - m_safe[..., None]).sum(axis=-1)) + m_safe
        return np.where(np.isfinite(m), s + np.log(half), -np.inf)


def _split_conv(r, Lam, lower, log_g, panel_a):
    """log I(r) by two Gauss-Legendre panels split at
    t_s = max(lower, r - SPLIT / Lam, min(r, 1 / Lam)): ``panel_a`` integrates over
    [lower, t_s] in its own (logarithmic) variable, where exp(-Lam (r - t)) <= e^-SPLIT or
    exp(Lam t) <= e; the last (at most SPLIT) e-folds of the exponential are integrated in
    s = r - t on [0, r - t_s], so neither panel has a boundary layer finer than its nodes. The
    1 / Lam floor keeps a threshold law that is sharp near t = 0 (IG with small kappa: mode
    ~kappa / 3) in ``panel_a`` when Lam r < SPLIT; without it a kappa = 0.01 IG was off by
    5e-4."""
    t_s = np.maximum(np.maximum(lower, r - SPLIT / Lam), np.minimum(r, 1.0 / Lam))

    def log_f_b(x):
        return log_g(r[..., None] - x) - Lam[..., None] * x

    return np.logaddexp(panel_a(t_s), _gl_logsum(log_f_b, np.zeros_like(r), r - t_s))


def _ig_log_conv_quad(r, Lam, mu, kappa):
    def log_g(t):
        return ig_logpdf(t, mu[..., None], kappa[..., None])

    def panel_a(t_s):
        # u = log t from t_0 = kappa e^-7, where g < exp(-kappa / (2 t_0)) < e^-500, up to
        # t_s: resolves both the IG's peak and its t^(-3/2) tail (heavy once tilted, z ~ 1)
        def log_f(u):
            t = np.exp(u)
            return u + log_g(t) - Lam[..., None] * (r[..., None] - t)

        lo = np.log(kappa) - 7.0
        with np.errstate(divide="ignore"):  # log(exp(lo)) may round below lo; t_s may be 0
            hi = np.maximum(np.log(t_s), lo)
        return _gl_logsum(log_f, lo, hi)

    return _split_conv(r, Lam, 0.0, log_g, panel_a)


def _ig_log_conv(r, Lam, mu, kappa):
    """log I(r) for IG thresholds: the tilting closed form where z = 2 mu^2 Lam / kappa < 1,
    quadrature elsewhere."""
    z = 2.0 * mu**2 * Lam / kappa
    closed = z < 1.0
    zc = np.where(closed, z, 0.0)
    root = np.sqrt(1.0 - zc)
    log_m = 2.0 * mu * Lam / (1.0 + root)  # (kappa / mu)(1 - root), without cancellation
    val = -Lam * r + log_m + ig_logcdf(r, mu / root, kappa)
    quad = _on_mask(_ig_log_conv_quad, ~closed & (r > 0), r, Lam, mu, kappa)
    return np.where(closed, val, quad)


def _pareto_log_conv_quad(r, Lam, scale, alpha):
    a, sc, L = alpha[..., None], scale[..., None], Lam[..., None]

    def log_g(t):
        return np.log(a) + a * np.log(sc) - (a + 1.0) * np.log(t)

    def panel_a(t_s):
        # t = scale e^u, u in [0, log(t_s / scale)]: g(t) dt = alpha e^{-alpha u} du
        def log_f(u):
            return np.log(a) - a * u - L * (r[..., None] - sc * np.exp(u))

        return _gl_logsum(log_f, np.zeros_like(r), np.log(t_s / scale))

    return _split_conv(r, Lam, scale, log_g, panel_a)


def _pareto_log_conv(r, Lam, scale, alpha):
    """log I(r) for Pareto thresholds (-inf for r <= scale)."""
    return _on_mask(_pareto_log_conv_quad, r > scale, r, Lam, scale, alpha)


def _gauss_log_conv(r, Lam, mu, sigma):
    """log I(r) for Gaussian thresholds N(mu, sigma^2), integrated over the whole line: the
    exponentially modified Gaussian, -Lam (r - mu) + c^2 / 2 + log Phi((r - mu) / sigma - c)
    with c = Lam sigma."""
    c = Lam * sigma
    return -Lam * (r - mu) + 0.5 * c * c + log_ndtr((r - mu) / sigma - c)


def log_conv(r, Lam, T, shape, *, kind):
    """log I_i(r) = log integral g_i(t) exp(-Lam (r - t)) dt over t <= r (t >= 0 for the
    positive IG and Pareto laws), elementwise (broadcasting)."""
    r, Lam, T, shape = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (r, Lam, T, shape))
    )
    fn = {
        "inverse_gaussian": _ig_log_conv,
        "pareto": _pareto_log_conv,
        "gaussian": _gauss_log_conv,
    }[kind]
    return fn(r, Lam, T, shape)


# ----------------------------------------------------------------- the RR law
def _channels(r, lam, T, shape, kind):
    """Broadcast r (S) against the batch of lam/T/shape (..., 3); return r[..., None], log lam,
    log P, Lam[..., None] and log I (..., 3)."""
    lam, T, shape = (np.asarray(a, dtype=np.float64) for a in (lam, T, shape))
    r = np.asarray(r, dtype=np.float64)
    batch = np.broadcast_shapes(lam.shape[:-1], T.shape[:-1], shape.shape[:-1], r.shape)
    lam, T, shape = (np.broadcast_to(a, (*batch, 3)) for a in (lam, T, shape))
    r = np.broadcast_to(r, batch)[..., None]
    Lam = lam.sum(axis=-1, keepdims=True)
    with np.errstate(divide="ignore"):
        log_lam = np.log(lam)
    log_i = log_conv(r, Lam, T, shape, kind=kind)
    return r, T, shape, log_lam, log_lam - np.log(Lam), log_i


def logpdf(r, lam, T, shape, *, kind):
    """log p(r) = log sum_i lambda_i I_i(r)."""
    _, _, _, log_lam, _, log_i = _channels(r, lam, T, shape, kind)
    return _logsumexp3(log_lam + log_i)


def _cdf_sf(r, lam, T, shape, kind):
    """F(r) and 1 - F(r), sharing one evaluation of the I_i(r)."""
    r, T, shape, _, log_p, log_i = _channels(r, lam, T, shape, kind)
    p = np.exp(log_p)
    g = np.exp(threshold_logcdf(r, T, shape, kind=kind))
    f = np.clip(np.sum(p * (g - np.exp(log_i)), axis=-1), 0.0, 1.0)
    s = np.sum(p * np.exp(np.logaddexp(threshold_logsf(r, T, shape, kind=kind), log_i)), axis=-1)
    return f, s


def cdf(r, lam, T, shape, *, kind):
    """F(r) = sum_i P_i (G_i(r) - I_i(r))."""
    return _cdf_sf(r, lam, T, shape, kind)[0]


def sf(r, lam, T, shape, *, kind):
    """1 - F(r) = sum_i P_i (1 - G_i(r) + I_i(r)), without cancellation."""
    return _cdf_sf(r, lam, T, shape, kind)[1]


def log_bin_prob(lo, hi, lam, T, shape, *, kind, shared_edges=False):
    """log(F(hi) - F(lo)): differences of F in the lower half, of 1 - F in the upper half.

    With ``shared_edges`` (1-D ``lo``/``hi``, e.g. the bins of distinct quantised values) F is
    evaluated once per distinct edge, so adjacent bins share their common edge.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if shared_edges and lo.ndim == 1 and hi.ndim == 1:
        edges, inv = np.unique(np.concatenate([lo, hi]), return_inverse=True)
        f, s = _cdf_sf(edges, lam, T, shape, kind)
        f_lo, f_hi = f[..., inv[: lo.size]], f[..., inv[lo.size :]]
        s_lo, s_hi = s[..., inv[: lo.size]], s[..., inv[lo.size :]]
    else:
        f_lo, s_lo = _cdf_sf(lo, lam, T, shape, kind)
        f_hi, s_hi = _cdf_sf(hi, lam, T, shape, kind)
    return log_difference(f_lo, s_lo, f_hi, s_hi)


def log_difference(f_lo, s_lo, f_hi, s_hi):
    """log(F(hi) - F(lo)) from F and 1 - F at both edges: the difference of 1 - F where
    F(hi) > 1/2 (no cancellation in the upper tail), of F elsewhere; -inf where not positive."""
    diff = np.where(f_hi > 0.5, s_lo - s_hi, f_hi - f_lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(diff > 0, np.log(diff), -np.inf)


def origin_weights(r, lam, T, shape, *, kind):
    """w_i = lambda_i I_i(r) / p(r), shape (..., 3); NaN where p(r) = 0."""
    _, _, _, log_lam, _, log_i = _channels(r, lam, T, shape, kind)
    lt = log_lam + log_i
    tot = _logsumexp3(lt)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(tot)[..., None], np.exp(lt - tot[..., None]), np.nan)


def kernels(kind: str) -> SimpleNamespace:
    """The four kernels of :mod:`._eq16` for random thresholds of ``kind``, taking the extra
    ``shape`` array: ``logpdf``, ``cdf``, ``log_bin_prob``, ``origin_weights``."""
    return SimpleNamespace(
        **{f.__name__: partial(f, kind=kind) for f in (logpdf, cdf, log_bin_prob, origin_weights)}
    )
