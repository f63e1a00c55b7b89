"""The censored Eq. 16 likelihood (fixed thresholds) against routes that share no code with
``models._eq16``: the bin probability as quadrature of Eq. 16's density written out here, and
as the difference of Eq. 16's CDF, also written out here. (The fast and direct paths of
ConstantRates both call ``_eq16.log_bin_prob``, so comparing them cannot see an error in it.)"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from cardiotone.models import ConstantRates, _eq16
from cardiotone.records import RRSeries

RES = 1 / 128
THETA = np.array([3.0, 5.0, 2.0, 0.5, 0.65, 0.8])  # lam_sym, lam_int, lam_vag, T_sym, T_int, T_vag


def density(r, lam, T):
    """Eq. 16: p(r) = sum_i lam_i exp(-Lam (r - T_i)) H(r - T_i)."""
    Lam = lam.sum()
    return sum(l * np.exp(-Lam * (r - t)) for l, t in zip(lam, T, strict=True) if r >= t)


def cdf(r, lam, T):
    """F(r) = sum_i lam_i / Lam (1 - exp(-Lam (r - T_i))) H(r - T_i), its integral."""
    Lam = lam.sum()
    return sum(l / Lam * (1 - np.exp(-Lam * (r - t))) for l, t in zip(lam, T, strict=True) if r > t)


def bin_by_quadrature(lo, hi, lam, T):
    inner = [t for t in T if lo < t < hi]
    return integrate.quad(density, lo, hi, args=(lam, T), points=inner or None, epsabs=0,
                          epsrel=1e-12, limit=200)[0]  # fmt: skip


def _values():
    """Bins on the 1/128 s grid around and across every threshold, and far in the tail."""
    grid = np.arange(60, 200) * RES  # 0.47 .. 1.55 s: below T_sym to the tail
    return np.concatenate([grid, [0.5 + RES / 4, 0.65 - RES / 3, 2.5]])


@pytest.mark.parametrize("theta", [THETA, np.array([0.7, 9.0, 0.0, 0.42, 0.6, 0.61])])
def test_bin_probability_against_quadrature_and_cdf(theta):
    lam, T = theta[:3], theta[3:]
    x = _values()
    lo, hi = np.maximum(x - RES / 2, 0.0), x + RES / 2
    got = np.exp(_eq16.log_bin_prob(lo, hi, lam, T))
    quad = np.array([bin_by_quadrature(a, b, lam, T) for a, b in zip(lo, hi, strict=True)])
    diff = np.array([cdf(b, lam, T) - cdf(a, lam, T) for a, b in zip(lo, hi, strict=True)])
    np.testing.assert_allclose(
        quad, diff, rtol=1e-9, atol=1e-14
    )  # F(hi) - F(lo) cancels in the tail
    np.testing.assert_allclose(got, quad, rtol=1e-9, atol=1e-300)
    assert got[x < T[0] - RES / 2].max(initial=0.0) == 0.0  # nothing below T_sym


def test_censored_likelihood_against_quadrature():
    """ConstantRates' censored pointwise log likelihood, fast and direct, on data with values
    straddling every threshold, against log of the quadrature of the density over each bin."""
    x = _values()[(_values() > THETA[3]) & (_values() < 2.0)]
    rr = np.repeat(x, 3)  # repeated values exercise the fast path's grouping
    data = RRSeries.from_rr(rr, resolution=RES)
    m = ConstantRates("fixed", "censored")
    want = np.log([bin_by_quadrature(max(v - RES / 2, 0), v + RES / 2, THETA[:3], THETA[3:])
                   for v in data.rr])  # fmt: skip
    for method in ("fast", "direct"):
        pw = m.log_likelihood(THETA, data, pointwise=True, method=method)
        np.testing.assert_allclose(pw, want, rtol=1e-9)
    np.testing.assert_allclose(m.log_likelihood(THETA, data), want.sum(), rtol=1e-11)
