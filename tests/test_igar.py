"""InverseGaussianAR (Barbieri et al. 2005): against scipy's inverse Gaussian, simulation and
the reference implementation `pointprocess`."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize, stats

from cardiotone.checks.goodness import autocorrelation, ks_test
from cardiotone.errors import BadInput
from cardiotone.models import InverseGaussianAR

TH = np.array([0.12, 0.6, 0.25, 1500.0])  # theta0, theta_1, theta_2, kappa: mean RR 0.8 s


def _ig(mu, kappa):
    """scipy's IG(mean mu, shape kappa): invgauss(mu / kappa, scale=kappa)."""
    return stats.invgauss(mu / kappa, scale=kappa)


def _series(rng, n=500, resolution=1 / 128):
    m = InverseGaussianAR(order=2)
    return m.simulate(TH, n, rng=rng, resolution=resolution)


def test_names_support_and_bad_input(rng):
    m = InverseGaussianAR(order=3)
    assert m.param_names == ("theta0", "theta_1", "theta_2", "theta_3", "kappa")
    assert m.config() == {"name": "igar3", "order": 3, "likelihood": "censored"}
    for bad in (0, 31):
        with pytest.raises(BadInput):
            InverseGaussianAR(order=bad)
    data = _series(rng, 100)
    m2 = InverseGaussianAR(order=2)
    assert m2.support(TH, data)
    assert not m2.support([0.1, 1.2, 0.1, 100.0])  # unstable AR
    assert not m2.support([0.1, 0.5, 0.2, -1.0])  # kappa <= 0
    assert not m2.support([-2.0, 0.5, 0.2, 100.0], data)  # mu_k < 0
    assert m2.log_likelihood([-2.0, 0.5, 0.2, 100.0], data) == -np.inf
    with pytest.raises(BadInput, match="at least 12"):
        m2.log_likelihood(TH, data.window(0, 11))


@pytest.mark.parametrize("likelihood", ["density", "censored"])
def test_terms_are_scipy_inverse_gaussian(rng, likelihood):
    data = _series(rng, 200)
    m = InverseGaussianAR(order=2, likelihood=likelihood)
    pw = m.log_likelihood(TH, data, pointwise=True)
    r = data.rr
    mu = TH[0] + TH[1] * r[1:-1] + TH[2] * r[:-2]
    law = _ig(mu, TH[3])
    h = 0.5 / 128
    ref = (
        law.logpdf(r[2:])
        if likelihood == "density"
        else np.log(law.cdf(r[2:] + h) - law.cdf(r[2:] - h))
    )
    np.testing.assert_allclose(pw, ref, rtol=1e-9)


@pytest.mark.parametrize("likelihood", ["density", "censored"])
def test_compiled_kernel_equals_numpy_route(rng, likelihood):
    """Rows over a wide range of kappa (tails of the bins included) and some with mu_k <= 0."""
    data = _series(rng, 300)
    m = InverseGaussianAR(order=2, likelihood=likelihood)
    rows = np.tile(TH, (64, 1))
    rows[:, 3] = np.exp(rng.uniform(np.log(5.0), np.log(1e5), 64))
    rows[:, 0] += rng.normal(0, 0.03, 64)
    rows[:4, 0] = -0.7  # mu_k <= 0 somewhere: -inf
    fast = m.log_likelihood(rows, data, pointwise=True)
    direct = m.log_likelihood(rows, data, pointwise=True, method="direct")
    assert np.array_equal(np.isfinite(fast), np.isfinite(direct))
    assert np.isinf(fast[:4]).any() and np.isfinite(fast[4:]).all()
    ok = np.isfinite(fast)
    np.testing.assert_allclose(fast[ok], direct[ok], rtol=1e-11, atol=1e-11)


def test_simulation_rescales_to_uniform():
    m = InverseGaussianAR(order=2)
    data = m.simulate(TH, 2000, rng=4, resolution=1 / 128)
    assert np.corrcoef(data.rr[1:], data.rr[:-1])[0, 1] > 0.3
    u = m.pit(TH, data, rng=2)
    assert ks_test(u).pvalue > 0.01
    acf = autocorrelation(u, lags=[1, 2, 3])
    assert np.all(np.abs(acf.acf) < acf.band)
    wrong = TH.copy()
    wrong[3] *= 3  # too narrow a law: the PIT must see it
    assert ks_test(m.pit(wrong, data, rng=2)).pvalue < 1e-3


def _mle(model, data, start):
    def nll(x):
        v = model.log_likelihood(x, data)
        return -v if np.isfinite(v) else 1e300

    scale = np.r_[np.ones(start.size - 1), start[-1]]
    res = optimize.minimize(lambda z: nll(z * scale), start / scale, method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-10, "maxiter": 40000,
                                     "maxfev": 40000})  # fmt: skip
    return res.x * scale, -res.fun


def test_density_mle_equals_pointprocess():
    """On a window without gaps, the density MLE equals pointprocess's single regression
    (no right censoring, alpha 0, theta0 on) to optimiser tolerance."""
    pointprocess = pytest.importorskip("pointprocess")
    from cardiotone import load_record

    data = load_record("nsr001", download=False).window(start=5000, beats=300)
    assert data.contiguous[1:].all()
    events = np.concatenate([[data.times[0] - data.rr[0]], data.times])
    ref = pointprocess.compute_single_regression(
        events, 3, True, False, 0.0, pointprocess.Distributions.InverseGaussian, 10000
    )
    assert ref.converged
    model = InverseGaussianAR(order=3, likelihood="density")
    theta_pp = np.r_[ref.theta0, ref.thetap, ref.kappa]
    start = theta_pp * np.r_[1.02, 0.98, 1.03, 0.97, 1.1]
    theta, ll = _mle(model, data, start)
    assert ll >= model.log_likelihood(theta_pp, data) - 1e-6
    np.testing.assert_allclose(theta[:-1], theta_pp[:-1], atol=2e-4)
    assert theta[-1] == pytest.approx(theta_pp[-1], rel=1e-3)


@pytest.mark.slow
def test_posterior_holds_the_pointprocess_estimate():
    """The fitted posterior (density likelihood) holds pointprocess's MLE in its 94% HDIs."""
    pointprocess = pytest.importorskip("pointprocess")
    import cardiotone

    data = cardiotone.load_record("nsr001", download=False).window(start=5000, beats=300)
    events = np.concatenate([[data.times[0] - data.rr[0]], data.times])
    ref = pointprocess.compute_single_regression(
        events, 3, True, False, 0.0, pointprocess.Distributions.InverseGaussian, 10000
    )
    f = cardiotone.fit(InverseGaussianAR(order=3, likelihood="density"), data, rng=1,
                       progress=False)  # fmt: skip
    assert f.convergence.converged
    table = f.summary()
    for name, value in zip(f.model.param_names, np.r_[ref.theta0, ref.thetap, ref.kappa],
                           strict=True):  # fmt: skip
        assert table.loc[name, "hdi94_lb"] <= value <= table.loc[name, "hdi94_ub"], name
