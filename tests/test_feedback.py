"""Case III (FeedbackRates): likelihood against independent routes and against simulation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from cardiotone.checks.goodness import autocorrelation, ks_test
from cardiotone.errors import BadInput, TooFewIntervals
from cardiotone.models import ConstantRates, _eq16, _pieces, thresholds
from cardiotone.models.feedback import FeedbackRates, delay_grid, sigmoid_sym, sigmoid_vag
from cardiotone.models.thresholds import ig_logpdf
from cardiotone.records import RRSeries

TH = np.array([5.0, 1.5, 10.0, 0.30, 0.45, 0.60])  # sym, lam_int, parasym, T_sym, T_int, T_vag


def _sim(model, theta, n, seed, burn=200, resolution=None):
    rr = model.simulate_array(theta, n + burn, rng=seed)[..., burn:]
    if resolution is not None:
        rr = np.round(rr / resolution) * resolution
    return RRSeries.from_rr(rr, resolution=resolution)


def test_sigmoids_match_the_paper():
    x = np.array([0.4, 0.58125, 0.9])
    assert np.allclose(sigmoid_sym(x), 1 / (1 + (x / 0.58125) ** -7.0))
    assert np.allclose(sigmoid_vag(x), 1 / (1 + (x / 0.58125) ** 7.0))
    assert sigmoid_sym(0.58125) == pytest.approx(0.5)


def test_parameters_free_fixed_and_config():
    m = FeedbackRates()
    assert m.param_names == ("sym", "lam_int", "parasym", "T_sym", "T_int", "T_vag")
    assert (m.tau_sym, m.tau_vag) == (8, 2)
    cfg = m.config()
    assert cfg["fixed"]["beta_sym"] == 7.0 and cfg["fixed"]["rrref_vag"] == pytest.approx(0.58125)
    m2 = FeedbackRates(
        free=["sym", "parasym"], fixed={"lam_int": 1.0, "T_sym": 0.3, "T_int": 0.45, "T_vag": 0.6}
    )
    assert m2.param_names == ("sym", "parasym")
    full = m2.full(np.array([[1.0, 2.0]]))
    assert full["T_int"][0] == 0.45 and full["parasym"][0] == 2.0
    with pytest.raises(BadInput, match="tau_sym"):
        FeedbackRates(free=["sym", "tau_sym"])
    with pytest.raises(BadInput, match="neither free"):
        FeedbackRates(free=["sym"])
    with pytest.raises(BadInput, match="integers"):
        FeedbackRates(fixed={"tau_sym": 2.5})
    with pytest.raises(BadInput, match="unknown"):
        FeedbackRates(fixed={"tau": 2})
    with pytest.raises(TooFewIntervals, match="first 8"):
        m.log_likelihood(TH, RRSeries.from_rr(np.full(8, 0.8), fs=128))


def test_denervated_equals_constant_rates(rng):
    """SYM = PARASYM = 0 is ConstantRates(lam_sym = lam_vag = 0) on the modelled intervals."""
    rr = np.round((0.5 + rng.exponential(0.3, 3000)) * 128) / 128
    data = RRSeries.from_rr(rr, fs=128)
    for lik in ("censored", "density"):
        fb = FeedbackRates(likelihood=lik)
        cr = ConstantRates(likelihood=lik)
        th = np.array([[0.0, 1.3, 0.0, 0.45, 0.6, 0.8], [0.0, 2.0, 0.0, 0.3, 0.5, 0.7]])
        thc = np.column_stack([th[:, 0], th[:, 1], th[:, 2], th[:, 3:]])
        a = fb.log_likelihood(th, data, pointwise=True)
        b = cr.log_likelihood(thc, data, pointwise=True)[:, fb.n_conditioning :]
        np.testing.assert_allclose(a, b, rtol=1e-12)
        np.testing.assert_allclose(fb.log_likelihood(th, data), b.sum(-1), rtol=1e-12)


def test_beats_and_seconds_agree_for_equal_rr():
    """Constant RR: every sensed interval is the same, so both delay conventions (the _eq16
    kernels and the piecewise kernels with several breakpoints per interval) agree."""
    data = RRSeries.from_rr(np.full(60, 0.8), fs=128)
    th = np.array([[5.0, 1.5, 10.0, 0.3, 0.45, 0.6], [20.0, 0.5, 3.0, 0.35, 0.5, 0.75]])
    for lik in ("density", "censored"):
        b = FeedbackRates(likelihood=lik)
        s = FeedbackRates("seconds", likelihood=lik, fixed={"tau_sym": 5.3, "tau_vag": 1.7})
        lb = b.log_likelihood(th, data, pointwise=True)
        ls = s.log_likelihood(th, data, pointwise=True)
        mb, ms = b.modelled(data), s.modelled(data)
        start = b.n_conditioning
        sel_b = mb & ms[start - 1 :]
        np.testing.assert_allclose(lb[:, sel_b], ls[:, start - 1 :][:, sel_b], rtol=1e-12)
        assert ms.sum() == 60 - 1 - 7  # 5.3 s back needs 7 earlier beats


def _brute_logpdf(data, j, r, th, tau_s, tau_v):
    """Density of interval j at r straight from the definition: rates from the last beat
    before t - tau found by search, integrals by adaptive quadrature."""
    sym, lam_int, parasym, *T = th
    s0 = data.times[j] - data.rr[j]

    def rates(t):
        ms = np.searchsorted(data.times, t - tau_s, side="right") - 1
        mv = np.searchsorted(data.times, t - tau_v, side="right") - 1
        return np.array(
            [sym * sigmoid_sym(data.rr[ms]), lam_int, parasym * sigmoid_vag(data.rr[mv])]
        )

    brk = [b - s0 for b in np.concatenate([data.times + tau_s, data.times + tau_v])]
    p = 0.0
    for i in range(3):
        w = r - T[i]
        if w < 0:
            continue
        pts = [b for b in brk if 0 < b < w]
        integral = integrate.quad(
            lambda u: rates(s0 + u).sum(),
            0,
            w,
            points=pts or None,
            epsabs=1e-13,
            epsrel=1e-13,
            limit=200,
        )[0]
        p += rates(s0 + w)[i] * np.exp(-integral)
    return np.log(p)


def test_seconds_likelihood_against_definition(rng):
    rr = 0.55 + rng.exponential(0.25, 40)
    data = RRSeries.from_rr(rr)
    m = FeedbackRates("seconds", likelihood="density", fixed={"tau_sym": 2.2, "tau_vag": 0.9})
    ll = m.log_likelihood(TH, data, pointwise=True)
    mask = m.modelled(data)
    js = np.flatnonzero(mask) + m.n_conditioning
    assert js.size > 25
    for j in js[:12]:
        ref = _brute_logpdf(data, j, rr[j], TH, 2.2, 0.9)
        assert ll[j - m.n_conditioning] == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_piecewise_density_integrates_and_cdf_matches(rng):
    starts = np.array([0.0, 0.13, 0.31, 0.52, np.inf])
    lam = np.column_stack([rng.uniform(0, 8, 5), np.full(5, 1.2), rng.uniform(0, 6, 5)])
    T = np.array([0.3, 0.45, 0.6])

    def pdf(r):
        return float(np.exp(_pieces.logpdf(np.array(r), starts, lam, T)))

    kinks = np.unique((starts[:4, None] + T).ravel())  # pdf is smooth between these

    def integral(x):
        edges = [e for e in kinks if e < x] + [x]
        return sum(
            integrate.quad(pdf, a, b, epsabs=1e-14, epsrel=1e-13, limit=200)[0]
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        )

    total = integral(1.5) + integrate.quad(pdf, 1.5, np.inf, epsabs=1e-14)[0]
    assert total == pytest.approx(1.0, abs=1e-11)
    for x in (0.41, 0.55, 0.83, 1.4):
        ref = integral(x)
        assert float(_pieces.cdf(np.array(x), starts, lam, T)) == pytest.approx(ref, abs=1e-10)
        lo, hi = x - 0.004, x + 0.004
        diff = _pieces.cdf(np.array(hi), starts, lam, T) - _pieces.cdf(np.array(lo), starts, lam, T)
        assert np.exp(_pieces.log_bin_prob(np.array(lo), np.array(hi), starts, lam, T)) == (
            pytest.approx(float(diff), rel=1e-9)
        )
    # bins straddling piece boundaries (0.3 + 0.13, 0.45 + 0.31) and one spanning all pieces
    lo = np.array([0.426, 0.756, 0.35, 0.2])
    hi = np.array([0.434, 0.764, 1.9, 0.62])
    diff = _pieces.cdf(hi, starts, lam, T) - _pieces.cdf(lo, starts, lam, T)
    np.testing.assert_allclose(
        np.exp(_pieces.log_bin_prob(lo, hi, starts, lam, T)), diff, rtol=1e-10
    )
    # one piece is Eq. 16
    one = np.array([0.0, np.inf])
    r = np.array([0.35, 0.5, 0.9])
    np.testing.assert_allclose(
        _pieces.logpdf(r, one, np.broadcast_to(lam[0], (3, 2, 3)), T), _eq16.logpdf(r, lam[0], T)
    )


@pytest.mark.parametrize(
    "unit,taus", [("beats", (8, 2)), ("beats", (6, 6)), ("seconds", (4.1, 1.3))]
)
@pytest.mark.parametrize(
    "theta",
    [
        TH,
        [0.0, 1.5, 10.0, 0.3, 0.45, 0.6],
        [5.0, 1.5, 0.0, 0.3, 0.45, 0.6],
        [30.0, 1.0, 30.0, 0.25, 0.5, 0.7],
    ],
    ids=["both", "sym_cut", "vag_cut", "strong"],
)
def test_simulation_rescales_to_iid_uniform(unit, taus, theta):
    m = FeedbackRates(unit, likelihood="density", fixed={"tau_sym": taus[0], "tau_vag": taus[1]})
    data = _sim(m, np.asarray(theta), 2000, seed=7)
    u = m.pit(theta, data)
    ks = ks_test(u)
    assert ks.pvalue > 0.01, ks
    acf = autocorrelation(u, lags=range(1, 11))
    assert np.all(np.abs(acf.acf) < 1.5 * 1.96 / np.sqrt(u.size)), acf.acf


def test_rescaling_detects_a_wrong_model():
    """The check has power: strong feedback data rescaled under the wrong delays fail."""
    strong = np.array([30.0, 1.0, 30.0, 0.25, 0.5, 0.7])
    m = FeedbackRates(likelihood="density", fixed={"tau_sym": 1, "tau_vag": 1})
    data = _sim(m, strong, 2000, seed=7)
    wrong = FeedbackRates(likelihood="density", fixed={"tau_sym": 8, "tau_vag": 8})
    u = wrong.pit(strong, data)
    acf = autocorrelation(u, lags=range(1, 11))
    assert ks_test(u).pvalue < 0.01 or acf.fraction_outside > 0.2


def test_censored_pit_and_bin_on_quantised_simulation():
    m = FeedbackRates(likelihood="censored")
    data = _sim(m, TH, 3000, seed=11, resolution=1 / 128)
    u = m.pit(TH, data, rng=3)
    assert ks_test(u).pvalue > 0.01
    # censored -> density + log(resolution) as the bins shrink
    fine = RRSeries.from_rr(np.round(data.rr * 1e6) / 1e6, resolution=1e-6)
    d = FeedbackRates(likelihood="density").log_likelihood(TH, fine, pointwise=True)
    c = m.log_likelihood(TH, fine, pointwise=True)
    np.testing.assert_allclose(c, d + np.log(1e-6), atol=1e-4)


def test_vectorised_over_theta_rows():
    m = FeedbackRates("seconds", fixed={"tau_sym": 3.0, "tau_vag": 1.0})
    data = _sim(m, TH, 300, seed=2, resolution=1 / 128)
    th = TH * np.linspace(0.8, 1.2, 6)[:, None, None] * np.ones((6, 2, 6))
    th[..., 3:] = TH[3:]
    ll = m.log_likelihood(th, data)
    assert ll.shape == (6, 2)
    assert ll[2, 1] == pytest.approx(float(m.log_likelihood(th[2, 1], data)), rel=1e-12)
    bad = th.copy()
    bad[0, 0, 3] = 0.9  # T_sym > T_int
    assert m.log_likelihood(bad, data)[0, 0] == -np.inf


def test_gaps_break_the_history(rng):
    """An interval whose history crosses a gap is conditioned on: the log-likelihood of a gapped
    series is the sum over its two contiguous pieces."""
    m = FeedbackRates()
    rr = np.round(_sim(m, TH, 200, seed=4).rr * 128) / 128
    times = np.cumsum(rr)
    times[100:] += 5.0  # a 5 s gap after interval 99
    gapped = RRSeries(times=times, rr=rr, symbols=np.full(200, "N"), fs=128, resolution=1 / 128)
    a = RRSeries.from_rr(rr[:100], fs=128)
    b = RRSeries.from_rr(rr[100:], fs=128)
    total = m.log_likelihood(TH, gapped)
    assert total == pytest.approx(float(m.log_likelihood(TH, a) + m.log_likelihood(TH, b)))
    mask = m.modelled(gapped)
    assert mask.sum() == 200 - 2 * 8
    assert m.pit(TH, gapped, rng=1).shape == (mask.sum(),)


def test_simulate_history_and_errors():
    m = FeedbackRates()
    hist = np.full(8, 0.9)
    a = m.simulate(TH, 50, rng=5, history=hist)
    b = m.simulate(TH, 50, rng=5, history=RRSeries.from_rr(hist))
    np.testing.assert_array_equal(a.rr, b.rr)
    many = m.simulate(np.stack([TH, TH]), 20, rng=1, resolution=1 / 128)
    assert len(many) == 2 and many[0].resolution == 1 / 128
    assert np.allclose(many[0].rr * 128, np.round(many[0].rr * 128))
    c = m.simulate(TH, 50, rng=5, history=np.full(8, 0.4))
    assert a.rr[0] != c.rr[0]  # the history sets the first rates
    with pytest.raises(BadInput, match="need 8"):
        m.simulate(TH, 5, history=np.full(3, 0.9))
    with pytest.raises(BadInput, match="support"):
        m.simulate([1.0, 1.0, 1.0, 0.5, 0.4, 0.6], 5)
    with pytest.raises(BadInput, match="positive integer"):
        m.simulate(TH, 0)


def test_delay_grid():
    grid = delay_grid([2, 6, 8], [2, 6], likelihood="density", fixed={"beta_sym": 5.0})
    assert len(grid) == 6
    m = grid["tau_sym=8,tau_vag=2"]
    assert (m.tau_sym, m.tau_vag) == (8, 2) and m.fixed["beta_sym"] == 5.0
    assert m.likelihood == "density" and m.n_conditioning == 8


def _grouped_rows(rng):
    """16 theta rows for the grouped path on 128 Hz data (RR >= 0.44 s): random ones,
    denervated ones (-inf where an RR falls in [T_sym, T_int), finite in row 8) and thresholds
    inside one bin and on bin edges."""
    th = np.column_stack(
        [
            rng.uniform(0, 20, 16),
            rng.uniform(0.2, 3, 16),
            rng.uniform(0, 20, 16),
            rng.uniform(0.3, 0.5, 16),
            rng.uniform(0.52, 0.7, 16),
            rng.uniform(0.72, 1.0, 16),
        ]
    )
    th[:3, 0] = 0.0
    th[3:6, 2] = 0.0
    th[6] = [4.0, 1.0, 6.0, 0.4, 0.4 + 1 / 512, 0.6]  # two thresholds inside one bin
    th[7, 3:] = [0.5 - 1 / 256, 0.625 + 1 / 256, 0.75]  # thresholds on bin edges
    th[8] = [0.0, 1.0, 6.0, 0.3, 0.35, 0.6]  # denervated, no RR below T_int
    return th


def _assert_grouped_equals_direct(m, data, th):
    """The grouped path against method="direct" (and that against the pointwise sum)."""
    fast = m.log_likelihood(th, data)
    direct = m.log_likelihood(th, data, method="direct")
    assert np.array_equal(np.isfinite(fast), np.isfinite(direct))
    fin = np.isfinite(direct)
    assert fin.sum() >= 8 and fin[8]
    np.testing.assert_allclose(fast[fin], direct[fin], rtol=1e-9)
    np.testing.assert_allclose(
        direct, m.log_likelihood(th, data, pointwise=True).sum(-1), rtol=1e-12
    )
    return fast


@pytest.mark.parametrize("lik", ["censored", "density"])
def test_grouped_fast_path_equals_direct_on_nsr001(nsr001, lik, rng):
    data = nsr001.window(0, beats=20000)
    m = FeedbackRates(likelihood=lik, fixed={"tau_sym": 6, "tau_vag": 3})
    assert not m._prepare(data).groups.sparse
    _assert_grouped_equals_direct(m, data, _grouped_rows(rng))


@pytest.mark.parametrize("lik", ["censored", "density"])
def test_sparse_groups_equal_dense_and_direct_on_nsr001(nsr001, lik, rng, monkeypatch):
    """The sparse form, forced by a tiny MAX_TABLE, against the dense form and direct."""
    data = nsr001.window(0, beats=20000)
    th = _grouped_rows(rng)
    fixed = {"tau_sym": 6, "tau_vag": 3}
    dense = FeedbackRates(likelihood=lik, fixed=fixed).log_likelihood(th, data)
    monkeypatch.setattr("cardiotone.models._grouped.MAX_TABLE", 0)
    m = FeedbackRates(likelihood=lik, fixed=fixed)
    assert m._prepare(data).groups.sparse
    sparse = _assert_grouped_equals_direct(m, data, th)
    np.testing.assert_allclose(sparse, dense, rtol=1e-12)


@pytest.fixture(scope="module")
def sim_1e5():
    """1e5 feedback intervals at 128 Hz as in benchmarks/bench_scaling.py: nearly every
    interval is its own (RR, sensed pair) triple, ~2e4 groups x 346 values."""
    theta = np.array([2.0, 1.5, 3.0, 0.50, 0.64, 0.80])
    return _sim(FeedbackRates(), theta, 100_000, seed=11, resolution=1 / 128)


@pytest.mark.parametrize("lik", ["censored", "density"])
def test_sparse_groups_equal_direct_on_simulated_1e5(sim_1e5, lik, rng):
    m = FeedbackRates(likelihood=lik)
    groups = m._prepare(sim_1e5).groups
    assert groups is not None and groups.sparse
    _assert_grouped_equals_direct(m, sim_1e5, _grouped_rows(rng))


def _sim_observed(theta, n, seed, burn=200, taus=(8, 2), d=1 / 128):
    """Feedback data at resolution d from the model the censored likelihood describes: the
    rates follow the observed (quantised) intervals. A plain loop, independent of simulate."""
    sym, lam_int, parasym, *T = theta
    rng = np.random.default_rng(seed)
    rr = [0.7] * max(taus)
    for _ in range(n + burn):
        lam = np.array(
            [sym * sigmoid_sym(rr[-taus[0]]), lam_int, parasym * sigmoid_vag(rr[-taus[1]])]
        )
        w = rng.exponential(1.0 / lam)
        i = int(np.argmin(w))
        rr.append(np.round((w[i] + T[i]) / d) * d)
    return RRSeries.from_rr(np.array(rr[max(taus) + burn :]), resolution=d)


@pytest.mark.slow
def test_posterior_covers_truth_on_simulated_feedback_data():
    """cardiotone.fit on N = 2000 simulated intervals (128 Hz): the 94% HDIs cover the true
    SYM, lam_int, PARASYM and T's, R-hat < 1.01 (about 6 minutes on 2 busy cores)."""
    import warnings

    from cardiotone.inference import fit

    m = FeedbackRates()
    truth = np.array([6.0, 1.2, 12.0, 0.32, 0.48, 0.66])
    data = _sim_observed(truth, 2000, seed=123)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        f = fit(m, data, rng=1, progress=False)
    s = f.summary()
    assert f.convergence.converged
    for j, p in enumerate(m.param_names):
        assert s.loc[p, "hdi94_lb"] <= truth[j] <= s.loc[p, "hdi94_ub"], (p, s.loc[p])
        assert s.loc[p, "r_hat"] < 1.01


def test_inverse_gaussian_thresholds(rng):
    """IG thresholds: denervated equals ConstantRates(inverse_gaussian); simulated data rescale
    to uniform."""
    m = FeedbackRates(thresholds="inverse_gaussian")
    assert m.param_names[-3:] == ("kappa_sym", "kappa_int", "kappa_vag")
    rr = np.round((0.5 + rng.exponential(0.3, 800)) * 128) / 128
    data = RRSeries.from_rr(rr, fs=128)
    th = np.array([[0.0, 1.3, 0.0, 0.45, 0.6, 0.8, 300.0, 200.0, 100.0]])
    a = m.log_likelihood(th, data, pointwise=True)
    b = ConstantRates("inverse_gaussian").log_likelihood(th, data, pointwise=True)
    np.testing.assert_allclose(a, b[:, m.n_conditioning :], rtol=1e-10)
    theta = np.array([5.0, 1.5, 10.0, 0.3, 0.45, 0.6, 20.0, 30.0, 40.0])
    sim = _sim(m, theta, 2000, seed=9, resolution=1 / 128)
    assert ks_test(m.pit(theta, sim, rng=2)).pvalue > 0.01
    assert m.log_likelihood(theta, sim) > m.log_likelihood(theta * [1, 1, 1, 1, 1, 1, 3, 3, 3], sim)


IG_LAM = np.column_stack([[3.0, 6.0, 0.0, 1.0, 7.5], np.full(5, 1.2), [5.0, 0.4, 2.0, 6.0, 3.3]])
IG_STARTS = np.array([0.0, 0.13, 0.31, 0.52, np.inf])
IG_T = np.array([0.3, 0.45, 0.6])
# kappa: tilting closed form everywhere / quadrature (z = 2 mu^2 Lam / kappa >= 1) in channel 3
IG_SHAPES = [np.array([300.0, 200.0, 100.0]), np.array([20.0, 5.0, 0.5])]


def _ig_brute_pdf(x, rates, cum, shape, points, T=IG_T, epsrel=1e-12):
    """p(x) = sum_i integral_0^x lam_i(w) exp(-Lambda(w)) g_i(x - w) dw by adaptive quadrature,
    with ``rates(w)`` (3,) and the integrated intensity ``cum(w)`` given as functions and the
    rates' breakpoints ``points``; g_i = IG(T_i, shape_i)."""

    def f(w):
        return np.sum(rates(w) * np.exp(-cum(w) + ig_logpdf(x - w, np.asarray(T), shape)))

    pts = [b for b in points if 0 < b < x] or None
    return integrate.quad(f, 0, x, points=pts, epsabs=1e-14, epsrel=epsrel, limit=400)[0]


@pytest.mark.parametrize("shape", IG_SHAPES, ids=["tilting", "quadrature"])
def test_piecewise_inverse_gaussian_kernels_against_quadrature(shape):
    """The exact piecewise convolution (_pieces.random_kernels) against adaptive quadrature of
    its definition; F against the integral of p; one piece against the Case I kernels."""
    k = _pieces.random_kernels("inverse_gaussian")
    lam_sum = IG_LAM.sum(-1)
    C = np.concatenate([[0.0], np.cumsum(lam_sum[:3] * np.diff(IG_STARTS[:4]))])

    def rates(w):
        return IG_LAM[np.searchsorted(IG_STARTS, w, side="right") - 1]

    def cum(w):
        q = np.searchsorted(IG_STARTS, w, side="right") - 1
        return C[q] + lam_sum[q] * (w - IG_STARTS[q])

    def pdf(x):
        return float(np.exp(k.logpdf(np.array(x), IG_STARTS, IG_LAM, IG_T, shape)))

    for x in (0.25, 0.41, 0.55, 0.83, 1.4, 3.0):
        ref = _ig_brute_pdf(x, rates, cum, shape, IG_STARTS[1:4])
        assert pdf(x) == pytest.approx(ref, rel=1e-8)
    tail = integrate.quad(pdf, 1.0, np.inf, epsabs=1e-13, limit=400)[0]
    assert integrate.quad(pdf, 0, 1.0, epsabs=1e-14, limit=400)[0] + tail == pytest.approx(
        1, abs=1e-8
    )
    x = np.array([0.41, 0.83, 1.4])
    f, s = _pieces.random_cdf_sf(x, IG_STARTS, IG_LAM, IG_T, shape, kind="inverse_gaussian")
    ref = [integrate.quad(pdf, 0, v, epsabs=1e-14, epsrel=1e-12, limit=400)[0] for v in x]
    np.testing.assert_allclose(f, ref, atol=1e-10)
    np.testing.assert_allclose(f + s, 1.0, atol=1e-13)
    lo, hi = np.array([0.426, 0.756, 0.2]), np.array([0.434, 0.764, 0.62])  # straddling pieces
    bins = [
        integrate.quad(pdf, a, b, epsabs=1e-15, epsrel=1e-12)[0]
        for a, b in zip(lo, hi, strict=True)
    ]
    np.testing.assert_allclose(
        np.exp(k.log_bin_prob(lo, hi, IG_STARTS, IG_LAM, IG_T, shape)), bins, rtol=1e-8
    )
    one, r = np.array([0.0, np.inf]), np.array([0.2, 0.35, 0.5, 0.9, 2.0])
    lam1 = np.broadcast_to(IG_LAM[0], (5, 2, 3))
    ig = thresholds.kernels("inverse_gaussian")
    np.testing.assert_allclose(
        k.logpdf(r, one, lam1, IG_T, shape), ig.logpdf(r, IG_LAM[0], IG_T, shape), rtol=1e-13
    )
    np.testing.assert_allclose(
        k.log_bin_prob(r - 0.004, r + 0.004, one, lam1, IG_T, shape),
        ig.log_bin_prob(r - 0.004, r + 0.004, IG_LAM[0], IG_T, shape),
        rtol=1e-12,
    )


def test_seconds_inverse_gaussian_on_data(rng):
    """FeedbackRates("seconds", thresholds="inverse_gaussian"): denervated equals
    ConstantRates(inverse_gaussian); equal RR give the beats result; a censored bin whose upper
    edge passes a breakpoint (the rates change between r and r + d/2) matches quadrature of the
    definition, with rates found by search over the beat times."""
    rr = np.round((0.5 + rng.exponential(0.3, 300)) * 128) / 128
    data = RRSeries.from_rr(rr, fs=128)
    th = np.array([[0.0, 1.3, 0.0, 0.45, 0.6, 0.8, 300.0, 200.0, 100.0]])
    th = np.vstack([th, th * [1, 1, 1, 1, 1, 1, 0.01, 0.01, 0.01]])
    for lik in ("censored", "density"):
        m = FeedbackRates(
            "seconds", "inverse_gaussian", lik, fixed={"tau_sym": 3.1, "tau_vag": 1.2}
        )
        a = m.log_likelihood(th, data, pointwise=True)[:, m.modelled(data)]
        b = ConstantRates("inverse_gaussian", likelihood=lik).log_likelihood(
            th, data, pointwise=True
        )
        np.testing.assert_allclose(a, b[:, 1:][:, m.modelled(data)], rtol=1e-12)
    same = RRSeries.from_rr(np.full(60, 0.8), fs=128)
    th = np.array(
        [[5.0, 1.5, 10.0, 0.3, 0.45, 0.6, 20, 30, 40], [20.0, 0.5, 3.0, 0.35, 0.5, 0.75, 2, 300, 1]]
    )
    for lik in ("density", "censored"):
        bt = FeedbackRates(thresholds="inverse_gaussian", likelihood=lik)
        sc = FeedbackRates(
            "seconds", "inverse_gaussian", lik, fixed={"tau_sym": 5.3, "tau_vag": 1.7}
        )
        sel = bt.modelled(same) & sc.modelled(same)[bt.n_conditioning - 1 :]
        np.testing.assert_allclose(
            bt.log_likelihood(th, same, pointwise=True)[:, sel],
            sc.log_likelihood(th, same, pointwise=True)[:, bt.n_conditioning - 1 :][:, sel],
            rtol=1e-12,
        )
    j, h = 20, 1 / 256
    tau_s = data.times[j] - data.times[j - 5] + h / 2  # beat j - 5 crosses at w = RR_j + h/2
    m = FeedbackRates("seconds", "inverse_gaussian", fixed={"tau_sym": tau_s, "tau_vag": 0.7})
    theta = np.array([5.0, 0.5, 1.0, 0.3, 0.45, 0.6, 0.01, 30.0, 2.0])  # G_sym(d/2) > 0.02
    sym, lam_int, parasym, *_ = theta
    s0 = data.times[j] - data.rr[j]

    def rates(w):
        ms = np.searchsorted(data.times, s0 + w - tau_s, side="right") - 1
        mv = np.searchsorted(data.times, s0 + w - 0.7, side="right") - 1
        return np.array(
            [sym * sigmoid_sym(data.rr[ms]), lam_int, parasym * sigmoid_vag(data.rr[mv])]
        )

    brk = np.concatenate([data.times + tau_s, data.times + 0.7]) - s0
    brk = brk[(brk > 0) & (brk < 3)]
    assert np.any((brk > data.rr[j]) & (brk < data.rr[j] + h))

    def cum(w):  # the rates are constant between the breakpoints: sum rate x length
        edges = np.concatenate([[0.0], np.sort(brk[brk < w]), [w]])
        mids = 0.5 * (edges[:-1] + edges[1:])
        return sum(rates(m).sum() * d for m, d in zip(mids, np.diff(edges), strict=True))

    def pdf(x):
        return _ig_brute_pdf(x, rates, cum, theta[6:], brk, T=theta[3:6], epsrel=1e-10)

    r = data.rr[j]
    ref = integrate.quad(
        pdf, r - h, r + h, points=[b for b in brk if r - h < b < r + h], epsrel=1e-9
    )[0]
    got = m.log_likelihood(theta, data, pointwise=True)[j - m.n_conditioning]
    assert got == pytest.approx(np.log(ref), abs=1e-7)


@pytest.mark.parametrize("lik", ["density", "censored"])
def test_seconds_inverse_gaussian_simulation_rescales_to_uniform(lik):
    m = FeedbackRates("seconds", "inverse_gaussian", lik, fixed={"tau_sym": 4.1, "tau_vag": 1.3})
    theta = np.array([30.0, 1.0, 30.0, 0.25, 0.5, 0.7, 2.0, 300.0, 1.0])  # quadrature regime
    data = _sim(m, theta, 1500, seed=3, resolution=1 / 128 if lik == "censored" else None)
    u = m.pit(theta, data, rng=4)
    assert ks_test(u).pvalue > 0.01
    acf = autocorrelation(u, lags=range(1, 11))
    assert np.all(np.abs(acf.acf) < 1.5 * 1.96 / np.sqrt(u.size)), acf.acf
    assert m.log_likelihood(theta, data) > m.log_likelihood(
        theta * [1, 1, 1, 1, 1, 1, 3, 3, 3], data
    )


@pytest.mark.parametrize("lik", ["censored", "density"])
def test_grouped_paths_exact_at_extreme_rates(nsr001, lik, monkeypatch):
    """Peak rates of 1e3-2e4 /s (reachable under wide priors): exp(Lam (T_k - T_3)) underflows,
    and the grouped paths gave NaN / -inf where Eq. 16 per triple is finite."""
    import cardiotone.models._grouped as grouped

    data = nsr001.window(0, beats=5000)
    th = np.array(
        [
            [1e3, 1.0, 1e4, 0.40, 0.52, 0.70],
            [5e3, 0.5, 2e4, 0.35, 0.45, 0.80],
            [1e4, 1.0, 0.0, 0.40, 0.52, 0.70],
        ]
    )
    direct = FeedbackRates(likelihood=lik).log_likelihood(th, data, method="direct")
    assert np.all(np.isfinite(direct))
    dense = FeedbackRates(likelihood=lik).log_likelihood(th, data)
    monkeypatch.setattr(grouped, "MAX_TABLE", 0)
    m = FeedbackRates(likelihood=lik)
    sparse = m.log_likelihood(th, data)
    assert m._prepare(data).groups.sparse
    np.testing.assert_allclose(dense, direct, rtol=1e-12)
    np.testing.assert_allclose(sparse, direct, rtol=1e-12)
