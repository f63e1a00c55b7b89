"""HistoryRates (race with history): likelihood against independent routes and simulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from cardiotone.checks.goodness import autocorrelation, ks_test
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates, HistoryRates, InverseGaussianAR
from cardiotone.models.conditioning import stationary
from cardiotone.models.thresholds import ig_logpdf
from cardiotone.records import RRSeries

#: lam_sym, lam_int, lam_vag, T_sym, T_int, T_vag, a_1, a_2
TH = np.array([10.0, 15.0, 5.0, 0.50, 0.55, 0.65, 0.9, -0.1])
D = 1 / 128


def _sim(model, theta, n, seed, burn=200, resolution=D):
    rr = model.simulate_array(theta, n + burn, rng=seed)[burn:]
    ticks = np.round(np.cumsum(rr) / resolution)
    return RRSeries.from_rr(np.diff(ticks) * resolution, resolution=resolution)


def _data(rng, n=400):
    rr = np.round((0.6 + 0.05 * np.sin(np.arange(n) / 7) + rng.exponential(0.05, n)) * 128) / 128
    return RRSeries.from_rr(rr, fs=128)


def _rows(rng, model, n=40):
    """Admissible random rows around TH (IG shapes appended when needed)."""
    p = model.order
    base = [10.0, 15.0, 5.0, 0.30, 0.50, 0.62]
    x = np.tile(base, (n, 1)) * rng.uniform(0.7, 1.3, (n, 6))
    x[:, 3:6] = np.sort(x[:, 3:6], axis=1)
    a = rng.uniform(-0.4, 0.4, (n, p)) / p
    cols = [x, a]
    if model.rate_feedback:
        cols.append(rng.normal(0, 3, (n, 2 * p)))
    if model.thresholds == "inverse_gaussian":
        cols.append(rng.uniform(5, 200, (n, 3)))
    if model.thresholds == "gaussian":
        cols.append(rng.uniform(0.005, 0.03, (n, 1)))
    return np.concatenate(cols, axis=1)


def test_names_config_bind_and_bad_input():
    m = HistoryRates(order=2, rate_feedback=True, thresholds="inverse_gaussian")
    assert m.param_names == (
        "lam_sym", "lam_int", "lam_vag", "T_sym", "T_int", "T_vag", "a_1", "a_2",
        "b_sym_1", "b_sym_2", "b_vag_1", "b_vag_2", "kappa_sym", "kappa_int", "kappa_vag",
    )  # fmt: skip
    data = RRSeries.from_rr(np.linspace(0.6, 0.9, 50), fs=128)
    bound = m.bind(data)
    assert bound.center == pytest.approx(np.mean(data.rr)) and bound.config()["center"] > 0
    assert bound.bind(data) is bound and m.center is None
    for bad in ({"order": 0}, {"order": 31}, {"order": 2.5}, {"center": 0.0}, {"center": -1}):
        with pytest.raises(BadInput):
            HistoryRates(**bad)
    with pytest.raises(BadInput, match="at least 13 intervals"):
        HistoryRates(order=3, thresholds="fixed").log_likelihood(
            TH[:9].tolist() + [0.0], data.window(0, 12)
        )
    with pytest.raises(BadInput, match="no center"):
        HistoryRates(order=2, thresholds="fixed").simulate(TH, 10)
    for model in (HistoryRates(order=2), InverseGaussianAR(order=2)):  # not an RRSeries
        with pytest.raises(BadInput, match="needs an RRSeries"):
            model.check_data(np.linspace(0.6, 0.9, 50))


def test_stationarity_rule():
    """AR(2) is stable exactly inside the triangle |a2| < 1, a2 < 1 - a1, a2 < 1 + a1."""
    rng = np.random.default_rng(3)
    a = rng.uniform(-2.5, 2.5, (4000, 2))
    tri = (np.abs(a[:, 1]) < 1) & (a[:, 1] < 1 - a[:, 0]) & (a[:, 1] < 1 + a[:, 0])
    assert np.array_equal(stationary(a), tri)
    assert np.array_equal(stationary(a[:, :1]), np.abs(a[:, 0]) < 1)
    m = HistoryRates(order=2, thresholds="fixed", center=0.7)
    bad = TH.copy()
    bad[6:8] = [1.2, 0.1]  # a unit-circle violation: sum > 1
    assert not m.support(bad)
    with pytest.raises(BadInput, match="stationary region"):
        m.simulate(bad, 10)


@pytest.mark.parametrize("thresholds", ["fixed", "inverse_gaussian"])
@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_zero_filter_is_constant_rates(rng, thresholds, likelihood):
    """a = 0 (and b = 0): every interval has the Case I law, pointwise."""
    data = _data(rng)
    m = HistoryRates(order=3, thresholds=thresholds, likelihood=likelihood, rate_feedback=True)
    c = ConstantRates(thresholds, likelihood=likelihood)
    rows = _rows(rng, m, 6)
    rows[:, 6:15] = 0.0
    rows[:, 3] = np.minimum(rows[:, 3], data.rr.min() - 0.01)
    crow = np.concatenate([rows[:, :6], rows[:, 15:]], axis=1)
    ours = m.log_likelihood(rows, data, pointwise=True)
    ref = c.log_likelihood(crow, data, pointwise=True)[:, 3:]
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("thresholds", ["fixed", "gaussian"])
@pytest.mark.parametrize("likelihood", ["censored", "density"])
def test_compiled_kernel_equals_numpy_route(rng, likelihood, thresholds):
    data = _data(rng, 600)
    m = HistoryRates(order=4, likelihood=likelihood, thresholds=thresholds).bind(data)
    rows = _rows(rng, m, 64)
    rows[:8, 3] = data.rr.min() + rng.uniform(-0.01, 0.004, 8)  # the first bins straddle T_sym
    fast = m.log_likelihood(rows, data, pointwise=True)
    direct = m.log_likelihood(rows, data, pointwise=True, method="direct")
    assert np.array_equal(np.isfinite(fast), np.isfinite(direct))
    ok = np.isfinite(fast)
    assert ok.mean() > 0.5
    np.testing.assert_allclose(fast[ok], direct[ok], rtol=1e-12, atol=1e-12)


def _eq16_pdf(y, lam, T):
    """Eq. 16 written out (independent of the package's kernels)."""
    Lam = sum(lam)
    return sum(li * np.exp(-Lam * (y - ti)) for li, ti in zip(lam, T, strict=True) if y >= ti)


def _race_ig_pdf(y, lam, T, kappa):
    """The IG-threshold race density by direct quadrature of its definition."""
    Lam = sum(lam)

    def integrand(t, i):
        return lam[i] * np.exp(ig_logpdf(t, T[i], kappa[i]) - Lam * (y - t))

    return sum(integrate.quad(integrand, 0, y, args=(i,), limit=200)[0] for i in range(3))


def _race_gauss_pdf(y, lam, T, sigma):
    """The Gaussian-threshold race density by direct quadrature of its definition."""
    Lam = sum(lam)

    def integrand(t, i):
        return lam[i] * stats.norm.pdf(t, T[i], sigma) * np.exp(-Lam * (y - t))

    return sum(
        integrate.quad(integrand, T[i] - 40 * sigma, y, args=(i,), limit=200)[0]
        for i in range(3)
        if y > T[i] - 40 * sigma
    )


@pytest.mark.parametrize("thresholds", ["fixed", "inverse_gaussian", "gaussian"])
def test_interval_law_by_quadrature(rng, thresholds):
    """Each interval's censored probability is the integral of the shifted race density, with
    the rates set by that interval's history (rate feedback on): computed here by quadrature
    of the definitions."""
    data = _data(rng, 60)
    m = HistoryRates(order=2, thresholds=thresholds, rate_feedback=True).bind(data)
    row = _rows(rng, m, 1)[0]
    row[3] = min(row[3], data.rr.min() - 0.05)
    got = m.log_likelihood(row, data, pointwise=True)
    rr, c = data.rr, m.center
    for k in (2, 17, 41, 59):
        x = rr[[k - 1, k - 2]] - c
        s = row[6:8] @ x
        lam = [row[0] * np.exp(row[8:10] @ x), row[1], row[2] * np.exp(row[10:12] @ x)]
        if thresholds == "fixed":

            def pdf(y, lam=lam):
                return _eq16_pdf(y, lam, row[3:6])
        elif thresholds == "inverse_gaussian":

            def pdf(y, lam=lam):
                return _race_ig_pdf(y, lam, row[3:6], row[12:15])
        else:

            def pdf(y, lam=lam):
                return _race_gauss_pdf(y, lam, row[3:6], row[12])

        lo, hi = rr[k] - D / 2 - s, rr[k] + D / 2 - s
        pts = [t for t in row[3:6] if lo < t < hi] if thresholds == "fixed" else None
        ref = integrate.quad(pdf, lo, hi, points=pts, epsabs=0, epsrel=1e-11)[0]
        assert got[k - 2] == pytest.approx(np.log(ref), rel=1e-8, abs=1e-8)


def test_gaussian_thresholds_tend_to_fixed_and_keep_their_support(rng):
    """jitter -> 0 gives the fixed-threshold law (Eq. 16) of every interval, to O(Lam jitter);
    a jitter of T_sym / 6 or more is outside the support (a threshold below 0 would not be
    negligible)."""
    data = _data(rng)
    fixed = HistoryRates(order=2, thresholds="fixed", center=0.65)
    jit = HistoryRates(order=2, center=0.65, thresholds="gaussian")
    rows = _rows(rng, fixed, 5)
    rows[:, 3] = np.minimum(rows[:, 3], data.rr.min() - 0.05)  # no bin near T_sym's shift
    rows[:, 6:8] = [0.05, 0.0]
    want = fixed.log_likelihood(rows, data, pointwise=True)
    got = jit.log_likelihood(np.c_[rows, np.full(5, 1e-8)], data, pointwise=True)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    edge = np.c_[np.tile(rows[0], (2, 1)), rows[0, 3] / 6 * np.array([0.99, 1.01])]
    assert jit.support(edge).tolist() == [True, False]


def test_gap_conditions_on_the_cut_history(rng):
    """An interval whose history crosses a cleaning gap is conditioned on; the rest of the
    likelihood is the sum over the two contiguous pieces."""
    data = _data(rng, 300)
    keep = np.ones(len(data), dtype=bool)
    keep[150] = False  # drop one interval: a gap before interval 151 (of the original)
    gapped = RRSeries(
        times=data.times[keep], rr=data.rr[keep], symbols=data.symbols[keep], resolution=D, fs=128
    )
    assert not gapped.contiguous[150]
    m = HistoryRates(order=3, thresholds="fixed", center=0.65)
    row = _rows(rng, m, 1)[0]
    pw = m.log_likelihood(row, gapped, pointwise=True)
    mask = m.modelled(gapped)
    assert mask.sum() == len(gapped) - 3 - 3 and not mask[147:150].any()
    assert np.all(pw[~mask] == 0)
    first = RRSeries.from_rr(gapped.rr[:150], fs=128)
    second = RRSeries.from_rr(gapped.rr[150:], fs=128)
    total = m.log_likelihood(row, first) + m.log_likelihood(row, second)
    assert pw.sum() == pytest.approx(total, rel=1e-12)


@pytest.mark.parametrize(
    "config",
    [
        {"thresholds": "fixed"},
        {"thresholds": "fixed", "rate_feedback": True},
        {"thresholds": "inverse_gaussian"},
        {"thresholds": "gaussian"},
    ],
)
def test_simulation_rescales_to_uniform(config):
    """Simulated with history, rounded to 1/128 s: the model's randomised PIT of its own
    intervals is iid uniform (KS and the ACF of Phi^-1(u) inside their bands)."""
    m = HistoryRates(order=2, center=0.63, **config)
    theta = TH.tolist()
    if m.rate_feedback:
        theta += [8.0, 0.0, -10.0, 0.0]
    if m.thresholds == "inverse_gaussian":
        theta += [300.0, 150.0, 100.0]
    if m.thresholds == "gaussian":
        theta += [0.015]
    data = _sim(m, np.array(theta), 1500, seed=12)
    assert np.corrcoef(data.rr[1:], data.rr[:-1])[0, 1] > 0.5  # the history is there
    u = m.pit(np.array(theta), data, rng=5)
    assert ks_test(u).pvalue > 0.01
    acf = autocorrelation(u, lags=[1, 2, 3])
    assert np.all(np.abs(acf.acf) < acf.band)
    # and the PIT can fail: the same intervals under a zero filter are dependent
    flat = np.array(theta)
    flat[6:8] = 0.0
    flat[3] = min(flat[3], data.rr.min() - 0.01)
    assert np.abs(autocorrelation(m.pit(flat, data, rng=5), lags=[1]).acf[0]) > 0.2


def _sim_observed(model, theta, n, seed, burn=200, d=D):
    """n intervals each rounded to its bin of width d, every interval drawn given the rounded
    history: the data the censored likelihood describes. (``_sim`` rounds beat times and keeps
    the exact history, so the observed history misstates the threshold shift by up to
    a_1 * d ~ 7 ms, ten times T_sym's posterior sd at N = 1500.)"""
    rng = np.random.default_rng(seed)
    rr = [model.center] * model.order
    for _ in range(n + burn):
        x = model.simulate_array(theta, 1, rng=rng, history=rr[-model.order :])[0]
        rr.append(np.round(x / d) * d)
    return RRSeries.from_rr(np.array(rr[model.order + burn :]), resolution=d)


@pytest.mark.slow
def test_fit_recovers_the_truth():
    """A converged fit of 1500 simulated intervals (binned to 1/128 s given the binned
    history) puts every true parameter within 3.5 posterior sd of its posterior mean (for 8
    parameters a calibrated posterior fails this with probability ~0.4%; one 94% HDI per
    parameter would miss at least one truth ~40% of the time)."""
    import cardiotone

    m = HistoryRates(order=2, thresholds="fixed", center=0.63)
    data = _sim_observed(m, TH, 1500, seed=21)
    f = cardiotone.fit(m, data, rng=3, progress=False)
    assert f.convergence.converged
    table = f.summary()
    for name, true in zip(m.param_names, TH, strict=True):
        z = (table.loc[name, "mean"] - true) / table.loc[name, "sd"]
        assert abs(z) < 3.5, (name, z)


def test_gaussian_thresholds_widen_the_rate_priors():
    """Jittered thresholds bring their own rate priors (waits down to 1 ms); fixed ones keep
    the name rules; a user's prior still wins."""
    import scipy.stats

    from cardiotone import priors

    wide = priors.resolve(HistoryRates(thresholds="gaussian"))
    assert [priors.describe(d) for d in wide.dists[:3]] == ["loguniform(0.01, 1000)"] * 3
    assert priors.describe(wide.dists[-1]) == "loguniform(0.0001, 0.2)"  # jitter
    plain = priors.resolve(HistoryRates(thresholds="fixed"))
    assert [priors.describe(d) for d in plain.dists[:3]] == ["loguniform(0.01, 50)"] * 3
    mine = priors.resolve(
        HistoryRates(thresholds="gaussian"), {"lam_vag": scipy.stats.loguniform(0.1, 20)}
    )
    assert priors.describe(mine.dists[2]) == "loguniform(0.1, 20)"


def test_command_line_names():
    from cardiotone.workflow import make_model

    default = make_model("history", likelihood="density")
    assert (default.order, default.thresholds, default.likelihood) == (8, "gaussian", "density")
    assert default.config() == HistoryRates(likelihood="density").config()
    fixed = make_model("history-fixed")
    assert (fixed.order, fixed.thresholds, fixed.rate_feedback) == (2, "fixed", False)
