"""Random threshold times: the inverse-Gaussian tilting closed form and both quadratures
against adaptive quadrature, the threshold laws against scipy.stats, F + (1 - F) = 1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, stats

from cardiotone.models import thresholds as th


def _quad_conv(r, Lam, T, shape, kind):
    """Adaptive quadrature of I(r) = int_0^r g(t) exp(-Lam (r - t)) dt (the reference)."""
    if kind == "inverse_gaussian":

        def g(t):
            return stats.invgauss.pdf(t, T / shape, scale=shape)

        lo, pts = 0.0, [T / 3, T, 2 * T, r - 5 / Lam, r - 1 / Lam]
    elif kind == "gaussian":

        def g(t):
            return stats.norm.pdf(t, T, shape)

        lo, pts = T - 40 * shape, [T - shape, T, T + shape, r - 5 / Lam, r - 1 / Lam]
    else:

        def g(t):
            return shape * T**shape / t ** (shape + 1)

        lo, pts = T, [1.1 * T, 2 * T, r - 5 / Lam, r - 1 / Lam]
    pts = sorted(p for p in pts if lo < p < r)
    val, _ = integrate.quad(
        lambda t: g(t) * np.exp(-Lam * (r - t)),
        lo,
        r,
        points=pts,
        epsabs=0,
        epsrel=1e-13,
        limit=500,
    )
    return val


def _cases(kind, closed, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        Lam, T = rng.uniform(1.0, 25.0), rng.uniform(0.3, 1.0)
        shape = {
            "inverse_gaussian": rng.uniform(0.5, 600.0),
            "pareto": rng.uniform(1.0, 15.0),
            "gaussian": rng.uniform(0.002, 0.08),
        }[kind]
        z = 2 * T**2 * Lam / shape
        if kind == "inverse_gaussian" and (z < 1) != closed:
            continue
        for r in (0.8 * T, 1.01 * T, 1.3 * T, T + 0.5, T + 2.0, 4.0):
            if kind == "pareto" and r <= T:
                continue
            out.append((r, Lam, T, shape))
    return out


@pytest.mark.parametrize(
    ("kind", "closed"),
    [
        ("inverse_gaussian", True),
        ("inverse_gaussian", False),
        ("pareto", False),
        ("gaussian", True),
    ],
    ids=["ig-closed-form", "ig-quadrature", "pareto-quadrature", "gaussian-closed-form"],
)
def test_conv_equals_adaptive_quadrature(kind, closed):
    """The IG tilting closed form (z < 1) and the Gaussian (exponentially modified) one to
    1e-10; the Gauss-Legendre paths likewise."""
    for r, Lam, T, shape in _cases(kind, closed, 60, seed=1 + closed):
        want = _quad_conv(r, Lam, T, shape, kind)
        got = np.exp(th.log_conv(r, Lam, T, shape, kind=kind))
        assert got == pytest.approx(want, rel=1e-10, abs=1e-300), (r, Lam, T, shape)


@pytest.mark.parametrize("kappa", [0.001, 0.01, 0.05])
def test_ig_quadrature_for_thresholds_sharp_near_zero(kappa):
    """Small kappa (mode ~kappa / 3, long t^-3/2 tail) with Lam r < SPLIT: before the 1 / Lam
    floor of the panel split this was off by up to 5e-4. Reference: adaptive quadrature in
    u = log t, with the IG mode and the exponential's last e-folds as break points."""
    for mu in (0.3, 1.0):
        for Lam in (2.0, 20.0, 300.0):
            for r in (0.005, 0.3, 1.67, 4.0):

                def f(u, r=r, Lam=Lam, mu=mu):
                    return np.exp(u - Lam * (r - np.exp(u)) + th.ig_logpdf(np.exp(u), mu, kappa))

                pts = [np.log(x) for x in (kappa / 3, mu, r - 5 / Lam, r - 0.1 / Lam) if 0 < x < r]
                want = integrate.quad(
                    f, np.log(1e-12), np.log(r), points=sorted(pts), epsabs=0, epsrel=1e-13,
                    limit=1000,
                )[0]  # fmt: skip
                got = np.exp(th.log_conv(r, Lam, mu, kappa, kind="inverse_gaussian"))
                assert got == pytest.approx(want, rel=1e-11), (mu, Lam, r)


def test_ig_closed_form_continuous_at_validity_edge():
    """Just below z = 1 the closed form, just above it quadrature: the two must meet."""
    Lam, mu = 8.0, 0.6
    kappa_edge = 2 * mu**2 * Lam
    r = np.array([0.3, 0.6, 1.0, 2.0])
    below = th.log_conv(r, Lam, mu, kappa_edge * (1 + 1e-9), kind="inverse_gaussian")
    above = th.log_conv(r, Lam, mu, kappa_edge * (1 - 1e-9), kind="inverse_gaussian")
    np.testing.assert_allclose(below, above, rtol=1e-7)


def test_vectorised_conv_matches_scalar():
    r = np.linspace(0.2, 3.0, 7)
    Lam = np.array([[2.0], [15.0]])
    T, shape = 0.6, np.array([[2.0], [300.0]])
    for kind in th.KINDS:
        grid = th.log_conv(r, Lam, T, shape, kind=kind)
        assert grid.shape == (2, 7)
        for i in range(2):
            for j in range(7):
                assert grid[i, j] == th.log_conv(r[j], Lam[i, 0], T, shape[i, 0], kind=kind)


def test_ig_law_against_scipy():
    t = np.array([0.01, 0.2, 0.5, 0.9, 2.0, 5.0])
    for mu, kappa in [(0.6, 0.5), (0.6, 50.0), (0.8, 2000.0)]:
        ref = stats.invgauss(mu / kappa, scale=kappa)
        np.testing.assert_allclose(np.exp(th.ig_logpdf(t, mu, kappa)), ref.pdf(t), rtol=1e-10)
        np.testing.assert_allclose(np.exp(th.ig_logcdf(t, mu, kappa)), ref.cdf(t), rtol=1e-9)
        sf = ref.sf(t)
        ok = sf > 1e-250
        np.testing.assert_allclose(np.exp(th.ig_logsf(t, mu, kappa))[ok], sf[ok], rtol=1e-8)


def test_pareto_law():
    t = np.array([0.4, 0.5, 0.7, 3.0])
    G = np.exp(th.threshold_logcdf(t, 0.5, 3.0, kind="pareto"))
    np.testing.assert_allclose(G, [0.0, 0.0, 1 - (0.5 / 0.7) ** 3, 1 - (0.5 / 3.0) ** 3])
    S = np.exp(th.threshold_logsf(t, 0.5, 3.0, kind="pareto"))
    np.testing.assert_allclose(G + S, 1.0)


@pytest.mark.parametrize("kind", th.KINDS)
def test_cdf_plus_sf_is_one_and_bins(kind):
    lam = np.array([3.0, 5.0, 2.0])
    T = np.array([0.5, 0.65, 0.8])
    shape = {
        "inverse_gaussian": np.array([150.0, 5.0, 250.0]),
        "pareto": np.array([6.0, 8, 3]),
        "gaussian": np.array([0.02, 0.05, 0.01]),
    }[kind]
    r = np.linspace(0.3, 5.0, 200)
    F = th.cdf(r, lam, T, shape, kind=kind)
    S = th.sf(r, lam, T, shape, kind=kind)
    np.testing.assert_allclose(F + S, 1.0, atol=1e-13)
    assert np.all(np.diff(F) >= 0)
    lo, hi = r[:-1], r[1:]
    lb = th.log_bin_prob(lo, hi, lam, T, shape, kind=kind)
    np.testing.assert_allclose(np.exp(lb), np.diff(F), rtol=1e-8, atol=1e-15)
    for j in range(0, lo.size, 9):  # bin probabilities = integrals of the density
        want = integrate.quad(
            lambda x: np.exp(th.logpdf(x, lam, T, shape, kind=kind)), lo[j], hi[j], epsrel=1e-12
        )[0]
        assert np.exp(lb[j]) == pytest.approx(want, rel=1e-9, abs=1e-300)
    # the edge-sharing path equals the elementwise path
    lb2 = th.log_bin_prob(lo, hi, lam, T, shape, kind=kind, shared_edges=True)
    np.testing.assert_allclose(lb, lb2, rtol=1e-13)
    w = th.origin_weights(r[r > 0.6], lam, T, shape, kind=kind)
    np.testing.assert_allclose(w.sum(axis=-1), 1.0, rtol=1e-12)


def test_gaussian_law_against_scipy():
    """One channel with Gaussian thresholds is scipy's exponnorm (an independent route):
    K = 1 / (Lam sigma), loc T, scale sigma; the threshold law itself is scipy's norm."""
    lam, T, sigma = np.array([0.0, 40.0, 0.0]), np.array([0.5, 0.6, 0.7]), 0.015
    shape = np.full(3, sigma)
    r = np.linspace(0.5, 0.75, 101)
    ref = stats.exponnorm(1.0 / (40.0 * sigma), loc=0.6, scale=sigma)
    np.testing.assert_allclose(
        np.exp(th.logpdf(r, lam, T, shape, kind="gaussian")), ref.pdf(r), rtol=1e-10
    )
    np.testing.assert_allclose(th.cdf(r, lam, T, shape, kind="gaussian"), ref.cdf(r), atol=1e-13)
    np.testing.assert_allclose(th.sf(r, lam, T, shape, kind="gaussian"), ref.sf(r), rtol=1e-9)
    t = np.linspace(0.4, 0.8, 9)
    np.testing.assert_allclose(
        th.threshold_logcdf(t, 0.6, sigma, kind="gaussian"), stats.norm.logcdf(t, 0.6, sigma)
    )
    np.testing.assert_allclose(
        th.threshold_logsf(t, 0.6, sigma, kind="gaussian"), stats.norm.logsf(t, 0.6, sigma)
    )


def test_kernels_namespace():
    k = th.kernels("pareto")
    assert {"logpdf", "cdf", "log_bin_prob", "origin_weights"} <= set(vars(k))
