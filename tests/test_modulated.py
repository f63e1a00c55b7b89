"""Case II (ModulatedRates): exact integrated intensity, quadrature CDF, thinning."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from cardiotone.checks.goodness import autocorrelation, ks_test
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates
from cardiotone.models.modulated import ModulatedRates
from cardiotone.records import RRSeries


def _polar(**kw):
    """The polar form (amp_*, phase_*), in which TH and TH_STRONG are written."""
    return ModulatedRates(phase="polar", **kw)


TH = np.array([4.0, 1.5, 6.0, 0.3, 0.45, 0.6, 0.5, 1.0, 0.8, 4.3])
TH_STRONG = np.array([12.0, 1.0, 15.0, 0.3, 0.45, 0.6, 1.0, 0.0, 0.9, 2.5])


def _one(r, t0):
    return RRSeries.from_rr(np.array([r]), t0=t0)


@pytest.mark.parametrize("theta", [TH, TH_STRONG])
@pytest.mark.parametrize("t0", [13.3, 86_000.7])
def test_density_integrates_to_one_and_cdf_is_its_integral(theta, t0):
    m = _polar(likelihood="density")

    def pdf(r):
        return float(np.exp(m.log_likelihood(theta, _one(r, t0))))

    def integral(x):
        edges = [e for e in (0.3, 0.45, 0.6) if e < x] + [x]
        return sum(
            integrate.quad(pdf, a, b, epsabs=1e-14, epsrel=1e-13, limit=200)[0]
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        )

    total = integral(3.0) + integrate.quad(pdf, 3.0, np.inf, epsabs=1e-14)[0]
    assert total == pytest.approx(1.0, abs=1e-10)
    for x in (0.4, 0.52, 0.71, 1.3):
        assert float(m.cdf(theta, _one(x, t0))[0]) == pytest.approx(integral(x), abs=1e-10)


def test_integrated_intensity_against_quadrature(rng):
    m = _polar()
    coef = m._coef(m.full(TH_STRONG[None, :]))
    t0 = np.array([5.0, 1234.5])
    u = rng.uniform(0, 1.5, (1, 2, 3))
    big = m._Lambda(coef, t0, u)
    for j in range(2):
        for i in range(3):

            def rate(s, j=j):
                return m._own_rate(coef, np.array([t0[j]]), np.full((1, 1, 3), s))[0, 0].sum()

            ref = integrate.quad(rate, 0, u[0, j, i], epsabs=1e-13)[0]
            assert big[0, j, i] == pytest.approx(ref, rel=1e-11)


def test_censored_bin_is_cdf_difference():
    m = _polar(likelihood="censored")
    d = RRSeries.from_rr(np.array([0.43, 0.61, 0.8, 0.302]), resolution=1 / 128, t0=7.0)
    ll = m.log_likelihood(TH, d, pointwise=True)
    t0 = d.times - d.rr
    for k in range(4):
        lo = m.cdf(TH, _one(d.rr[k] - 1 / 256, t0[k]))[0]
        hi = m.cdf(TH, _one(d.rr[k] + 1 / 256, t0[k]))[0]
        assert np.exp(ll[k]) == pytest.approx(hi - lo, rel=1e-9)


@pytest.mark.parametrize("lik", ["censored", "density"])
def test_no_modulation_is_constant_rates(lik, rng):
    rr = np.round((0.5 + rng.exponential(0.3, 500)) * 128) / 128
    data = RRSeries.from_rr(rr, fs=128, t0=3.0)
    m = _polar(likelihood=lik)
    th = TH.copy()
    th[[6, 8]] = 0.0  # amp_sym = amp_vag = 0
    ref = ConstantRates(likelihood=lik).log_likelihood(th[:6], data, pointwise=True)
    np.testing.assert_allclose(m.log_likelihood(th, data, pointwise=True), ref, rtol=1e-10)


@pytest.mark.parametrize("theta", [TH, TH_STRONG, [0.0, 1.5, 6.0, 0.3, 0.45, 0.6, 0, 0, 0.8, 1.0]])
def test_thinning_simulation_rescales_to_uniform(theta):
    m = _polar(likelihood="density")
    data = m.simulate(theta, 2000, rng=3, history=np.full(10, 0.8))
    assert data.times[0] - data.rr[0] == pytest.approx(8.0)
    u = m.pit(theta, data)
    assert ks_test(u).pvalue > 0.01
    acf = autocorrelation(u, lags=range(1, 11))
    assert np.all(np.abs(acf.acf) < 1.5 * acf.band)


def test_censored_pit_on_quantised_simulation():
    m = _polar()
    data = m.simulate(TH_STRONG, 2000, rng=4, resolution=1 / 128)
    assert ks_test(m.pit(TH_STRONG, data, rng=1)).pvalue > 0.01
    # the modulation is visible: rescaling under constant rates fails on the same data
    const = _polar(free=["lam_sym", "lam_int", "lam_vag", "T_sym", "T_int", "T_vag"])
    u = const.pit(TH_STRONG[:6], data, rng=1)
    acf = autocorrelation(u, lags=range(1, 11))
    assert ks_test(u).pvalue < 0.01 or acf.fraction_outside > 0.2


def test_vectorised_support_and_errors():
    m = _polar()
    data = m.simulate(TH, 100, rng=1, resolution=1 / 128)
    th = np.stack([TH, TH_STRONG, TH])
    th[2, 6] = 1.5  # amplitude > 1
    ll = m.log_likelihood(th, data)
    assert ll[2] == -np.inf and np.isfinite(ll[:2]).all()
    assert ll[1] == pytest.approx(float(m.log_likelihood(TH_STRONG, data)), rel=1e-12)
    assert len(m.simulate(th[:2], 5, rng=1)) == 2
    with pytest.raises(BadInput, match="support"):
        m.simulate(th[2], 5)
    with pytest.raises(BadInput, match="neither free"):
        _polar(free=["lam_sym"])
    assert m.config()["fixed"]["freq_vag"] == 0.25


@pytest.mark.parametrize("int_amp", [0.0, 0.4])
@pytest.mark.parametrize("lik", ["censored", "density"])
def test_compiled_kernel_equals_direct_trigonometry(lik, int_amp, rng):
    """The compiled kernel (frequencies shared by all rows) against the per-row sines,
    with bins above, straddling and below each threshold, and with none, some or all of the
    channels modulated (the kernel skips the trigonometry of an unmodulated channel)."""
    m = _polar(likelihood=lik, fixed={"amp_int": int_amp, "phase_int": 1.0})
    data = m.simulate(TH, 400, rng=5, resolution=1 / 128, history=np.full(50, 0.7))
    rows = np.tile(TH, (7, 1))
    rows[:, 3] = data.rr.min() - rng.uniform(0.0, 0.004, 7)  # T_sym at the shortest RR
    rows[:, 4:6] = np.sort(rng.choice(np.unique(data.rr)[2:-2], (7, 2), replace=False), 1)
    rows[:, 4:6] += rng.uniform(-1 / 256, 1 / 256, (7, 2))  # thresholds inside the data
    rows[:, [6, 8]] = rng.uniform(0, 1, (7, 2))
    rows[:, [7, 9]] = rng.uniform(0, 2 * np.pi, (7, 2))
    rows[0, 6] = rows[1, 8] = rows[2, 6] = rows[2, 8] = 0.0  # unmodulated channels
    fast = m.log_likelihood(rows, data, pointwise=True)
    direct = m.log_likelihood(rows, data, pointwise=True, method="direct")
    assert np.isfinite(fast).mean() > 0.9
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(direct))
    ok = np.isfinite(direct)
    np.testing.assert_allclose(fast[ok], direct[ok], rtol=1e-11, atol=1e-12)
    # free frequencies differ between rows: the direct route is taken
    fixed = {"amp_int": int_amp, "phase_int": 1.0}
    free = _polar(likelihood=lik, free=[*m.param_names, "freq_vag"], fixed=fixed)
    freqs = np.linspace(0.2, 0.3, 7)
    theta = dict(zip(m.param_names, rows.T, strict=True)) | {"freq_vag": freqs}
    ref = [_polar(likelihood=lik, fixed={"freq_vag": f} | fixed).log_likelihood(r, data)
           for r, f in zip(rows, freqs, strict=True)]  # fmt: skip
    np.testing.assert_allclose(free.log_likelihood(theta, data), ref, rtol=1e-11)


def test_rows_off_the_support_keep_the_compiled_kernel(monkeypatch):
    """A batch with rows off the support (their stand-in frequencies differ from the others')
    is still evaluated by the kernel, not the direct route (emcee and the mode search pass
    such batches: in a fit of nsr001's first 500 intervals 1371 of 20 886 calls went to the
    direct route, 58 of the 145 s spent in the likelihood)."""
    m = _polar()
    data = m.simulate(TH, 200, rng=3, resolution=1 / 128)
    rows = np.tile(TH, (4, 1))
    rows[1, 6] = 1.5  # amplitude > 1
    rows[3, 3] = -0.1  # T_sym < 0
    want = m.log_likelihood(rows, data, method="direct")

    def refuse(*args, **kwargs):
        raise AssertionError("the direct route was taken")

    monkeypatch.setattr(ModulatedRates, "_direct_terms", refuse)
    got = m.log_likelihood(rows, data)
    assert np.isneginf(got[[1, 3]]).all()
    np.testing.assert_allclose(got[[0, 2]], want[[0, 2]], rtol=1e-11)
    assert np.isneginf(m.log_likelihood(rows[[1, 3]], data)).all()


def test_cartesian_phase_is_the_same_law():
    polar = _polar()
    cart = ModulatedRates(phase="cartesian")
    assert cart.param_names[6:] == ("sin_sym", "cos_sym", "sin_vag", "cos_vag")
    a, phi = TH[[6, 8]], TH[[7, 9]]
    th = np.concatenate([TH[:6], np.column_stack([a * np.cos(phi), a * np.sin(phi)]).ravel()])
    data = polar.simulate(TH, 300, rng=2, resolution=1 / 128)
    assert float(cart.log_likelihood(th, data)) == pytest.approx(
        float(polar.log_likelihood(TH, data)), rel=1e-12
    )
    der = cart.derived(th)
    np.testing.assert_allclose([der["amp_sym"], der["phase_sym"]], TH[6:8], rtol=1e-12)
    np.testing.assert_allclose([der["amp_vag"], der["phase_vag"]], TH[8:10], rtol=1e-12)
    out = th.copy()
    out[6:8] = 0.8  # amplitude 1.13 > 1
    assert not cart.support(out) and cart.log_likelihood(out, data) == -np.inf
    assert cart.config()["phase"] == "cartesian" and polar.config()["phase"] == "polar"
    assert ModulatedRates().phase == "cartesian"
    with pytest.raises(BadInput, match="phase"):
        ModulatedRates(phase="circular")
