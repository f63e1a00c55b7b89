"""Closed forms of Case I: labelled MLE [17-22], counts [26], <RR> and HR sensitivities [30],
the histogram method (Appendix II), and the paper's nsr001 example."""

from __future__ import annotations

import numpy as np
import pytest

from cardiotone import analytic
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates
from cardiotone.simulate import simulate_beats, simulate_constant

LAM = np.array([5.0, 5.481, 2.159])  # the paper's Appendix II example
T = np.array([0.55, 0.63, 0.72])


def test_labelled_mle_recovers_rates_within_3_se():
    for seed, lam in enumerate([LAM, np.array([0.5, 4.0, 7.0]), np.array([2.0, 0.0, 3.0])]):
        beats = simulate_beats(lam, T, 20_000, rng=seed)
        est = analytic.labelled_mle(beats.rr, beats.origin, T)
        assert est.n.sum() == 20_000
        ok = est.n > 0
        assert np.all(np.abs(est.lam[ok] - lam[ok]) < 3 * est.se[ok]), (est, lam)
        assert np.all(est.lam[~ok] == 0)
        # [22]: n_i / lambda_i is the same for every i, and equals N / Lam
        ratio = est.n[ok] / est.lam[ok]
        np.testing.assert_allclose(ratio, est.exposure, rtol=1e-12)
        np.testing.assert_allclose(est.exposure, est.n.sum() / est.lam.sum(), rtol=1e-12)


def test_labelled_mle_maximises_eq20():
    """The closed form is the maximum of [20]: perturbing any rate lowers the likelihood."""
    beats = simulate_beats(LAM, T, 500, rng=9)
    est = analytic.labelled_mle(beats.rr, beats.origin, T)

    def loglik(lam):  # [20]
        Lam = lam.sum()
        return -Lam * beats.rr.sum() + Lam * (est.n @ T) + est.n @ np.log(lam)

    best = loglik(est.lam)
    for i in range(3):
        for f in (0.99, 1.01):
            lam = est.lam.copy()
            lam[i] *= f
            assert loglik(lam) < best


def test_labelled_mle_string_labels_and_errors():
    rr = np.array([0.6, 0.7, 0.8, 0.9])
    a = analytic.labelled_mle(rr, ["sym", "int", "vag", "vag"], T)
    b = analytic.labelled_mle(rr, [0, 1, 2, 2], T)
    np.testing.assert_array_equal(a.lam, b.lam)
    with pytest.raises(BadInput, match="unknown labels"):
        analytic.labelled_mle(rr, ["sym", "x", "vag", "vag"], T)
    with pytest.raises(BadInput, match="shorter than the threshold"):
        analytic.labelled_mle(rr, [2, 2, 2, 2], T)  # 0.6 < T_vag
    with pytest.raises(BadInput, match="T_sym < T_int"):
        analytic.labelled_mle(rr, [0, 0, 0, 0], [0.5, 0.4, 0.7])


def test_origin_probability():
    np.testing.assert_allclose(analytic.origin_probability(LAM), LAM / LAM.sum())
    p = analytic.origin_probability(np.array([[1.0, 0.0, 1.0], [1.0, 2.0, 1.0]]))
    np.testing.assert_allclose(p, [[0.5, 0, 0.5], [0.25, 0.5, 0.25]])
    with pytest.raises(BadInput, match="lam"):
        analytic.origin_probability([0.0, 0.0, 0.0])
    # the simulated origin frequencies agree [21]
    beats = simulate_beats(LAM, T, 50_000, rng=4, generator="pooled")
    freq = np.bincount(beats.origin, minlength=3) / 50_000
    np.testing.assert_allclose(freq, LAM / LAM.sum(), atol=0.01)


def test_counts():
    rr = np.array([0.5, 0.55, 0.6, 0.63, 0.7, 0.72, 0.9])
    c = analytic.counts(rr, T)
    assert c == (2, 2, 2) and (c.n, c.l, c.m) == (2, 2, 2)  # 0.5 < T_1 is in none
    n, l, m = analytic.counts(rr[::-1], T)
    assert (n, l, m) == (2, 2, 2)


def test_counts_sufficient_statistics_give_the_likelihood():
    """[26] with these counts is the Eq. 16 likelihood."""
    rr = simulate_constant(LAM, T, 3000, rng=2)
    n, l, m = analytic.counts(rr, T)
    Lam = LAM.sum()
    f = LAM * np.exp(Lam * T)
    ll26 = -Lam * rr.sum() + n * np.log(f[0]) + l * np.log(f[:2].sum()) + m * np.log(f.sum())
    from cardiotone.records import RRSeries

    theta = np.concatenate([LAM, T])
    direct = ConstantRates("fixed", "density").log_likelihood(
        theta, RRSeries.from_rr(rr), method="direct"
    )
    assert ll26 == pytest.approx(direct, rel=1e-10)


def test_mean_rr_and_heart_rate():
    want = (1 + LAM @ T) / LAM.sum()  # [30]
    assert analytic.mean_rr(LAM, T) == pytest.approx(want)
    assert analytic.heart_rate(LAM, T) == pytest.approx(1 / want)
    rr = simulate_constant(LAM, T, 200_000, rng=8)
    var = ConstantRates().var_rr(np.concatenate([LAM, T]))
    assert abs(rr.mean() - want) < 4 * np.sqrt(var / rr.size)


def test_heart_rate_sensitivity_equals_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(20):
        lam = rng.uniform(0.0, 10.0, 3)
        lam[0] += 0.1
        t1 = rng.uniform(0.3, 0.6)
        th = np.array([t1, t1 + rng.uniform(0.05, 0.3), t1 + rng.uniform(0.35, 0.6)])
        got = analytic.heart_rate_sensitivity(lam, th)
        h = 1e-6
        for i in range(3):
            up, dn = lam.copy(), lam.copy()
            up[i] += h
            dn[i] -= h
            fd = (1 / analytic.mean_rr(up, th) - 1 / analytic.mean_rr(dn, th)) / (2 * h)
            assert got[i] == pytest.approx(fd, rel=1e-6, abs=1e-9)
        assert got[0] > 0  # the heart rate always rises with the sympathetic tone
    # the paper's explicit form of the sympathetic derivative
    D = 1 + LAM @ T
    want = (1 + LAM[1] * (T[1] - T[0]) + LAM[2] * (T[2] - T[0])) / D**2
    assert analytic.heart_rate_sensitivity(LAM, T)[0] == pytest.approx(want)
    batch = analytic.heart_rate_sensitivity(np.stack([LAM, 2 * LAM]), T)
    assert batch.shape == (2, 3)


@pytest.mark.parametrize("seed", [0, 1])
def test_histogram_estimate_recovers_truth_at_1e5(seed):
    rr = simulate_constant(LAM, T, 100_000, rng=seed)
    est = analytic.histogram_estimate(rr)
    assert est.positive and est.T_source == "peaks", est.note
    np.testing.assert_allclose(est.T, T, rtol=0.10)
    np.testing.assert_allclose(est.lam, LAM, rtol=0.10)
    given = analytic.histogram_estimate(rr, T=T)
    assert given.positive and given.T_source == "given"
    np.testing.assert_allclose(given.lam, LAM, rtol=0.10)


def test_histogram_estimate_says_when_it_fails():
    rng = np.random.default_rng(3)
    one_peak = rng.normal(0.8, 0.05, 5000)
    est = analytic.histogram_estimate(one_peak)
    assert not est.positive and "not 3" in est.note and np.all(np.isnan(est.lam))
    # thresholds far from the data's: the equations have no non-negative solution
    rr = simulate_constant(LAM, T, 20_000, rng=5)
    bad = analytic.histogram_estimate(rr, T=[0.56, 0.58, 1.2])
    assert not bad.positive and "no solution" in bad.note
    with pytest.raises(BadInput, match="at least 10"):
        analytic.histogram_estimate([0.8, 0.9])
    with pytest.raises(BadInput, match="bins"):
        analytic.histogram_estimate(rr, bins=-1.0)


def test_paper_nsr001_example(nsr001):
    """The paper's nsr001 figures: first 1000 intervals, T = (.508, .65, .80) gives
    n, l, m = 589, 409, 2 and RRmin = .531, RRmax = .852."""
    rr = nsr001.rr[:1000]
    c = analytic.counts(rr, [0.508, 0.65, 0.80])
    got = (c.n, c.l, c.m, round(rr.min(), 3), round(rr.max(), 3))
    assert got == (589, 409, 2, 0.531, 0.852)


def test_histogram_estimate_on_quantised_series_is_rougher():
    """At 1/128 s the thresholds stay within 10 % but the rates (small differences of heights)
    are biased by up to ~30 % (documented in histogram_estimate's Notes)."""
    from cardiotone.models import ConstantRates

    data = ConstantRates().simulate(np.concatenate([LAM, T]), 100_000, rng=0, resolution=1 / 128)
    est = analytic.histogram_estimate(data)
    assert est.positive, est.note
    assert est.bin_width == pytest.approx(1 / 128)
    np.testing.assert_allclose(est.T, T, rtol=0.10)
    np.testing.assert_allclose(est.lam, LAM, rtol=0.35)
