"""Fractal measures: agreement with nolds, ground truth on exact fGn, vectorisation, errors."""

from __future__ import annotations

import math

import nolds
import numpy as np
import pytest
from nolds.measures import logarithmic_n, logmid_n

from cardiotone.checks.fractal import (
    ALPHA1_SCALES,
    ALPHA2_SCALES,
    default_scales,
    default_windows,
    dfa,
    dfa_alpha1,
    dfa_alpha2,
    expected_rs,
    hurst_rs,
)
from cardiotone.errors import BadInput
from cardiotone.fgn import fgn, fgn_autocovariance

N_NOLDS = 4000  # nolds' DFA loops over boxes in Python; keep its inputs moderate


@pytest.fixture(params=["white", "fgn0.3", "fgn0.8", "nsr001"])
def series(request):
    """One 4000-value series of each kind: white noise, fGn of two H, nsr001's first RRs."""
    kind = request.param
    if kind == "nsr001":
        return np.asarray(request.getfixturevalue("nsr001").rr[:N_NOLDS])
    gen = np.random.default_rng(7)
    if kind == "white":
        return gen.standard_normal(N_NOLDS)
    return fgn(N_NOLDS, float(kind[3:]), rng=gen)


# ----------------------------------------------------------------------------- nolds
def test_default_sizes_are_nolds_defaults():
    for n in [*range(10, 300), 1000, 4321, 10_000, 100_000]:
        assert np.array_equal(default_windows(n), logmid_n(n, ratio=1 / 4.0, nsteps=15)), n
        if n > 70:
            assert np.array_equal(default_scales(n), logarithmic_n(4, 0.1 * n, 1.2)), n


@pytest.mark.parametrize("corrected", [False, True])
@pytest.mark.parametrize("windows", [None, [8, 16, 32, 64, 128, 256, 512], [2, 3, 5, 400, 4000]])
def test_hurst_rs_matches_nolds(series, corrected, windows):
    ours = hurst_rs(series, windows=windows, corrected=corrected)
    ref = nolds.hurst_rs(series, nvals=ours.windows, fit="poly", corrected=corrected)
    assert abs(float(ours) - ref) < 1e-8
    if windows is None:  # nolds' own default window sizes
        assert abs(float(ours) - nolds.hurst_rs(series, fit="poly", corrected=corrected)) < 1e-8


@pytest.mark.parametrize(
    ("scales", "overlap", "order"),
    [
        (None, False, 1),
        (None, True, 1),
        (None, True, 2),
        (ALPHA1_SCALES, False, 1),
        (ALPHA1_SCALES, True, 1),
        (ALPHA2_SCALES, False, 1),
        (ALPHA2_SCALES, False, 3),
        ([5, 17, 399, 3999], True, 1),
    ],
)
def test_dfa_matches_nolds(series, scales, overlap, order):
    ours = dfa(series, scales=scales, overlap=overlap, order=order)
    ref = nolds.dfa(series, nvals=ours.scales, overlap=overlap, order=order, fit_exp="poly")
    assert abs(float(ours) - ref) < 1e-8


def test_dfa_default_matches_nolds_default(series):
    assert abs(float(dfa(series, overlap=True)) - nolds.dfa(series, fit_exp="poly")) < 1e-8


def test_alpha1_alpha2_are_dfa_over_their_boxes(series):
    assert float(dfa_alpha1(series)) == float(dfa(series, scales=range(4, 17)))
    assert float(dfa_alpha2(series)) == float(dfa(series, scales=np.arange(16, 65)))
    assert list(dfa_alpha1(series).scales) == list(range(4, 17))


def test_result_fields_reproduce_the_fit(series):
    r = hurst_rs(series, corrected=True)
    y = np.log(r.rs) - np.log(expected_rs(r.windows))
    slope, intercept = np.polyfit(np.log(r.windows), y, 1)
    assert float(r) == pytest.approx(slope + 0.5, abs=1e-12)
    assert r.intercept == pytest.approx(intercept, abs=1e-10)
    d = dfa(series)
    assert np.allclose(
        np.polyfit(np.log(d.scales), np.log(d.fluctuations), 1), [d.alpha, d.intercept]
    )


# ----------------------------------------------------------------------------- vectorisation
def test_rows_are_processed_independently(rng):
    x = np.vstack([rng.standard_normal(1500), fgn(1500, 0.8, rng=rng), np.round(rng.random(1500))])
    h = hurst_rs(x, corrected=True).H
    a1 = dfa_alpha1(x).alpha
    a = dfa(x, overlap=True, order=2).alpha
    for k in range(3):
        assert h[k] == pytest.approx(float(hurst_rs(x[k], corrected=True)), abs=1e-13)
        assert a1[k] == pytest.approx(float(dfa_alpha1(x[k])), abs=1e-13)
        assert a[k] == pytest.approx(float(dfa(x[k], overlap=True, order=2)), abs=1e-13)
    assert hurst_rs(x).rs.shape == (3, default_windows(1500).size)


def test_constant_and_degenerate_rows_give_nan_not_errors():
    x = np.vstack([np.ones(200), np.r_[np.ones(150), np.arange(50.0)]])
    h = hurst_rs(x, windows=[10, 20, 50]).H
    assert np.isnan(h[0]) and np.isfinite(h[1])
    # nolds excludes zero-range segments the same way
    assert h[1] == pytest.approx(
        nolds.hurst_rs(x[1], nvals=[10, 20, 50], fit="poly", corrected=False)
    )
    assert np.isnan(dfa(x, scales=[4, 8]).alpha[0])


def test_float_needs_one_series(rng):
    r = hurst_rs(rng.standard_normal((2, 100)))
    with pytest.raises(TypeError, match="use .H"):
        float(r)
    assert isinstance(float(dfa(rng.standard_normal(100))), float)


# ----------------------------------------------------------------------------- ground truth
def test_expected_rs_matches_monte_carlo(rng):
    """Anis-Lloyd-Peters E[(R/S)_n] against white-noise segments (2% — the (n-1/2)/n factor
    is Peters' empirical small-n adjustment)."""
    for n in (10, 50):
        seg = rng.standard_normal((40_000, n))
        walk = np.cumsum(seg - seg.mean(axis=1, keepdims=True), axis=1)
        rs = (walk.max(axis=1) - walk.min(axis=1)) / seg.std(axis=1, ddof=1)
        assert rs.mean() == pytest.approx(expected_rs(n), rel=0.02)
    # n > 340 uses the leading-order form 1/sqrt(n pi/2) of the Gamma ratio (nolds/Weron), which
    # is low by about 3/(4n): a 0.22% step at n = 341 that the exact ratio would not have
    g = math.exp(math.lgamma(170.0) - math.lgamma(170.5)) / math.sqrt(math.pi)
    step = expected_rs(341) / (
        g * (340.5 / 341) * np.sum(np.sqrt((341 - np.arange(1, 341)) / np.arange(1, 341)))
    )
    assert step == pytest.approx(1 - 3 / (4 * 341), abs=2e-4)


@pytest.mark.parametrize("H", [0.3, 0.5, 0.7, 0.9])
def test_dfa_recovers_H_of_exact_fgn(H):
    x = fgn(10_000, H, size=8, rng=np.random.default_rng(int(H * 100)))
    assert abs(dfa(x).alpha.mean() - H) < 0.05


def test_corrected_rs_is_unbiased_for_white_noise():
    x = fgn(10_000, 0.5, size=16, rng=np.random.default_rng(5))
    assert abs(hurst_rs(x, corrected=True).H.mean() - 0.5) < 0.03
    assert hurst_rs(x).H.mean() > 0.53  # the plain estimator's known upward small-n bias


@pytest.mark.parametrize("H", [0.2, 0.5, 0.85])
def test_fgn_has_the_exact_covariance(H):
    x = fgn(128, H, size=20_000, rng=np.random.default_rng(3))
    assert x.shape == (20_000, 128)
    s = np.cumsum(x, axis=1)
    for k in (1, 8, 128):  # Var(S_k) = k^{2H}; standard error of a variance ~ 1%
        assert s[:, k - 1].var() == pytest.approx(k ** (2 * H), rel=0.04)
    for lag in (1, 2, 10):
        emp = np.mean(x[:, :-lag] * x[:, lag:])
        assert emp == pytest.approx(fgn_autocovariance(lag, H), abs=0.01)


def test_fgn_shapes_seeds_and_errors():
    assert fgn(5, 0.7, rng=1).shape == (5,)
    assert fgn(5, 0.7, size=3, rng=1).shape == (3, 5)
    assert np.array_equal(fgn(50, 0.7, size=2, rng=9), fgn(50, 0.7, size=2, rng=9))
    assert fgn(1, 0.5, size=4, rng=0).shape == (4, 1)
    for bad in (0.0, 1.0, -0.2, float("nan")):
        with pytest.raises(BadInput, match="H must lie"):
            fgn(10, bad)
    with pytest.raises(BadInput, match="n must be"):
        fgn(0, 0.5)
    with pytest.raises(BadInput, match="size"):
        fgn(10, 0.5, size=0)


# ----------------------------------------------------------------------------- errors
def test_nan_is_refused(rng):
    x = rng.standard_normal(500)
    x[17] = np.nan
    for func in (hurst_rs, dfa, dfa_alpha1, dfa_alpha2):
        with pytest.raises(BadInput, match="non-finite.*index 17"):
            func(x)


def test_too_short_names_the_minimum_length(rng):
    x = rng.standard_normal(60)
    with pytest.raises(BadInput, match="at least 65 values"):
        dfa_alpha2(x)
    with pytest.raises(BadInput, match="at least 71 values"):
        dfa(x)
    with pytest.raises(BadInput, match="at least 17 values"):
        dfa_alpha1(x[:16])
    with pytest.raises(BadInput, match="at least 80 values"):
        hurst_rs(x, windows=[10, 80])
    with pytest.raises(BadInput, match="at least 10 values"):
        hurst_rs(x[:9])
    assert np.isfinite(float(hurst_rs(x[:10])))


def test_bad_window_arguments(rng):
    x = rng.standard_normal(300)
    with pytest.raises(BadInput, match=">= 2"):
        hurst_rs(x, windows=[1, 10])
    with pytest.raises(BadInput, match="at least two"):
        hurst_rs(x, windows=[10])
    with pytest.raises(BadInput, match="whole numbers"):
        dfa(x, scales=[4.5, 10])
    with pytest.raises(BadInput, match=">= 4"):
        dfa(x, scales=[3, 10], order=2)
    with pytest.raises(BadInput, match="distinct"):
        dfa(x, scales=[8, 8, 10])
    with pytest.raises(BadInput, match="order"):
        dfa(x, order=-1)
    with pytest.raises(BadInput, match="2-D"):
        dfa(x.reshape(3, 10, 10))
