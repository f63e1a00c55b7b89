"""ConstantRates (Case I): likelihood fast paths vs direct evaluation, support, the RR law vs
quadrature and vs simulation, PIT, moments."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, stats

from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates
from cardiotone.records import RRSeries

KINDS = ("fixed", "inverse_gaussian", "pareto")
D128 = 1.0 / 128


def random_theta(kind: str, rng, size=()) -> np.ndarray:
    """Random admissible theta rows for a threshold kind (rates 0.5-8 /s, T 0.3-0.9 s)."""
    lam = rng.uniform(0.5, 8.0, size=(*size, 3))
    t1 = rng.uniform(0.3, 0.5, size=size)
    t2 = t1 + rng.uniform(0.05, 0.2, size=size)
    t3 = t2 + rng.uniform(0.05, 0.2, size=size)
    cols = [lam, np.stack([t1, t2, t3], axis=-1)]
    if kind == "inverse_gaussian":
        cols.append(rng.uniform(2.0, 400.0, size=(*size, 3)))
    elif kind == "pareto":
        cols.append(rng.uniform(2.5, 12.0, size=(*size, 3)))
    return np.concatenate(cols, axis=-1)


THETA = {
    "fixed": np.array([3.0, 5.0, 2.0, 0.5, 0.65, 0.8]),
    "inverse_gaussian": np.array([3.0, 5.0, 2.0, 0.5, 0.65, 0.8, 150.0, 200.0, 250.0]),
    "pareto": np.array([3.0, 5.0, 2.0, 0.5, 0.65, 0.8, 6.0, 8.0, 10.0]),
}


@pytest.fixture(scope="module")
def sims():
    """1e5 intervals per kind (de-pooled, exact) and a 128 Hz quantised copy."""
    out = {}
    for j, kind in enumerate(KINDS):
        m = ConstantRates(kind, "density")
        out[kind] = (
            m.simulate(THETA[kind], 100_000, rng=100 + j),
            m.simulate(THETA[kind], 100_000, rng=200 + j, resolution=D128),
        )
    return out


def near_theta(kind, data, rng, size):
    """Rows near THETA with T_sym kept below min RR (so they are in the support)."""
    th = THETA[kind] * np.exp(rng.normal(0.0, 0.05, size=(*size, THETA[kind].size)))
    th[..., 3] = np.minimum(th[..., 3], data.rr.min() - 1e-3)
    th[..., 4] = np.maximum(th[..., 4], th[..., 3] + 0.01)
    th[..., 5] = np.maximum(th[..., 5], th[..., 4] + 0.01)
    return th


# ----------------------------------------------------------------- parameters and support
def test_param_names():
    assert ConstantRates().param_names == (
        "lam_sym",
        "lam_int",
        "lam_vag",
        "T_sym",
        "T_int",
        "T_vag",
    )
    assert ConstantRates("inverse_gaussian").param_names[6:] == (
        "kappa_sym",
        "kappa_int",
        "kappa_vag",
    )
    assert ConstantRates("pareto").param_names[6:] == ("alpha_sym", "alpha_int", "alpha_vag")
    assert ConstantRates("pareto", "density").config() == {
        "name": "constant_pareto_density",
        "thresholds": "pareto",
        "likelihood": "density",
    }


def test_bad_options_and_theta():
    with pytest.raises(BadInput, match="thresholds"):
        ConstantRates("gamma")
    with pytest.raises(BadInput, match="likelihood"):
        ConstantRates(likelihood="exact")
    m = ConstantRates()
    data = RRSeries.from_rr([0.8, 0.9, 1.0])
    with pytest.raises(ValueError, match="T_int"):
        m.log_likelihood([1, 1, 1, 0.5, np.nan, 0.7], data)
    with pytest.raises(ValueError, match="length 6"):
        m.log_likelihood([1, 1, 1, 0.5, 0.6], data)
    with pytest.raises(BadInput, match="method"):
        m.log_likelihood(THETA["fixed"], data, method="slow")
    with pytest.raises(BadInput, match="RRSeries"):
        m.log_likelihood(THETA["fixed"], np.array([0.8, 0.9]))


@pytest.mark.parametrize("likelihood", ["density", "censored"])
def test_off_support_is_minus_inf(likelihood):
    m = ConstantRates("fixed", likelihood)
    data = RRSeries.from_rr([0.6, 0.7, 0.9, 1.2], resolution=D128)
    good = [1.0, 2.0, 3.0, 0.5, 0.6, 0.7]
    bad = [
        [-1.0, 2.0, 3.0, 0.5, 0.6, 0.7],  # negative rate
        [0.0, 0.0, 0.0, 0.5, 0.6, 0.7],  # all rates zero
        [1.0, 2.0, 3.0, 0.5, 0.7, 0.6],  # thresholds not increasing
        [1.0, 2.0, 3.0, 0.0, 0.6, 0.7],  # T_sym not > 0
        [1.0, np.inf, 3.0, 0.5, 0.6, 0.7],  # infinite rate
        [1.0, 2.0, 3.0, 0.65, 0.7, 0.8],  # T_sym above min RR (and above its bin)
    ]
    ll = m.log_likelihood(np.array([good, *bad]), data)
    assert np.isfinite(ll[0])
    assert np.all(ll[1:] == -np.inf)
    assert m.support(np.array([good, *bad]), data).tolist() == [True] + [False] * len(bad)
    for row in bad:  # one row at a time (the scalar fast path of Eq. 16)
        assert m.log_likelihood(row, data) == -np.inf
        assert m.log_likelihood(row, data, method="direct") == -np.inf
    pw = m.log_likelihood(np.array([good, *bad]), data, pointwise=True)
    assert pw.shape == (7, 4) and np.all(pw[1:] == -np.inf)


def test_zero_rates_allowed():
    """Denervation: a rate of exactly 0 is inside the support and fast == direct."""
    rng = np.random.default_rng(5)
    m = ConstantRates("fixed", "density")
    data = m.simulate([0.0, 4.0, 3.0, 0.5, 0.6, 0.7], 2000, rng=rng)
    theta = np.array([[0.0, 4.0, 3.0, 0.5, 0.6, 0.7], [2.0, 4.0, 0.0, 0.5, 0.6, 0.7]])
    for lik in ("density", "censored"):
        mm = ConstantRates("fixed", lik)
        fast = mm.log_likelihood(theta, data)
        np.testing.assert_allclose(fast, mm.log_likelihood(theta, data, method="direct"))
        assert np.isfinite(fast[0])
    # T_sym = min RR exactly is allowed under density; with lam_sym = 0 and an RR in
    # [T_sym, T_int) the likelihood is 0.
    t_min = data.rr.min()
    th = [0.0, 4.0, 3.0, t_min, t_min + 0.2, t_min + 0.3]
    assert m.log_likelihood(th, data) == -np.inf
    assert m.log_likelihood(th, data, method="direct") == -np.inf


def test_censored_falls_back_without_resolution():
    data = RRSeries.from_rr(np.linspace(0.6, 1.0, 50))
    cens, dens = ConstantRates("fixed", "censored"), ConstantRates("fixed", "density")
    choice = cens.likelihood_for(data)
    assert choice.likelihood == "density" and "resolution is unknown" in choice.reason
    th = THETA["fixed"]
    assert cens.log_likelihood(th, data) == dens.log_likelihood(th, data)
    assert cens.likelihood_for(RRSeries.from_rr([0.7], fs=128.0)).likelihood == "censored"


# ----------------------------------------------------------------- fast paths vs direct
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("likelihood", ["density", "censored"])
def test_fast_equals_direct_simulated(kind, likelihood, sims, rng):
    m = ConstantRates(kind, likelihood)
    data = sims[kind][1]
    if kind != "fixed":  # direct quadrature per interval is slow: 5000 intervals here
        data = data.window(0, beats=5000)
    th = near_theta(kind, data, rng, (2, 4))
    fast = m.log_likelihood(th, data)
    direct = m.log_likelihood(th, data, method="direct")
    assert fast.shape == (2, 4) and np.all(np.isfinite(fast))
    np.testing.assert_allclose(fast, direct, rtol=1e-9)
    pw = m.log_likelihood(th, data, pointwise=True)
    assert pw.shape == (2, 4, len(data))
    np.testing.assert_allclose(pw, m.log_likelihood(th, data, pointwise=True, method="direct"))
    np.testing.assert_allclose(pw.sum(axis=-1), direct, rtol=1e-12)
    for row, want in zip(th[0], direct[0], strict=True):  # single rows
        assert m.log_likelihood(row, data) == pytest.approx(want, rel=1e-9)


def test_eq16_fast_on_unquantised_data(sims, rng):
    """The [26] sufficient-statistic path on continuous data (every value distinct)."""
    m = ConstantRates("fixed", "density")
    data = sims["fixed"][0]
    th = near_theta("fixed", data, rng, (16,))
    np.testing.assert_allclose(
        m.log_likelihood(th, data), m.log_likelihood(th, data, method="direct"), rtol=1e-9
    )


def test_dict_theta_broadcasts(sims):
    m = ConstantRates("fixed", "density")
    data = sims["fixed"][1]
    d = dict(zip(m.param_names, THETA["fixed"], strict=True))
    d["lam_sym"] = np.array([2.0, 3.0, 4.0])
    ll = m.log_likelihood(d, data)
    assert ll.shape == (3,)
    assert ll[1] == pytest.approx(m.log_likelihood(THETA["fixed"], data), rel=1e-12)


# ----------------------------------------------------------------- the RR law
@pytest.mark.parametrize("kind", KINDS)
def test_pdf_integrates_to_one_and_cdf_is_its_integral(kind):
    rng = np.random.default_rng(11)
    m = ConstantRates(kind, "density")
    for th in random_theta(kind, rng, (4,)):
        T1 = th[3]
        breaks = list(th[3:6])
        total = integrate.quad(lambda r, th=th: m.pdf(r, th), 0.0, 60.0, points=breaks, limit=400)
        total = total[0] + integrate.quad(lambda r, th=th: m.pdf(r, th), 60.0, np.inf)[0]
        assert total == pytest.approx(1.0, abs=1e-8)
        for r in (T1 + 0.05, th[4] + 0.01, th[5] + 0.3):
            part, _ = integrate.quad(
                lambda x, th=th: m.pdf(x, th),
                0.0,
                r,
                points=[b for b in breaks if b < r],
                limit=400,
            )
            assert m.cdf(r, th) == pytest.approx(part, abs=1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_simulation_matches_cdf_and_moments(kind, sims):
    m = ConstantRates(kind, "density")
    rr = sims[kind][0].rr
    th = THETA[kind]
    ks = stats.kstest(rr, lambda r: m.cdf(r, th))
    assert ks.pvalue > 0.01, ks
    n = rr.size
    mean, var = m.mean_rr(th), m.var_rr(th)
    assert abs(rr.mean() - mean) < 4 * np.sqrt(var / n)
    # Var of the sample variance ~ (mu4 - var^2)/n; 5% is > 4 SE at these sizes and shapes
    assert rr.var() == pytest.approx(var, rel=0.05)


@pytest.mark.parametrize("kind", KINDS)
def test_pooled_and_depooled_equal_in_law(kind):
    m = ConstantRates(kind, "density")
    a = m.simulate(THETA[kind], 50_000, rng=1, generator="depooled").rr
    b = m.simulate(THETA[kind], 50_000, rng=2, generator="pooled").rr
    assert stats.ks_2samp(a, b).pvalue > 0.01


def test_simulate_batch_and_errors():
    m = ConstantRates("fixed", "density")
    th = np.stack([THETA["fixed"], THETA["fixed"] * [2, 1, 1, 1, 1, 1]])
    out = m.simulate(th, 10, rng=0)
    assert isinstance(out, list) and len(out) == 2 and all(len(s) == 10 for s in out)
    with pytest.raises(BadInput, match="off the support"):
        m.simulate([1, 1, 1, 0.7, 0.6, 0.8], 10)
    with pytest.raises(BadInput, match="generator"):
        m.simulate(THETA["fixed"], 10, generator="merged")
    a = m.simulate(THETA["fixed"], 100, rng=3, resolution=D128)
    assert np.allclose(a.rr / D128, np.rint(a.rr / D128)) and a.resolution == D128
    assert np.array_equal(
        m.simulate(THETA["fixed"], 100, rng=3).rr, m.simulate(THETA["fixed"], 100, rng=3).rr
    )


@pytest.mark.parametrize("kind", KINDS)
def test_pit_is_uniform(kind, sims):
    m = ConstantRates(kind, "censored")
    exact, quantised = sims[kind]
    for data in (exact.window(0, beats=20_000), quantised.window(0, beats=20_000)):
        u = m.pit(THETA[kind], data, rng=7)
        assert u.shape == (len(data),)
        assert stats.kstest(u, "uniform").pvalue > 0.01


def test_pit_batch_shape(sims):
    m = ConstantRates("fixed")
    data = sims["fixed"][1]
    th = np.stack([THETA["fixed"]] * 3)
    assert m.pit(th, data, rng=0).shape == (3, len(data))


@pytest.mark.parametrize("kind", KINDS)
def test_origin_probabilities(kind, sims):
    m = ConstantRates(kind, "density")
    data = sims[kind][0].window(0, beats=20_000)
    w = m.origin_probabilities(THETA[kind], data)
    assert w.shape == (len(data), 3)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-12)
    # averaged over the data, the posterior origin probabilities estimate P_i = lam_i/Lam [21]
    lam = THETA[kind][:3]
    np.testing.assert_allclose(w.mean(axis=0), lam / lam.sum(), atol=0.01)


def test_derived_and_moments_fixed():
    m = ConstantRates("fixed")
    th = THETA["fixed"]
    d = m.derived(th)
    lam, T = th[:3], th[3:6]
    assert d["mean_rr"] == pytest.approx((1 + lam @ T) / lam.sum())  # [30]
    assert d["mean_hr"] == pytest.approx(60 / d["mean_rr"])
    assert [d[f"P_{c}"] for c in ("sym", "int", "vag")] == pytest.approx(lam / lam.sum())
    assert np.isnan(m.mean_rr([1, 1, 1, 0.7, 0.6, 0.8]))


def test_pareto_infinite_moments():
    m = ConstantRates("pareto")
    th = THETA["pareto"].copy()
    th[6] = 1.5
    assert np.isfinite(m.mean_rr(th)) and m.var_rr(th) == np.inf
    th[6] = 0.9
    assert m.mean_rr(th) == np.inf


# ----------------------------------------------------------------- invariants (hypothesis)
_rr = st.lists(st.integers(70, 160), min_size=1, max_size=40).map(
    lambda k: np.asarray(k, dtype=float) * D128
)


@settings(max_examples=30, deadline=None)
@given(rr=_rr, perm_seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(KINDS))
def test_order_invariance(rr, perm_seed, kind):
    th = THETA[kind].copy()
    th[3] = min(th[3], rr.min() - 0.01)
    perm = np.random.default_rng(perm_seed).permutation(rr.size)
    for lik in ("density", "censored"):
        m = ConstantRates(kind, lik)
        a = m.log_likelihood(th, RRSeries.from_rr(rr, resolution=D128))
        b = m.log_likelihood(th, RRSeries.from_rr(rr[perm], resolution=D128))
        assert a == pytest.approx(b, rel=1e-12, abs=1e-9)


@settings(max_examples=30, deadline=None)
@given(a=_rr, b=_rr, kind=st.sampled_from(KINDS))
def test_additivity_over_concatenation(a, b, kind):
    th = THETA[kind].copy()
    th[3] = min(th[3], a.min() - 0.01, b.min() - 0.01)
    for lik in ("density", "censored"):
        m = ConstantRates(kind, lik)

        def ll(x, m=m):
            return m.log_likelihood(th, RRSeries.from_rr(x, resolution=D128))

        assert ll(np.concatenate([a, b])) == pytest.approx(ll(a) + ll(b), rel=1e-12, abs=1e-9)


# ----------------------------------------------------------------- the real record
def _check_nsr001(data, kind, n_rows):
    rng = np.random.default_rng(3)
    t_min = data.rr.min()
    th = random_theta(kind, rng, (n_rows,))
    th[:, 3] = np.minimum(th[:, 3], t_min - 1e-3)
    th[:, 4] = np.maximum(th[:, 4], th[:, 3] + 0.05)
    th[:, 5] = np.maximum(th[:, 5], th[:, 4] + 0.05)
    for lik in ("density", "censored"):
        m = ConstantRates(kind, lik)
        assert m.likelihood_for(data).likelihood == lik
        fast = m.log_likelihood(th, data)
        assert np.all(np.isfinite(fast)), (kind, lik)
        np.testing.assert_allclose(fast, m.log_likelihood(th, data, method="direct"), rtol=1e-9)


def test_fast_equals_direct_on_nsr001(nsr001):
    """Fixed thresholds on the whole record (~106k intervals, 128 Hz); random thresholds on its
    first 10,000 intervals (the whole record for them is the slow test below)."""
    data = nsr001
    assert len(data) > 100_000
    _check_nsr001(data, "fixed", 16)
    for kind in ("inverse_gaussian", "pareto"):
        _check_nsr001(data.window(0, beats=10_000), kind, 1)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["inverse_gaussian", "pareto"])
def test_fast_equals_direct_on_whole_nsr001_random_thresholds(nsr001, kind):
    _check_nsr001(nsr001, kind, 2)


@pytest.mark.parametrize("kind", KINDS)
def test_pdf_cdf_shapes_and_off_support(kind):
    m = ConstantRates(kind)
    th = np.stack([THETA[kind], THETA[kind]])
    th[1, 3] = th[1, 5] + 0.1  # thresholds not increasing
    r = np.linspace(0.3, 2.0, 5)
    for f in (m.pdf, m.cdf, m.logpdf):
        out = f(r, th)
        assert out.shape == (2, 5)
        assert not np.any(np.isnan(out[0])) and np.all(np.isnan(out[1]))
    assert m.pdf(0.1, THETA[kind]) < 1e-200 and m.cdf(0.1, THETA[kind]) < 1e-200  # IG: > 0
    assert m.cdf(np.array([[0.6], [50.0]]), THETA[kind]).shape == (2, 1)
