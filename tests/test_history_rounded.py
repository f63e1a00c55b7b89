"""HistoryRates(likelihood="rounded"): the exact likelihood of rounded beat times for the race
with history, against brute-force quadrature of its definition, the censored limit at one cell,
the direct route, and the calibration of its PIT on simulated rounded beats (where the
censored PIT is not)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from cardiotone.models import HistoryRates
from cardiotone.models import thresholds as _thresholds
from cardiotone.records import RRSeries

D = 1 / 128
CENTER = 0.62
# jittered race of order 2 at nsr001-like values: waits of ~8 ms, jitter 9 ms
GAUSS = np.array([20.0, 100.0, 0.5, 0.59, 0.603, 0.9, 0.55, 0.3, 0.009])
FIXED = np.array([1.2, 1.6, 0.6, 0.45, 0.62, 0.75, 0.4, 0.2])


def _series(samples, gap_after=None):
    """Beats at sample indices ``samples`` (an RRSeries at 1/128 s); with ``gap_after`` = k the
    beat ending interval k is dropped by cleaning (intervals k and k + 1 merge into a gap)."""
    t = np.asarray(samples, dtype=np.float64) * D
    rr, times = np.diff(t), t[1:]
    if gap_after is None:
        return RRSeries.from_rr(rr, resolution=D, t0=t[0])
    keep = np.ones(rr.size, dtype=bool)
    keep[gap_after + 1] = False
    sym = np.full(rr.size, "N")
    return RRSeries(times=times[keep], rr=rr[keep], symbols=sym[keep], resolution=D)


def _beats(rng, n=16):
    return np.concatenate([[0], np.cumsum(rng.integers(72, 88, n))])  # 0.56-0.69 s


def _cdf(model, theta, data, k):
    """F of the exact interval k given the recorded history, from the closed forms."""
    p = model.order
    x = data.rr[k - np.arange(1, p + 1)] - CENTER
    s = float(theta[6 : 6 + p] @ x)
    lam, T = theta[None, 0:3], theta[None, 3:6]
    shape = None if model.thresholds == "fixed" else np.repeat(theta[None, -1:], 3, axis=-1)

    def F(v):
        if shape is None:
            from cardiotone.models import _eq16

            return float(_eq16.cdf(np.array([v - s]), lam, T)[0])
        return float(_thresholds.cdf(np.array([v - s]), lam, T, shape, kind="gaussian")[0])

    return F


def _pair(F1, F2, R1, R2):
    """P(s_1, s_2 | s_0), beat 0's offset uniform: the integrals over o_0 and o_2 are CDF
    differences, the shared offset o_1 is integrated by adaptive quadrature."""

    def f(o):
        first = F1(R1 + (o + 0.5) * D) - F1(R1 + (o - 0.5) * D)
        last = F2(R2 + (0.5 - o) * D) - F2(R2 - (0.5 + o) * D)
        return first * last

    return integrate.quad(f, -0.5, 0.5, epsabs=1e-15, epsrel=1e-12, limit=400)[0]


def _single(F, R):
    """P(s_1 | s_0) of an interval starting at a beat with a uniform offset."""
    f = lambda o: F(R + (0.5 - o) * D) - F(R - (0.5 + o) * D)  # noqa: E731
    return integrate.quad(f, -0.5, 0.5, epsabs=1e-15, epsrel=1e-12, limit=400)[0]


@pytest.mark.parametrize(("kind", "theta"), [("gaussian", GAUSS), ("fixed", FIXED)])
def test_equals_brute_force_quadrature_and_restarts_after_a_gap(kind, theta, rng):
    """The first two modelled intervals (one shared offset) against quadrature of the
    definition; after a cleaning gap the chain restarts with a uniform offset."""
    data = _series(_beats(rng), gap_after=9)
    model = HistoryRates(2, CENTER, kind, likelihood="rounded", cells=4096)
    if kind == "fixed":
        theta = theta.copy()
        theta[3] = 0.40  # far below every shifted interval: every bin reachable
    terms = model.log_likelihood(theta, data, pointwise=True)
    modelled = np.flatnonzero(model.modelled(data)) + model.order  # interval indices
    k1, k2 = modelled[:2]
    F1, F2 = _cdf(model, theta, data, k1), _cdf(model, theta, data, k2)
    ref = np.log(_pair(F1, F2, data.rr[k1], data.rr[k2]))
    got = terms[k1 - model.order] + terms[k2 - model.order]
    assert got == pytest.approx(ref, abs=1e-8)
    # the first modelled interval after the gap: its own single-interval probability
    after = modelled[np.flatnonzero(np.diff(modelled) > 1)[0] + 1]
    ref1 = np.log(_single(_cdf(model, theta, data, after), data.rr[after]))
    assert terms[after - model.order] == pytest.approx(ref1, abs=1e-8)
    assert not data.contiguous[10]  # the gap is where the test put it


def test_one_cell_is_censored_and_fast_equals_direct(rng):
    data = _series(_beats(rng, 60))
    rows = GAUSS + np.outer(rng.normal(0, 1, 3), np.r_[0.5, 2.0, 0.01, 0, 0, 0, 0.02, 0.02, 0])
    censored = HistoryRates(2, CENTER, "gaussian").log_likelihood(rows, data, pointwise=True)
    one = HistoryRates(2, CENTER, "gaussian", likelihood="rounded", cells=1)
    np.testing.assert_allclose(one.log_likelihood(rows, data, pointwise=True), censored, atol=1e-12)
    model = HistoryRates(2, CENTER, "gaussian", likelihood="rounded")
    fast = model.log_likelihood(rows, data)
    np.testing.assert_allclose(fast, model.log_likelihood(rows, data, method="direct"), atol=1e-9)
    np.testing.assert_allclose(fast, [model.log_likelihood(r, data) for r in rows], atol=1e-9)


def _recorded_past(theta, n, rng, order=2):
    """Beats of the process the rounded likelihood describes, written out from the model's
    definition (not its simulator): each exact interval is s_k + T_i + Exp(Lam) + N(0,
    jitter^2), channel i with probability P_i, s_k = sum_j a_j (R_{k-j} - c) from the
    recorded (rounded) intervals before it; beat times rounded to 1/128 s."""
    lam, T, a, jitter = theta[0:3], theta[3:6], theta[6 : 6 + order], theta[-1]
    wait = rng.exponential(1 / lam.sum(), n)
    base = T[rng.choice(3, n, p=lam / lam.sum())] + wait + rng.normal(0, jitter, n)
    t, samples, rec = rng.uniform(-0.5, 0.5) * D, [0], [CENTER] * order
    for k in range(n):
        t += base[k] + sum(a[j] * (rec[-1 - j] - CENTER) for j in range(order))
        samples.append(round(t / D))
        rec.append((samples[-1] - samples[-2]) * D)
    return _series(samples)


def test_pit_of_simulated_rounded_beats_is_uniform_and_white():
    """Beats simulated from the process the rounded likelihood describes: its PIT at the truth
    is uniform with no lag-1 autocorrelation (20 000 intervals: +0.012, KS p 0.5; five other
    seeds -0.011 to +0.012); the censored PIT, which treats neighbouring intervals' rounding
    errors as independent, has a negative one (-0.015 here, -0.037 to -0.015 on the others).
    Where the shift follows the exact past intervals instead (``simulate(..., resolution=)``),
    neither models the rounding of the regressors: lag-1 -0.016 rounded, -0.042 censored (KS
    p 0.001 and < 1e-3)."""
    data = _recorded_past(GAUSS, 20_000, np.random.default_rng(3))
    z = {}
    for lik in ("censored", "rounded"):
        m = HistoryRates(2, CENTER, "gaussian", likelihood=lik)
        u = m.pit(GAUSS, data, rng=4)
        z[lik] = stats.norm.ppf(u)
        assert np.all((u > 0) & (u < 1))
    band = 1.96 / np.sqrt(z["rounded"].size)

    def acf1(x):
        x = x - x.mean()
        return float(x[1:] @ x[:-1] / (x @ x))

    assert abs(acf1(z["rounded"])) < band
    assert acf1(z["censored"]) < acf1(z["rounded"]) - 0.015
    assert stats.kstest(stats.norm.cdf(z["rounded"]), "uniform").pvalue > 0.01


def test_settings_support_and_fallback(rng):
    model = HistoryRates(2, CENTER, "fixed", likelihood="rounded", cells=4)
    assert model.name == "history2_fixed_rounded" and model.config()["cells"] == 4
    assert "rounded (4 cells)" in model.describe()
    assert HistoryRates(**{k: v for k, v in model.config().items() if k != "name"}).cells == 4
    data = _series(_beats(rng, 40))
    theta = FIXED.copy()
    s = theta[6:8] @ (data.rr[np.arange(2, 40)[:, None] - np.arange(1, 3)] - CENTER).T
    reach = np.min(data.rr[2:] - s)  # T_sym + s_k must stay below r + d (1 - 1/8)
    theta[3] = reach + D * 0.8
    assert model.support(theta, data) and np.isfinite(model.log_likelihood(theta, data))
    theta[3] = reach + D * 0.9
    assert not model.support(theta, data)
    with pytest.raises(Exception, match="cells"):
        HistoryRates(2, likelihood="rounded", cells=0)
    bare = RRSeries.from_rr(data.rr)  # no resolution: density, with a warning
    with pytest.warns(UserWarning, match="density"):
        val = HistoryRates(2, CENTER, "gaussian", likelihood="rounded").log_likelihood(GAUSS, bare)
    assert val == pytest.approx(
        float(HistoryRates(2, CENTER, "gaussian", likelihood="density").log_likelihood(GAUSS, bare))
    )
