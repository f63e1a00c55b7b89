"""Priors as data: defaults by name, overrides, fast log densities against scipy, the sampling
parametrisation (round trip and Jacobian against finite differences), support sampling."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats as st

from cardiotone import priors
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates
from cardiotone.records import RRSeries


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("lam_sym", "loguniform(0.01, 50)"),
        ("lam_int", "loguniform(0.01, 50)"),
        ("sym", "loguniform(0.01, 50)"),
        ("parasym", "loguniform(0.01, 50)"),
        ("T_vag", "uniform(0.2, 2.3)"),
        ("rrref_sym", "uniform(0.2, 2.3)"),
        ("kappa_int", "loguniform(0.5, 100000)"),
        ("alpha_sym", "loguniform(1.1, 1000)"),
        ("beta_vag", "loguniform(0.5, 50)"),
        ("amp_vag", "uniform(0, 1)"),
        ("freq_sym", "uniform(0.01, 0.49)"),
        ("phase_vag", "uniform(0, 6.28319)"),
    ],
)
def test_default_prior_by_name(name, text):
    assert priors.describe(priors.default_prior(name)) == text


def test_default_rate_prior_spans_heart_rate_scale():
    lo, hi = priors.default_prior("lam_vag").support()
    assert (lo, hi) == (0.01, 50)
    lo, hi = priors.default_prior("T_sym").support()
    assert lo == pytest.approx(0.2) and hi == pytest.approx(2.5)


def test_unknown_parameter_has_no_default():
    with pytest.raises(BadInput, match="no default prior for parameter 'tau_sym'"):
        priors.default_prior("tau_sym")


def test_resolve_overrides_by_name_and_rejects_unknown():
    model = ConstantRates()
    p = priors.resolve(model, {"T_sym": st.uniform(0.3, 0.4)})
    assert p.names == model.param_names
    assert p.describe()["T_sym"] == "uniform(0.3, 0.4)"
    assert p.describe()["T_int"] == "uniform(0.2, 2.3)"
    with pytest.raises(BadInput, match=r"\['lam_x'\].*not parameters"):
        priors.resolve(model, {"lam_x": st.uniform(0, 1)})
    with pytest.raises(BadInput, match="frozen continuous scipy.stats"):
        priors.resolve(model, {"T_sym": 0.5})
    with pytest.raises(BadInput, match="frozen continuous scipy.stats"):
        priors.resolve(model, {"lam_sym": st.poisson(3)})


def _mixed():
    """One prior of every parametrisation kind (and both log-density paths)."""
    names = ("a", "b", "c", "d", "e", "f")
    dists = (
        st.norm(1.0, 2.0),  # identity, scipy logpdf
        st.gamma(2.0, scale=0.5),  # log
        st.uniform(0.2, 2.3),  # logit of log (support spans a factor >= 10), closed form
        st.loguniform(0.01, 50),  # logit of log, closed form
        st.lognorm(0.5, scale=2.0),  # log, scipy logpdf
        st.truncnorm(-1.0, 2.0, loc=1.0, scale=0.5),  # logit, scipy logpdf
    )
    return priors.Priors(names, dists)


def test_logpdf_equals_scipy_inside_and_outside(rng):
    p = _mixed()
    x = p.sample(500, rng)
    x[:50, 2] = 3.0  # outside the uniform
    x[50:100, 3] = 0.001  # outside the log-uniform
    want = sum(d.logpdf(x[:, j]) for j, d in enumerate(p.dists))
    got = p.logpdf(x)
    assert np.array_equal(np.isfinite(got), np.isfinite(want))
    ok = np.isfinite(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-12, atol=1e-12)


def test_transform_round_trip_and_jacobian(rng):
    p = _mixed()
    x = p.sample(200, rng)
    z = p.to_unconstrained(x)
    assert np.all(np.isfinite(z))
    back, logj = p.from_unconstrained(z)
    np.testing.assert_allclose(back, x, rtol=1e-10)
    # log |dx/dz| against central differences, parameter by parameter
    h = 1e-6
    fd = np.zeros(len(x))
    for j in range(len(p)):
        e = np.zeros(len(p))
        e[j] = h
        dx = p.from_unconstrained(z + e)[0] - p.from_unconstrained(z - e)[0]
        fd += np.log(np.abs(dx[:, j]))
        fd -= np.log(2 * h)
    np.testing.assert_allclose(logj, fd, atol=1e-5)
    assert p.kinds == ("identity", "log", "logit_log", "logit_log", "log", "logit")


def test_json_round_trip(rng):
    p = _mixed()
    q = priors.Priors.from_json(p.to_json())
    assert q.names == p.names and q.describe() == p.describe()
    x = p.sample(20, rng)
    np.testing.assert_array_equal(q.logpdf(x), p.logpdf(x))


def test_draw_in_support_and_no_mass():
    model = ConstantRates(likelihood="density")
    data = RRSeries.from_rr(np.linspace(0.5, 1.0, 50))
    p = priors.resolve(model)
    x = priors.draw_in_support(model, p, data, 300, np.random.default_rng(1))
    assert x.shape == (300, 6)
    assert np.all(model.support(x, data))
    assert np.all(x[:, 3] <= 0.5)
    p_bad = priors.resolve(model, {"T_sym": st.uniform(0.9, 0.1)})
    with pytest.raises(BadInput, match="no mass inside the support"):
        priors.draw_in_support(model, p_bad, data, 10, np.random.default_rng(1), tries=2)


def test_box_logpdf_of_uniform_priors_reaching_below_zero():
    """Uniform priors over negative values (HistoryRates' a_j, IG-AR's theta) take the fast
    box route and agree with scipy's logpdf there (a log of x must not enter)."""
    from cardiotone.models import HistoryRates

    pri = priors.resolve(HistoryRates(order=2, thresholds="fixed"))
    assert pri._others == ()  # every prior on the vectorised route
    x = np.array([[1, 2, 3, 0.3, 0.4, 0.5, -1.5, 0.5], [1, 2, 3, 0.3, 0.4, 0.5, -3.5, 0.5]])
    ref = sum(d.logpdf(x[:, j]) for j, d in enumerate(pri.dists))
    np.testing.assert_allclose(pri.logpdf(x), ref, rtol=1e-12)
