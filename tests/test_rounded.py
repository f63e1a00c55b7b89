"""The rounded-beat-time likelihood (models/_rounded.py, ConstantRates(likelihood="rounded")):
brute-force nested quadrature, the censored limit at one cell, normalisation, gaps, O(h^2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates, _eq16, _rounded
from cardiotone.records import RRSeries

D = 1 / 128
FIXED = np.array([1.2, 1.6, 0.6, 0.5 - 0.003, 0.6403, 0.8])  # T_sym 3 ms below the 0.5 s RR
IG = np.array([1.2, 1.6, 0.6, 0.45, 0.6403, 0.8, 400.0, 2000.0, 5000.0])
PARETO = np.array([1.2, 1.6, 0.6, 0.45, 0.6403, 0.8, 30.0, 60.0, 80.0])


def _series(samples, t0=3.0):
    rr = np.diff(np.asarray(samples, dtype=np.float64)) * D
    return RRSeries.from_rr(rr, resolution=D, t0=t0)


def _simulated(n, rng, theta=FIXED):
    lam, T = theta[:3], theta[3:6]
    w = rng.exponential(1 / lam.sum(), n)
    x = w + T[rng.choice(3, n, p=lam / lam.sum())]
    t = rng.uniform(0, 1) + np.concatenate([[0.0], np.cumsum(x)])
    return _series(np.round(t / D))


def _reachable(theta, data):
    """theta with T_sym moved below the shortest recorded RR (rounding can shorten it by up
    to one sample), so that every likelihood compared is finite."""
    out = theta.copy()
    out[3] = min(out[3], data.rr.min() - 0.002)
    return out


def _brute_force(model, theta, rr):
    """P(s_1..s_n | s_0) by nested adaptive quadrature over the offsets o_1..o_{n-1}; the
    integrals over o_0 and o_n are exact CDF differences (n = 2 or 3)."""

    def F(x):
        return float(model.cdf(np.array([x]), theta)[0])

    def p(x):
        return float(model.pdf(np.array([x]), theta)[0])

    T = theta[3:6]

    def first(o1):  # int over o_0 of d p(R_1 + (o_1 - o_0) d)
        return F(rr[0] + (o1 + 0.5) * D) - F(rr[0] + (o1 - 0.5) * D)

    def last(o):  # int over o_n of d p(R_n + (o_n - o) d)
        return F(rr[-1] + (0.5 - o) * D) - F(rr[-1] - (0.5 + o) * D)

    def kinks(shifts):  # offsets where an argument R + shift + o d crosses a threshold
        pts = [(t - r) / D - s for t in T for r, s in shifts]
        return sorted(x for x in pts if -0.5 < x < 0.5)

    opts = {"epsabs": 1e-15, "epsrel": 1e-12, "limit": 400}
    if rr.size == 2:
        f = integrate.quad(lambda o: first(o) * last(o), -0.5, 0.5, points=kinks(
            [(rr[0], 0.5), (rr[0], -0.5), (rr[1], -0.5), (rr[1], 0.5)]), **opts)[0]  # fmt: skip
        return f

    def inner(o1):
        fn = lambda o2: D * p(rr[1] + (o2 - o1) * D) * last(o2)  # noqa: E731
        pts = [o1 + (t - rr[1]) / D for t in T] + kinks([(rr[2], -0.5), (rr[2], 0.5)])
        pts = sorted(x for x in pts if -0.5 < x < 0.5)
        return integrate.quad(fn, -0.5, 0.5, points=pts or None, **opts)[0]

    pts = kinks([(rr[0], 0.5), (rr[0], -0.5)]) + [
        o for o in np.linspace(-0.5, 0.5, 9)[1:-1]
    ]  # the inner integral has kinks too
    return integrate.quad(lambda o: first(o) * inner(o), -0.5, 0.5, points=sorted(pts), **opts)[0]


@pytest.mark.parametrize(
    ("kind", "theta"), [("fixed", FIXED), ("inverse_gaussian", IG), ("pareto", PARETO)]
)
@pytest.mark.parametrize(
    "samples", [[0, 64, 146], pytest.param([0, 64, 146, 248], marks=pytest.mark.slow)]
)  # three intervals need a two-dimensional adaptive quadrature: ~1 min each
def test_equals_brute_force_nested_quadrature(kind, theta, samples):
    """R = 0.5 s (3 ms above T_sym), 0.640625 (T_int inside its window), 0.796875 (T_vag)."""
    data = _series(samples)
    ref = np.log(_brute_force(ConstantRates(kind), theta, data.rr))
    # the discretisation error is O(1/cells^2): 1.3e-7 at 1024 cells, 7e-9 at 4096 (fixed)
    model = ConstantRates(kind, likelihood="rounded", cells=4096)
    assert float(model.log_likelihood(theta, data)) == pytest.approx(ref, abs=1e-8)


def test_one_cell_is_the_censored_likelihood(rng):
    data = _simulated(400, rng)
    for kind, theta in (("fixed", _reachable(FIXED, data)), ("inverse_gaussian", IG)):
        rounded = ConstantRates(kind, likelihood="rounded", cells=1)
        censored = ConstantRates(kind, likelihood="censored")
        np.testing.assert_allclose(
            rounded.log_likelihood(theta, data, pointwise=True),
            censored.log_likelihood(theta, data, pointwise=True),
            rtol=1e-12,
        )


@pytest.mark.parametrize("cells", [1, 3, 16])
def test_transitions_from_every_cell_sum_to_one(cells):
    """Summed over every recorded RR, the transitions out of each offset cell telescope to
    P(exact interval > shortest edge) = 1, so the probabilities of all recorded sequences
    sum to one; the pair sum through the forward recursion checks the same for two beats."""
    theta = np.array([5.0, 6.0, 4.0, 0.497, 0.6403, 0.8])  # Lam = 15: tail beyond 2.5 s 1e-11
    values = np.arange(56, 330) * D  # every reachable RR up to 2.57 s
    model = ConstantRates(likelihood="rounded", cells=cells)

    def log_bin_prob(lo, hi):
        return _eq16.log_bin_prob(lo, hi, theta[:3], theta[3:6])[None]

    T, scale = _rounded.transitions(log_bin_prob, values, D, cells=cells)
    j = np.arange(cells)
    P = (T * np.exp(scale)[..., None])[0][:, j[None, :] - j[:, None] + cells - 1]  # (K, M, M)
    tail = 1.0 - float(ConstantRates().cdf(np.array([values[-1] - D]), theta)[0])
    np.testing.assert_allclose(P.sum(axis=(0, 2)), 1.0, atol=tail + 1e-13)
    assert tail < 1e-10
    # P(s_1, s_2 | s_0) for all pairs, by the forward recursion on two-interval series
    pairs = [[a, b] for a in (8, 10, 20, 40) for b in (8, 12, 30, 100)]  # RR >= 0.5 s
    logc = np.concatenate([_rounded.forward(T, scale, p, [True, False]) for p in pairs])
    direct = [
        model.log_likelihood(theta, RRSeries.from_rr(values[p], resolution=D), pointwise=True)
        for p in pairs
    ]
    np.testing.assert_allclose(logc, direct, rtol=1e-12)
    u = np.full(cells, 1.0 / cells)
    total = u @ P.sum(0) @ P.sum(0) @ np.ones(cells)
    assert total == pytest.approx(1.0, abs=2 * tail + 1e-12)


def test_gap_restarts_the_chain(rng):
    a, b = _simulated(50, rng), _simulated(40, rng)
    t = np.concatenate([a.times, b.times + a.times[-1] + 10.0])
    joined = RRSeries(times=t, rr=np.concatenate([a.rr, b.rr]),
                      symbols=np.full(90, "N"), resolution=D)  # fmt: skip
    assert (~joined.contiguous).sum() == 2
    model = ConstantRates(likelihood="rounded")
    whole = model.log_likelihood(FIXED, joined, pointwise=True)
    np.testing.assert_allclose(whole[:50], model.log_likelihood(FIXED, a, pointwise=True))
    np.testing.assert_allclose(whole[50:], model.log_likelihood(FIXED, b, pointwise=True))
    # without the gap the second part would be conditioned on the first
    contiguous = RRSeries.from_rr(joined.rr, resolution=D)
    assert model.log_likelihood(FIXED, contiguous, pointwise=True)[50] != pytest.approx(whole[50])


def test_discretisation_error_is_second_order_and_within_its_bound(rng):
    data = _simulated(300, rng)
    ref = float(ConstantRates(likelihood="rounded", cells=512).log_likelihood(FIXED, data))
    errors = {
        m: abs(
            float(ConstantRates(likelihood="rounded", cells=m).log_likelihood(FIXED, data)) - ref
        )
        for m in (4, 8, 16, 32)
    }
    # O(h^2): halving h twice divides the error by ~16 (8x at least, grid alignment varies)
    assert errors[16] < errors[4] / 8 and errors[32] < errors[8] / 8
    assert errors[16] < 5e-3
    # the first-order local bound, summed over the intervals, holds with room to spare
    model = ConstantRates()
    prep_values, index = np.unique(data.rr, return_inverse=True)

    def pdf(x):
        return model.pdf(x, FIXED)[None]

    eps = _rounded.error_bound(pdf, prep_values, D, cells=16)[0]
    assert errors[16] < np.sum(eps[index])


def test_fast_equals_direct_and_vectorised_rows(rng):
    data = _simulated(200, rng)
    model = ConstantRates("inverse_gaussian", likelihood="rounded", cells=8)
    rows = np.stack([IG, IG * [1, 1.1, 0.9, 1, 1, 1, 1, 1, 1], IG])
    rows[2, 3] = 0.7  # T_sym above the shortest RR + d: impossible
    fast = model.log_likelihood(rows, data, pointwise=True)
    direct = model.log_likelihood(rows, data, pointwise=True, method="direct")
    np.testing.assert_allclose(fast[:2], direct[:2], rtol=1e-12)
    assert np.all(fast[2] == -np.inf)
    np.testing.assert_allclose(model.log_likelihood(rows[:2], data), fast[:2].sum(-1), rtol=1e-12)
    assert float(model.log_likelihood(rows[1], data)) == pytest.approx(fast[1].sum(), rel=1e-12)


def test_support_edge_and_settings(rng):
    data = _series([0, 64, 150])
    model = ConstantRates(likelihood="rounded", cells=4)
    edge = 0.5 + D * (1 - 0.5 / 4)
    inside, outside = FIXED.copy(), FIXED.copy()
    inside[3], outside[3] = edge - 1e-6, edge + 1e-6
    assert model.support(inside, data) and not model.support(outside, data)
    assert np.isfinite(model.log_likelihood(inside, data))
    assert model.log_likelihood(outside, data) == -np.inf
    assert model.config() == {"name": "constant_fixed_rounded", "thresholds": "fixed",
                              "likelihood": "rounded", "cells": 4}  # fmt: skip
    assert model.likelihood_for(data).likelihood == "rounded"
    unknown = RRSeries.from_rr(data.rr)
    assert model.likelihood_for(unknown).likelihood == "density"
    with pytest.raises(BadInput, match="cells"):
        ConstantRates(likelihood="rounded", cells=0)


def test_rounded_beats_censored_near_the_first_threshold():
    """The issue's symptom: with T_sym a few ms below the shortest RR, the censored bins
    treat that RR's error as uniform in +-d/2 and the rounded likelihood as triangular in
    +-d; on intervals far from every threshold the two nearly agree."""
    near = _series([0, 64, 128, 192, 256])  # four 0.5 s intervals, T_sym = 0.497 s
    far = _series([0, 90, 180, 270, 360])  # 0.703 s, between T_int and T_vag
    rounded, censored = ConstantRates(likelihood="rounded"), ConstantRates()
    gap_near = float(rounded.log_likelihood(FIXED, near) - censored.log_likelihood(FIXED, near))
    gap_far = float(rounded.log_likelihood(FIXED, far) - censored.log_likelihood(FIXED, far))
    assert abs(gap_far) < 1e-3 < abs(gap_near)
