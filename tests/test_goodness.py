"""Time-rescaling goodness of fit: KS with its band, autocorrelation, per-draw distances."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import xarray as xr
from scipy import special, stats

from cardiotone.checks.goodness import autocorrelation, goodness, ks_test, rescaled
from cardiotone.errors import BadInput, TooFewIntervals
from cardiotone.models import ConstantRates, FeedbackRates
from cardiotone.records import RRSeries

LAM_T = np.array([3.0, 2.0, 1.5, 0.4, 0.55, 0.7])


def test_ks_uniform_passes_and_matches_scipy(rng):
    u = rng.random(2000)
    res = ks_test(u)
    ref = stats.kstest(u, "uniform")
    assert res.distance == pytest.approx(ref.statistic) and res.pvalue == pytest.approx(ref.pvalue)
    assert res.band == pytest.approx(1.36 / np.sqrt(2000))
    assert res.passed and res.fraction_outside < 0.05 and res.n == 2000


def test_ks_detects_non_uniform(rng):
    res = ks_test(rng.beta(1.3, 1.3, 2000))
    assert not res.passed and res.pvalue < 1e-3 and res.fraction_outside > 0.2


def test_autocorrelation_white_and_ar1(rng):
    white = autocorrelation(rng.random(5000), lags=range(1, 11))
    assert white.band == pytest.approx(1.96 / np.sqrt(5000))
    assert np.all(np.abs(white.acf) < 2 * white.band)
    z = np.empty(5000)
    z[0] = rng.standard_normal()
    e = rng.standard_normal(5000)
    for k in range(1, 5000):
        z[k] = 0.5 * z[k - 1] + np.sqrt(0.75) * e[k]
    ar = autocorrelation(special.ndtr(z), lags=[1, 2])
    assert ar.acf[0] == pytest.approx(0.5, abs=0.04)
    assert ar.acf[1] == pytest.approx(0.25, abs=0.05)
    assert ar.fraction_outside == 1.0


def test_bad_input():
    with pytest.raises(BadInput, match=r"\[0, 1\]"):
        ks_test([0.2, 1.5])
    with pytest.raises(TooFewIntervals):
        ks_test([0.3])
    with pytest.raises(BadInput, match="lags"):
        autocorrelation(np.linspace(0.1, 0.9, 10), lags=[0, 3])


def test_rescaled_constant_rates_right_and_wrong_theta():
    m = ConstantRates()
    data = m.simulate(LAM_T, 3000, rng=5, resolution=1 / 128)
    u = rescaled(m, LAM_T, data, rng=1)
    assert ks_test(u).passed
    wrong = LAM_T.copy()
    wrong[2] = 6.0
    assert not ks_test(rescaled(m, wrong, data, rng=1)).passed


def _fake_fit(model, data, draws):
    """A stand-in with the Fit contract used by goodness(): model, data, posterior."""
    cols = {p: (("chain", "draw"), draws[..., j]) for j, p in enumerate(model.param_names)}
    post = xr.Dataset(cols, coords={"chain": [0, 1], "draw": np.arange(draws.shape[1])})
    tree = xr.DataTree.from_dict({"posterior": post})
    return SimpleNamespace(model=model, data=data, posterior=tree)


@pytest.mark.parametrize(
    "model,theta",
    [
        (ConstantRates(), LAM_T),
        (FeedbackRates(), np.array([5.0, 1.5, 10.0, 0.3, 0.45, 0.6])),
    ],
)
def test_goodness_per_draw(model, theta, rng):
    data = model.simulate(theta, 1500, rng=11, resolution=1 / 128)
    near = theta * (1 + 0.002 * rng.standard_normal((2, 50, theta.size)))
    res = goodness(_fake_fit(model, data, near), draws=40, rng=2)
    assert res.distance.shape == (40,) and res.acf1.shape == (40,)
    s = res.summary()
    assert s["fraction_inside"] > 0.8 and s["ks_lo94"] <= s["ks_median"] <= s["ks_hi94"]
    far = theta.copy()
    far[0] *= 4.0
    bad = goodness(_fake_fit(model, data, np.broadcast_to(far, near.shape)), draws=5, rng=2)
    assert np.all(bad.distance > bad.band)
    with pytest.raises(BadInput, match="draws"):
        goodness(_fake_fit(model, data, near), draws=0)


def test_predictive_goodness_accepts_the_model_and_rejects_dependence(rng):
    """Data from the model, draws near the truth: both posterior-predictive p-values typical.
    A long-memory record with the same mean and SD: the ACF p-value is 0 (the old rule looked
    at lag 1 alone). Draws far from the truth: the KS p-value is 0."""
    from cardiotone.checks.goodness import ALPHA, predictive_goodness
    from cardiotone.fgn import fgn

    model = ConstantRates()
    data = model.simulate(LAM_T, 1000, rng=1, resolution=1 / 128)
    near = LAM_T * (1 + 0.01 * rng.standard_normal((2, 50, LAM_T.size)))
    ok = predictive_goodness(_fake_fit(model, data, near), draws=60, rng=2)
    assert ok.consistent and min(ok.p_ks, ok.p_acf) > 0.1, (ok.p_ks, ok.p_acf)
    assert ok.ks_replicated.shape == (60,) and ok.lags.tolist() == list(range(1, 21))
    x = data.rr.mean() + data.rr.std() * fgn(1000, 0.9, rng=3)
    lrd = RRSeries.from_rr(np.maximum(np.round(x * 128) / 128, data.rr.min()), resolution=1 / 128)
    dep = predictive_goodness(_fake_fit(model, lrd, near), draws=60, rng=2)
    assert dep.p_acf < ALPHA and not dep.consistent
    far = LAM_T.copy()
    far[0] *= 4.0
    bad = predictive_goodness(_fake_fit(model, data, np.broadcast_to(far, near.shape)), rng=2)
    assert bad.p_ks < ALPHA and not bad.consistent


@pytest.mark.slow
def test_predictive_rule_false_alarm_rate():
    """The rule's false alarms on records simulated from a fitted model and refitted: 20
    records of 1000 intervals from ConstantRates at nsr001's daytime-window posterior medians
    (analyses/05), beat times rounded to 1/128 s as annotations are, each fitted (16 walkers,
    2 ensembles) and checked with 100 draws. The count is checks.goodness.FALSE_ALARM's
    figure (about 5 minutes on an idle 2-core machine)."""
    import warnings

    from cardiotone.checks.goodness import predictive_goodness
    from cardiotone.inference import ConvergenceWarning, fit

    model = ConstantRates()
    theta = np.array([5.388, 13.924, 13.720, 0.5417, 0.5712, 0.6011])
    alarms = []
    for k in range(20):
        data = model.simulate(theta, 1000, rng=1000 + k, resolution=1 / 128)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            f = fit(model, data, rng=k, nwalkers=16, chains=2, progress=False)
        alarms.append(not predictive_goodness(f, draws=100, rng=k).consistent)
    assert sum(alarms) <= 1, alarms  # measured: 0 of 20 (smallest p 0.23 KS, 0.10 ACF)
