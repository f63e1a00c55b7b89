"""Posterior-predictive checks: storage in the DataTree, p-values, calibration on data simulated
from the model, and the constant model's failure on correlated data."""

from __future__ import annotations

from types import SimpleNamespace

import arviz as az
import numpy as np
import pytest
from scipy import stats

from cardiotone.checks.fractal import dfa_alpha1
from cardiotone.checks.hrv import sdnn
from cardiotone.checks.ppc import (
    PPC_STATISTICS,
    STATISTICS,
    posterior_predictive,
    ppc_statistics,
    statistic_values,
)
from cardiotone.errors import BadInput
from cardiotone.fgn import fgn
from cardiotone.models import ConstantRates
from cardiotone.records import RRSeries

THETA = np.array([5.0, 5.481, 2.159, 0.55, 0.63, 0.72])  # the paper's Appendix II example
RES = 1 / 128


def make_fit(model, data, draws):
    """A minimal stand-in for cardiotone.fit's Fit: model, data and a DataTree whose posterior
    group holds ``draws`` (chain, draw, ndim) of the model's parameters."""
    post = {p: draws[..., j] for j, p in enumerate(model.param_names)}
    tree = az.from_dict({"posterior": post, "observed_data": {"rr": np.asarray(data.rr)}})
    return SimpleNamespace(model=model, data=data, posterior=tree)


def near_truth(rng, chains=2, draws=100, scale=0.01):
    return THETA * (1 + scale * rng.standard_normal((chains, draws, THETA.size)))


def test_predictive_group_is_stored(rng):
    model = ConstantRates()
    data = model.simulate(THETA, 300, rng=rng, resolution=RES)
    fit = make_fit(model, data, near_truth(rng))
    rr = posterior_predictive(fit, draws=40, rng=1)
    assert rr.shape == (40, 300)
    group = fit.posterior["posterior_predictive"]
    assert group["rr"].shape == (1, 40, 300)
    assert group["rr"].dims[-1] == fit.posterior["observed_data"]["rr"].dims[-1]
    assert np.array_equal(group["rr"].values[0], rr)
    # quantised like the record, and drawn from the posterior's draws
    assert np.allclose(rr / RES, np.round(rr / RES))
    assert rr.min() >= THETA[3] * 0.95
    # deterministic for a seed; a second call replaces the group; n and draws > available
    assert np.array_equal(posterior_predictive(fit, draws=40, rng=1), rr)
    assert posterior_predictive(fit, draws=1000, n=50, rng=2).shape == (200, 50)
    assert fit.posterior["posterior_predictive"]["rr"].shape == (1, 200, 50)


def test_history_is_passed_to_the_model(rng):
    seen = {}

    class Recording(ConstantRates):
        def simulate(self, theta, n, *, rng=None, history=None):
            seen["history"], seen["n"], seen["rows"] = history, n, np.shape(theta)[0]
            return super().simulate(theta, n, rng=rng)

    model = Recording()
    data = model.simulate(THETA, 120, rng=rng)
    posterior_predictive(make_fit(model, data, near_truth(rng)), draws=7, rng=rng)
    assert seen["history"] is data and seen["n"] == 120 and seen["rows"] == 7


def test_table_matches_direct_counting(rng):
    model = ConstantRates()
    data = model.simulate(THETA, 500, rng=rng, resolution=RES)
    fit = make_fit(model, data, near_truth(rng))
    rr = posterior_predictive(fit, draws=150, rng=rng)
    table = ppc_statistics(fit, stats=("mean", "sdnn", "pnn50"))
    assert list(table.index) == ["mean", "sdnn", "pnn50"]
    for name, func in [("mean", lambda x: float(np.mean(x))), ("sdnn", lambda x: float(sdnn(x)))]:
        obs = func(data.rr)
        rep = np.array([func(x) for x in rr])
        row = table.loc[name]
        assert row["observed"] == pytest.approx(obs)
        assert row["predictive_mean"] == pytest.approx(rep.mean())
        assert row["q03"] == pytest.approx(np.quantile(rep, 0.03))
        assert row["q97"] == pytest.approx(np.quantile(rep, 0.97))
        greater = sum(1.0 for r in rep if r > obs) + 0.5 * sum(1.0 for r in rep if r == obs)
        assert row["p_greater"] == pytest.approx(greater / rep.size)
        assert row["p_value"] == pytest.approx(min(1, 2 * min(greater, rep.size - greater) / 150))
        assert row["draws"] == 150


def test_data_from_the_model_give_non_extreme_p_values():
    """Ten records simulated from the model at the truth, posterior near the truth: the 60
    p-values (6 statistics) look uniform (with 100 draws an exchangeable observed value still
    falls outside every predictive value with probability 2/101, so single p = 0 can occur)."""
    model = ConstantRates()
    gen = np.random.default_rng(11)
    p = []
    for _ in range(10):
        data = model.simulate(THETA, 1000, rng=gen, resolution=RES)
        fit = make_fit(model, data, near_truth(gen, scale=0.005))
        p.append(ppc_statistics(fit, draws=100, rng=gen)["p_value"].to_numpy())
    p = np.array(p)
    assert p.shape == (10, len(PPC_STATISTICS))
    assert np.mean(p < 0.05) < 0.1
    assert 0.4 < p.mean() < 0.6
    assert stats.kstest(p.ravel(), "uniform").pvalue > 0.05


def test_correlated_record_is_not_reproduced_by_the_iid_model():
    """Long-range-correlated RR (fGn H = 0.9 with the sample mean and SD of an iid record from
    the model): the constant model matches the mean and SD but not the DFA exponents (p = 0)."""
    model = ConstantRates()
    gen = np.random.default_rng(5)
    iid = model.simulate(THETA, 1000, rng=gen)
    mean, sd = float(np.mean(iid.rr)), float(sdnn(iid.rr))
    z = fgn(1000, 0.9, rng=gen)
    corr = RRSeries.from_rr(mean + sd * (z - z.mean()) / z.std(ddof=1))
    fit = make_fit(model, corr, near_truth(gen))
    table = ppc_statistics(fit, draws=100, rng=gen)
    assert table.loc["dfa_alpha1", "p_value"] == 0.0
    assert table.loc["dfa_alpha2", "p_value"] == 0.0
    assert table.loc["dfa_alpha1", "observed"] > table.loc["dfa_alpha1", "q97"]
    assert table.loc["mean", "p_value"] > 0.05 and table.loc["sdnn", "p_value"] > 0.05


def test_statistic_values_registry(rng):
    x = 0.8 + 0.05 * rng.standard_normal((3, 400))
    vals = statistic_values(x, stats=sorted(STATISTICS))
    assert set(vals) == set(STATISTICS)
    assert all(v.shape == (3,) for v in vals.values())
    assert vals["dfa_alpha1"][1] == float(dfa_alpha1(x[1]))
    assert float(statistic_values(x[0], ["mean"])["mean"]) == pytest.approx(x[0].mean())


def test_bad_arguments(rng):
    model = ConstantRates()
    data = model.simulate(THETA, 100, rng=rng)
    fit = make_fit(model, data, near_truth(rng))
    with pytest.raises(BadInput, match="unknown statistic"):
        statistic_values(data.rr, ["hurst"])
    with pytest.raises(BadInput, match="draws"):
        posterior_predictive(fit, draws=0)
    with pytest.raises(BadInput, match="n="):
        posterior_predictive(fit, n=-3)
    with pytest.raises(BadInput, match="at least 65"):
        ppc_statistics(make_fit(model, data.window(0, 60), near_truth(rng)), draws=5)


def test_statistic_without_finite_predictive_values_is_not_computable(rng):
    """No finite predictive value (or a non-finite observed value) gives p = NaN, not 1.0 (as
    min(1.0, nan) did), and the report's verdict names the statistic not computable instead
    of calling it reproduced."""
    from cardiotone.checks.ppc import p_values
    from cardiotone.report import ppc_verdict

    assert all(np.isnan(p_values([np.nan, np.inf], 0.8)))
    assert all(np.isnan(p_values([0.7, 0.9], np.nan)))
    assert p_values([0.7, 0.9, np.nan], 0.8) == (0.5, 1.0)
    model = ConstantRates()
    data = model.simulate(THETA, 300, rng=rng, resolution=RES)
    table = ppc_statistics(make_fit(model, data, near_truth(rng)), ("mean", "sdnn"), rng=2)
    assert table["computable"].all()
    table.loc["sdnn", ["p_value", "computable"]] = [np.nan, False]
    verdict, ok = ppc_verdict(table)
    assert ok  # mean is reproduced; sdnn, not computable, is no failure and no success
    assert verdict.startswith("Each computable") and "Not computable (" in verdict
    verdict, ok = ppc_verdict(table.loc[["sdnn"]])
    assert not ok and "typical" not in verdict and "sdnn" in verdict


def test_stored_group_of_another_length_or_size_is_refused(rng):
    """After posterior_predictive(fit, n=50), ppc_statistics does not judge the whole record by
    50-interval replicates; nor does it use 40 series when 100 were asked for."""
    model = ConstantRates()
    data = model.simulate(THETA, 300, rng=rng, resolution=RES)
    fit = make_fit(model, data, near_truth(rng))
    posterior_predictive(fit, draws=40, n=50, rng=1)
    with pytest.raises(BadInput, match="40 series of 50 intervals, but the record has 300"):
        ppc_statistics(fit)
    posterior_predictive(fit, draws=40, rng=1)
    assert ppc_statistics(fit)["draws"].min() == 40  # a matching group is used
    with pytest.raises(BadInput, match="draws=100 were asked for"):
        ppc_statistics(fit, draws=100)
