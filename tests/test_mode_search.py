"""The posterior-mode search (``_mcmc.find_mode``, step 2 of ``cardiotone.inference``) on a
posterior with several optima: nsr001's whole record under ConstantRates (censored), where
one differential-evolution search ends in one of three optima (log posterior -468 685 at
T_vag 0.907 s, -468 914 at 0.618 s, -469 218 at 0.579 s)."""

from __future__ import annotations

import numpy as np
import pytest

from cardiotone import _mcmc
from cardiotone import priors as priors_mod
from cardiotone.models import ConstantRates

BEST = -468_685.0  # the best optimum (reached from every fit's median, analyses/15 search)


@pytest.fixture(scope="module")
def whole_record_posterior(nsr001):
    model = ConstantRates().bind(nsr001)
    return _mcmc.LogPosterior(model, nsr001, priors_mod.resolve(model))


@pytest.mark.parametrize("seed", [1, 6])
def test_the_search_reaches_the_best_of_three_optima(whole_record_posterior, seed):
    """Seeds 1 and 6 are two where three searches sharing one pool of candidates, all by
    ``currenttobest1bin``, ended in the -468 914 optimum (the search before 2026-12-22):
    fresh pools and rotating strategies reach the best, and every end is a real optimum."""
    z_ends, lp_ends = _mcmc.find_mode(whole_record_posterior, np.random.default_rng(seed))
    assert z_ends.shape == (_mcmc.SEARCHES, 6) and lp_ends.shape == (_mcmc.SEARCHES,)
    assert lp_ends[0] == pytest.approx(BEST, abs=0.5)
    assert np.all(np.diff(lp_ends) <= 0)  # best first
    np.testing.assert_allclose(whole_record_posterior(z_ends), lp_ends, rtol=1e-12)
    theta = whole_record_posterior.priors.from_unconstrained(z_ends[:1])[0][0]
    assert theta[5] == pytest.approx(0.907, abs=0.002)  # T_vag of the best optimum
