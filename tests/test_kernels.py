"""The compiled history kernels against their numpy twins: ``history_ig`` (inverse-Gaussian
thresholds) equals the direct route of HistoryRates (the ``thresholds`` kernels on the shifted
edges) to 1e-12 over both regimes of the IG convolution, and its log_ndtr equals scipy's."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.special import log_ndtr, ndtr

from cardiotone import RRSeries
from cardiotone.models import HistoryRates, _kernels
from cardiotone.models import thresholds as th

SHARES = np.array([0.3, 0.2, 0.5])
T = np.array([0.35, 0.55, 0.8])
KAPPA_SPREAD = np.array([1.0, 1.5, 0.7])


def _data(rng, n=60):
    """Intervals 0.25-1.6 s on a 1/128 s grid: with center 0.1 the shift a . x reaches past
    the intervals, so shifted edges fall near and below zero."""
    rr = np.round(rng.uniform(0.25, 1.6, n) * 128) / 128
    return RRSeries.from_rr(rr, resolution=1 / 128)


def _grid(model, rate_feedback=False):
    """Rows over kappa 0.5-1e5, Lam 0.5-150 and two shift filters."""
    rows = []
    for kappa, Lam, a in itertools.product(
        (0.5, 3.0, 30.0, 1e3, 1e5), (0.5, 5.0, 40.0, 150.0), ((0.6, 0.25), (-0.3, 0.1))
    ):
        row = [*(Lam * SHARES), *T, *a]
        if rate_feedback:
            row += [0.8, -0.4, -1.2, 0.5]
        rows.append(row + list(kappa * KAPPA_SPREAD))
    theta = np.array(rows)
    z = 2 * T**2 * theta[:, [0, 1, 2]].sum(1, keepdims=True) / theta[:, -3:]
    assert (z < 1).any() and (z >= 1).any()  # both the closed form and quadrature
    assert model.support(theta).all()
    return theta


def _rounding_bound(model, theta, prep, direct):
    """What rounding alone can move the direct route's terms by (absolute, in the log).

    F (or 1 - F) at each edge is a sum of P_i G_i and P_i I_i (or P_i (1 - G_i), P_i I_i),
    each exp of a log with an absolute error of eps (1 + |log|); the bin probability is their
    difference at the two edges, so the error in its log is eps times the magnitudes that
    cancel over the probability, plus the density times the rounding of the edges themselves
    (64 eps: both routes' errors, each a few eps per log, e.g. log_ndtr's 2-3 eps).
    Deep in the left tail (G_i - I_i cancelling at probabilities ~1e-60) this reaches 1e-10
    relative for the direct route itself (against 80-digit mpmath, it and the kernel are off
    by the same amounts there)."""
    eps = np.finfo(float).eps
    s, lam, T_, kappa = model._per_interval(theta, prep.X)
    lam = lam if lam.ndim == 3 else lam[:, None, :]
    edges = (np.maximum(prep.r - prep.half, 0.0) - s, prep.r + prep.half - s)
    args = (lam, T_[:, None, :], kappa[:, None, :])
    Lam, P = lam.sum(-1, keepdims=True), lam / lam.sum(-1, keepdims=True)
    if prep.half == 0:  # the log of a sum of positive terms: their logs' errors, the slope
        y = prep.r - s
        with np.errstate(divide="ignore", invalid="ignore"):
            li = th.log_conv(y[..., None], Lam, *args[1:], kind="inverse_gaussian")
            h = 1e-7 * y
            slope = (
                th.logpdf(y + h, *args, kind="inverse_gaussian")
                - th.logpdf(y - h, *args, kind="inverse_gaussian")
            ) / (2 * h)
            size = np.max(np.where(np.isfinite(li), 1.0 + np.abs(li), 0.0), axis=-1)
            return 64 * eps * (size + np.abs(slope) * (np.abs(y) + np.abs(s) + prep.r))
    upper = th.cdf(edges[1], *args, kind="inverse_gaussian") > 0.5
    mag = np.zeros_like(s)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for y in edges:
            y3 = y[..., None]
            li = th.log_conv(y3, Lam, *args[1:], kind="inverse_gaussian")
            lg = np.where(upper[..., None], th.ig_logsf(y3, *args[1:]), th.ig_logcdf(y3, *args[1:]))
            size = (1.0 + np.abs(lg)) * np.exp(lg) + (1.0 + np.abs(li)) * np.exp(li)
            mag += np.nansum(P * np.where(np.isfinite(size), size, 0.0), axis=-1)
            dens = np.exp(th.logpdf(y, *args, kind="inverse_gaussian"))
            mag += dens * (np.abs(y) + np.abs(s) + prep.r)
        return 64 * eps * np.exp(np.log(mag) - direct)


def _assert_close(fast, direct, model, theta, prep):
    """The same -inf entries; 98% of the finite ones within 1e-12 relative, all of them within
    1e-12 relative plus the direct route's rounding bound."""
    np.testing.assert_array_equal(np.isneginf(fast), np.isneginf(direct))
    fin = np.isfinite(direct)
    err, tol = np.abs(fast[fin] - direct[fin]), 1e-12 * np.abs(direct[fin])
    assert np.mean(err <= tol) > 0.98
    tol = tol + _rounding_bound(model, theta, prep, direct)[fin]
    assert np.all(err <= tol), np.max(err / tol)


@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_history_ig_equals_direct_route(likelihood, rng):
    """1e-12 relative, plus (censored) the direct route's own rounding bound where its
    differences cancel; at least 98% of the entries are held to 1e-12 alone."""
    data = _data(rng)
    model = HistoryRates(order=2, center=0.1, thresholds="inverse_gaussian", likelihood=likelihood)
    theta = _grid(model)
    fast = model.log_likelihood(theta, data, pointwise=True)
    direct = model.log_likelihood(theta, data, pointwise=True, method="direct")
    prep = model._prepare(data)
    s = theta[:, 6:8] @ prep.X.T
    assert (prep.r - prep.half - s < 0).any() and (np.abs(prep.r - s) < 0.05).any()
    fin = np.isfinite(direct)
    assert np.isneginf(direct).any() and fin.mean() > 0.5
    _assert_close(fast[:, prep.cols], direct[:, prep.cols], model, theta, prep)


def test_history_ig_rate_feedback_equals_numpy(rng):
    """Per-interval rates (B, M, 3), as rate feedback forms them."""
    data = _data(rng)
    model = HistoryRates(order=2, center=0.1, thresholds="inverse_gaussian", rate_feedback=True)
    theta = _grid(model, rate_feedback=True)
    prep = model._prepare(data)
    _, lam, T_, kappa = model._per_interval(theta, prep.X)
    a = theta[:, 6:8]
    fast = _kernels.history_ig(prep.r, prep.X, a, lam, T_, kappa, prep.half)
    direct = model.log_likelihood(theta, data, pointwise=True, method="direct")
    _assert_close(fast, direct[:, prep.cols], model, theta, prep)


def test_log_ndtr_matches_scipy():
    """Relative 1e-13 over [-40, 40], both sides of the branch points; outputs below 1e-300
    in magnitude (scipy's erfc and libm's differ in the subnormals) compared absolutely."""
    x = np.concatenate([np.linspace(-40.0, 40.0, 16001), [-36.0, -1.0, 0.0, 1e-300, -1e-300]])
    x = np.concatenate([x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf)])
    ref = log_ndtr(x)
    ours = np.array([_kernels.log_ndtr(v) for v in x])
    np.testing.assert_allclose(ours, ref, rtol=1e-13, atol=1e-300)
    pair = np.array([_kernels._phi_pair(v) for v in x])
    np.testing.assert_allclose(pair, ndtr(np.stack([x, -x], 1)), rtol=1e-13, atol=1e-300)


def test_history_cdf_kernel_equals_eq16_cdf_at_the_shifted_point():
    # the compiled CDF (tracking's PIT) against Eq. 16's numpy CDF at RR_k - s_k
    from cardiotone.models import _eq16, _kernels

    rng = np.random.default_rng(8)
    M, B, p = 300, 7, 2
    X = rng.normal(0.0, 0.05, size=(M, p))
    y = rng.uniform(0.3, 1.4, size=M)
    a = rng.uniform(-0.4, 0.4, size=(B, p))
    lam = rng.uniform(0.0, 6.0, size=(B, 3))
    lam[0, 1] = 0.0  # a silent channel
    T = np.sort(rng.uniform(0.2, 0.9, size=(B, 3)), axis=1)
    got = _kernels.history_eq16_cdf(y, X, a, lam, T)
    want = _eq16.cdf(y[None, :] - a @ X.T, lam[:, None, :], T[:, None, :])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-16)
    assert np.mean((got > 0) & (got < 1)) > 0.05


@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_history_gauss_equals_direct_route(likelihood, rng):
    """Gaussian (jittered) thresholds: the compiled kernel against the direct route (the
    ``thresholds`` closed forms on the shifted edges) over jitter 0.1-100 ms and Lam
    0.5-300 /s, with shifted edges far into both tails of every channel: the same -inf
    entries; 1e-12 relative where the probability exceeds 1e-130, 1e-10 below it (there F
    is a difference of G_i and I_i cancelling deep in a channel's left tail, in both
    routes). A censored term is log(F(hi) - F(lo)) (or of 1 - F): where the bin is narrow
    against min(F, 1 - F) the difference cancels in both routes, so they may also differ by
    a few eps times that condition number min(F, 1 - F) / (F(hi) - F(lo)). (On an AMD EPYC,
    a bin with F(lo) = 0.5 + 1.5e-14 and mass 1.55e-7 differs by 2.6e-10 in the log; 60-digit
    arithmetic puts the direct route 9.6e-11 and the kernel 2.6e-10 from the exact value,
    against 8 eps times the condition number, 5.7e-9.)"""
    data = _data(rng)
    model = HistoryRates(order=2, center=0.1, thresholds="gaussian", likelihood=likelihood)
    rows = [
        [*(Lam * SHARES), *T, *a, jitter]
        for jitter, Lam, a in itertools.product(
            (1e-4, 0.003, 0.02, 0.05), (0.5, 5.0, 40.0, 300.0), ((0.6, 0.25), (-0.3, 0.1))
        )
    ]
    theta = np.array(rows)
    assert model.support(theta).all()
    fast = model.log_likelihood(theta, data, pointwise=True)
    direct = model.log_likelihood(theta, data, pointwise=True, method="direct")
    np.testing.assert_array_equal(np.isneginf(fast), np.isneginf(direct))
    fin = np.isfinite(direct)
    assert fin.mean() > 0.5 and (direct[fin] < -300).any()
    rtol = np.where(direct[fin] > -300, 1e-12, 1e-10)
    cond = np.zeros(fast.shape)
    if likelihood == "censored":
        lower, _ = model.pit_parts(theta, data)  # F at each bin's lower edge
        m = model.modelled(data)
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # -inf entries
            cond[:, m] = np.exp(np.log(np.minimum(lower, 1 - lower)) - direct[:, m])
        cond[~(direct > -300)] = 0.0  # the 1e-10 regime (and -inf entries)
    atol = 1e-12 + 8 * np.finfo(float).eps * cond[fin]
    assert np.all(np.abs(fast[fin] - direct[fin]) <= rtol * np.abs(direct[fin]) + atol)


@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_history_gauss_pit_parts_equal_the_closed_forms(likelihood, rng):
    """The compiled PIT parts of Gaussian thresholds (tracking's one-step PIT) against the
    ``thresholds`` closed forms on the shifted edges: F at the bin's lower edge and the bin's
    mass (0 for the density) to 1e-12, over the rows of the kernel test above."""
    data = _data(rng)
    model = HistoryRates(order=2, center=0.1, thresholds="gaussian", likelihood=likelihood)
    theta = np.array(
        [
            [*(Lam * SHARES), *T, *a, jitter]
            for jitter, Lam, a in itertools.product(
                (1e-4, 0.003, 0.02, 0.05), (0.5, 5.0, 40.0, 300.0), ((0.6, 0.25), (-0.3, 0.1))
            )
        ]
    )
    lower, mass = model.pit_parts(theta, data)
    rr = data.rr
    X = np.stack([rr[1:-1] - 0.1, rr[:-2] - 0.1], axis=1)
    r, s = rr[2:], theta[:, 6:8] @ X.T
    half = data.resolution / 2 if likelihood == "censored" else 0.0
    args = (theta[:, None, 0:3], theta[:, None, 3:6], np.repeat(theta[:, None, 8:9], 3, -1))
    lo = np.maximum(r - half, 0.0) - s
    want_lower = th.cdf(lo, *args, kind="gaussian")
    np.testing.assert_allclose(lower, want_lower, rtol=1e-12, atol=1e-14)
    if likelihood == "censored":
        want_mass = np.exp(th.log_bin_prob(lo, r + half - s, *args, kind="gaussian"))
        np.testing.assert_allclose(mass, want_mass, rtol=1e-10, atol=1e-14)
        assert (mass > 1e-3).mean() > 0.2
    else:
        assert not mass.any()
    assert np.mean((lower > 0.01) & (lower < 0.99)) > 0.1


@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_history_gauss_with_rate_feedback_equals_direct_route(likelihood, rng):
    """Gaussian thresholds with log-linear rate feedback: the compiled kernel (rates of every
    interval lam_sym exp(b_sym . x), lam_vag exp(b_vag . x)) against the direct route, and its
    PIT parts against the closed forms at those rates; gains that overflow lam_sym on every
    interval (b . x > 2000) give -inf in both routes. A kernel that ignored the gains fails."""
    data = _data(rng)
    model = HistoryRates(2, 0.1, "gaussian", likelihood=likelihood, rate_feedback=True)
    rows = []
    for jitter, Lam, gains in itertools.product(
        (0.003, 0.02), (5.0, 40.0), ((0.0, 0.0), (2.0, -3.0), (-1.5, 4.0), (1e4, 0.0))
    ):
        bs, bv = gains[0] * np.array([1.0, 0.5]), gains[1] * np.array([0.7, -0.2])
        rows.append([*(Lam * SHARES), *T, 0.6, 0.25, *bs, *bv, jitter])
    theta = np.array(rows)
    assert model.support(theta).all()
    fast = model.log_likelihood(theta, data, pointwise=True)
    direct = model.log_likelihood(theta, data, pointwise=True, method="direct")
    np.testing.assert_array_equal(np.isneginf(fast), np.isneginf(direct))
    overflow = np.arange(len(rows)) % 4 == 3
    assert np.isneginf(fast[overflow]).all()
    fast, direct, theta = fast[~overflow], direct[~overflow], theta[~overflow]
    fin = np.isfinite(direct)
    assert fin.mean() > 0.5
    np.testing.assert_allclose(fast[fin], direct[fin], rtol=1e-11, atol=1e-12)
    plain = HistoryRates(2, 0.1, "gaussian", likelihood=likelihood)
    no_gain = plain.log_likelihood(theta[:, [*range(8), 12]], data, pointwise=True)
    both = fin & np.isfinite(no_gain)
    assert np.abs(no_gain[both] - fast[both]).max() > 1e-3  # the gains change the terms
    lower, mass = model.pit_parts(theta, data)
    rr = data.rr
    X = np.stack([rr[1:-1] - 0.1, rr[:-2] - 0.1], axis=1)
    r, t = rr[2:], theta
    s = t[:, 6:8] @ X.T
    lam = np.stack(
        [
            t[:, None, 0] * np.exp(t[:, 8:10] @ X.T),
            np.broadcast_to(t[:, None, 1], s.shape),
            t[:, None, 2] * np.exp(t[:, 10:12] @ X.T),
        ],
        axis=-1,
    )
    args = (lam, t[:, None, 3:6], np.repeat(t[:, None, 12:13], 3, -1))
    half = data.resolution / 2 if likelihood == "censored" else 0.0
    lo = np.maximum(r - half, 0.0) - s
    np.testing.assert_allclose(lower, th.cdf(lo, *args, kind="gaussian"), rtol=1e-12, atol=1e-14)
    if likelihood == "censored":
        want = np.exp(th.log_bin_prob(lo, r + half - s, *args, kind="gaussian"))
        np.testing.assert_allclose(mass, want, rtol=1e-10, atol=1e-14)
