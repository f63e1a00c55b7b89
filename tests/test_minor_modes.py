"""Ensembles in a minor mode (``_mcmc.diagnose``, step 4 of ``cardiotone.inference``): the
Gelfand-Dey mass estimate against closed forms and quadrature, the set-aside rule on
synthetic chains, and a whole fit whose set-aside ensembles leave the posterior."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.stats as st
from scipy.integrate import quad

from cardiotone import _mcmc
from cardiotone import priors as priors_mod


def test_log_mass_of_a_gaussian_equals_its_normaliser(rng):
    """Draws from N(m, S) with lp = -(z-m)' S^-1 (z-m) / 2 + c: the mass is
    c + log sqrt((2 pi)^d det S), in closed form."""
    d, c = 4, -37.2
    a = rng.standard_normal((d, d))
    cov = a @ a.T + 0.5 * np.eye(d)
    m = rng.standard_normal(d)
    z = rng.multivariate_normal(m, cov, size=(2000, 8))
    dev = z - m
    lp = c - 0.5 * np.einsum("...i,...i->...", dev, np.linalg.solve(cov, dev[..., None])[..., 0])
    exact = c + 0.5 * (d * np.log(2 * np.pi) + np.linalg.slogdet(cov)[1])
    assert _mcmc.log_mass(z, lp) == pytest.approx(exact, abs=0.02)


def test_log_mass_of_a_skewed_density_matches_quadrature(rng):
    """A gamma(3) shape in log space (far from normal): the estimate against quad."""
    k = 3.0

    def logp(z):
        return k * z - np.exp(z) + 5.0

    z = np.log(rng.gamma(k, size=(4000, 8)))[..., None]
    exact = np.log(quad(lambda t: np.exp(logp(t)), -30, 10)[0])
    assert _mcmc.log_mass(z, logp(z[..., 0])) == pytest.approx(exact, abs=0.02)


def test_log_mass_is_nan_without_spread():
    z = np.zeros((50, 8, 2))
    assert np.isnan(_mcmc.log_mass(z, np.zeros((50, 8))))


def _chains(rng, offsets, log_weights, c=4, n=600, w=16, d=2):
    """Stationary N(offset_k, I) draws for ensemble k, with the log density of the mixture
    of the distinct modes, exp(log_weight) N(offset, I) each (far apart, so an ensemble's mass
    is exp(its mode's log_weight) up to a common constant)."""
    z = rng.standard_normal((c, n, w, d)) + np.asarray(offsets)[:, None, None, :]
    lp = np.full(z.shape[:3], -np.inf)
    for off, lw in dict(zip(offsets, log_weights, strict=True)).items():
        lp = np.logaddexp(lp, lw - 0.5 * np.sum((z - np.asarray(off)) ** 2, axis=-1))
    return z, lp


def test_a_minor_mode_is_set_aside_and_the_rest_converge(rng):
    """One ensemble of four in a mode holding e^-11 of the main one's mass is set aside: the
    other three converge, its median and mass are still reported; an ensemble in a mode of
    comparable mass (e^-2) is not set aside and the fit does not converge."""
    pri = priors_mod.Priors(("a", "b"), (st.norm(0, 10), st.norm(0, 10)))
    main, far = (0.0, 0.0), (12.0, 0.0)
    z, lp = _chains(rng, [main, main, far, main], [0.0, 0.0, -11.0, 0.0])
    d = _mcmc.diagnose(z, lp, pri, ["a", "b"])
    assert d.converged, d.failed
    assert d.kept.tolist() == [True, True, False, True]
    assert d.log_mass[2] == pytest.approx(-11.0, abs=0.3)
    assert abs(d.ensemble_medians[2, 0] - 12.0) < 0.2 and abs(d.ensemble_medians[0, 0]) < 0.2
    z, lp = _chains(rng, [main, main, far, main], [0.0, 0.0, -2.0, 0.0])
    d = _mcmc.diagnose(z, lp, pri, ["a", "b"])
    assert d.kept.all() and not d.converged
    assert any(f.startswith("ensembles disagree") for f in d.failed), d.failed


def test_a_small_mass_at_the_same_height_is_not_set_aside(rng):
    """An ensemble e^-8 as wide as the others, at the same log density (a small mass that
    the estimate's noise could also produce): kept, since its median log density is not
    below the heaviest ensemble's."""
    pri = priors_mod.Priors(("a",), (st.norm(0, 10),))
    z = rng.standard_normal((4, 600, 16, 1))
    z[2] *= np.exp(-8.0)
    lp = -0.5 * np.sum(z**2, axis=-1)
    lp[2] = -0.5 * np.sum((z[2] * np.exp(8.0)) ** 2, axis=-1)
    d = _mcmc.diagnose(z, lp, pri, ["a"])
    assert d.log_mass[2] == pytest.approx(-8.0, abs=0.3) and d.kept.all()


def test_messages_name_the_ensembles_by_their_own_number(rng):
    """With ensemble 0 set aside, a disagreement among the rest names ensembles 1-3."""
    pri = priors_mod.Priors(("a", "b"), (st.norm(0, 10), st.norm(0, 10)))
    offsets = [(30.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 14.0)]
    z, lp = _chains(rng, offsets, [-20.0, 0.0, 0.0, -0.5])
    d = _mcmc.diagnose(z, lp, pri, ["a", "b"])
    assert d.kept.tolist() == [False, True, True, True]
    msg = [f for f in d.failed if f.startswith("ensembles disagree")]
    assert msg and "R-hat between the 3 ensembles" in msg[0], d.failed


def test_set_aside_ensembles_leave_the_posterior(monkeypatch, tmp_path):
    """A whole fit with the share raised so that every ensemble but the heaviest is set
    aside: the posterior holds only the kept ensemble's walkers (its own number in the
    ``ensemble`` coordinate), Convergence names the others, one ensemble kept cannot
    converge (no agreement to check), the report says so, and the saved fit reads back the
    same."""
    from cardiotone import load_fit
    from cardiotone.inference import ConvergenceWarning, fit
    from cardiotone.models import ConstantRates
    from cardiotone.report import _convergence_section
    from cardiotone.workflow import DEMO_TRUTH

    monkeypatch.setattr(_mcmc, "MINOR_MASS", 1.0 - 1e-12)
    monkeypatch.setattr(_mcmc, "MINOR_GAP", -np.inf)
    model = ConstantRates()
    data = model.simulate(model.as_theta(DEMO_TRUTH), 300, rng=5, resolution=1 / 128)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        f = fit(model, data, nwalkers=12, chains=3, max_steps=300, rng=5, progress=False)
    conv = f.convergence
    assert len(conv.set_aside) == 2 and len(conv.ensemble_log_mass) == 3
    (kept,) = set(range(3)) - set(conv.set_aside)
    assert conv.ensemble_log_mass[kept] == 0.0
    post = f.posterior["posterior"]
    assert post.sizes["chain"] == 12 and set(post["ensemble"].values.tolist()) == {kept}
    assert f.posterior["log_likelihood"].sizes["chain"] == 12
    assert "set aside in a minor mode" in str(conv)
    assert not conv.converged and any(m.startswith(_mcmc.TOO_FEW) for m in conv.failed)
    back = load_fit(f.save(tmp_path / "fit.nc"))
    assert back.convergence.set_aside == conv.set_aside
    ens = _convergence_section(back)["ensembles"]
    assert ens["set_aside"] == list(conv.set_aside) and "set aside" in ens["verdict"]
