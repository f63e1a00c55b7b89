"""Simulation-based calibration: the rank statistics, a test that fails on miscalibrated ranks,
and a small SBC of fit() itself (the full one with >= 100 draws is analyses/06_calibration.py)."""

from __future__ import annotations

import numpy as np
import pytest

from cardiotone.checks.sbc import SBCResult, sbc
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates


def _result(ranks, draws=19, bins=4):
    ranks = np.asarray(ranks)
    ok = np.ones(ranks.shape[0], dtype=bool)
    return SBCResult(("a", "b"), ranks, np.zeros(ranks.shape), draws, bins, ok, {})


def test_rank_histogram_and_chi_square(rng):
    uniform = rng.integers(0, 20, size=(400, 2))
    res = _result(uniform)
    hist = res.histogram()
    assert hist.shape == (2, 4) and hist.sum() == 800
    np.testing.assert_array_equal(hist[0], np.bincount(uniform[:, 0] // 5, minlength=4))
    assert res.min_p() > 0.01
    assert res.unconverged == 0 and res.subset(np.arange(400) < 100).ranks.shape == (100, 2)
    # an overconfident posterior puts the truth in the tails: ranks pile at 0 and 19
    tails = np.where(rng.uniform(size=(400, 2)) < 0.5, rng.integers(0, 3, (400, 2)), 19)
    assert _result(tails).min_p() < 1e-6
    # a biased posterior shifts the mean rank
    biased = rng.integers(10, 20, size=(400, 2))
    table = _result(biased).table()
    assert (table["p_value"] < 1e-6).all() and (table["mean_rank"] > 0.7).all()


def test_bins_must_divide_ranks():
    with pytest.raises(BadInput, match="divisible"):
        sbc(ConstantRates(), draws=20, bins=4)


@pytest.mark.slow
def test_small_sbc_passes_and_catches_an_overconfident_sampler():
    """20 prior draws, N = 200, short runs: the ranks of every parameter pass the chi-square
    test (Bonferroni over the 6 parameters; min p 0.16 at this seed), while the same fits
    with their posterior draws pulled halfway to the posterior mean (an overconfident
    sampler) fail it (min p 2e-4; 0.002 at 70%). With 10 simulations the test could not fail:
    every truth outside every draw still gave min p 0.028. (About 10 minutes on a loaded
    2-core machine.)"""
    res = sbc(
        ConstantRates(),
        n_sims=20,
        n=200,
        draws=9,
        bins=5,
        nwalkers=12,
        chains=2,
        max_steps=250,
        rng=2026,
    )
    assert res.ranks.shape == (20, 6)
    assert np.all((res.ranks >= 0) & (res.ranks <= 9))
    assert res.min_p() > 0.01, res.table()
    mean = res.posterior.mean(axis=1, keepdims=True)
    for scale in (0.5, 0.7):
        overconfident = res.with_posterior(mean + scale * (res.posterior - mean))
        assert overconfident.min_p() < 0.01, (scale, overconfident.table())


def test_history_models_need_a_fixed_history():
    from cardiotone.models import FeedbackRates

    with pytest.raises(BadInput, match="conditions on its first 8 intervals"):
        sbc(FeedbackRates(), n_sims=1, draws=9, bins=5)
    with pytest.raises(BadInput, match="history"):
        sbc(FeedbackRates(), n_sims=1, draws=9, bins=5, history=[0.8] * 7)
    res = sbc(
        FeedbackRates(likelihood="density"),
        n_sims=1,
        n=60,
        draws=9,
        bins=5,
        nwalkers=12,
        chains=2,
        max_steps=50,
        resolution=None,
        history=[0.8] * 8,
        rng=1,
    )
    assert res.ranks.shape == (1, 6) and res.settings["history"] == [0.8] * 8


def test_with_posterior_reranks_and_checks_shape(rng):
    """Ranks recomputed among other draws: truths far below every draw rank 0; the shape is
    checked."""
    truths = rng.normal(size=(30, 2))
    post = truths[:, None, :] + rng.normal(size=(30, 19, 2))
    res = SBCResult(("a", "b"), np.zeros((30, 2), int), truths, 19, 4, np.ones(30, bool), {})
    again = res.with_posterior(post)
    np.testing.assert_array_equal(again.ranks, np.sum(post < truths[:, None, :], axis=1))
    assert (res.with_posterior(post + 100.0).ranks == 0).all()
    with pytest.raises(BadInput, match="shape"):
        res.with_posterior(post[:, :5])


def test_checkpoint_resumes_to_the_uninterrupted_result(tmp_path):
    """A run stopped after some simulations resumes from its checkpoint and ends equal to an
    uninterrupted run; a checkpoint of other settings is refused."""
    kw = {"n_sims": 2, "n": 60, "draws": 9, "bins": 5, "nwalkers": 12, "max_steps": 50}
    whole = sbc(ConstantRates(), rng=7, **kw)
    ck = tmp_path / "sbc.npz"
    part = sbc(ConstantRates(), rng=7, checkpoint=ck, **kw)
    with np.load(ck) as z:
        assert z["kept"].shape[0] == 2
    np.testing.assert_array_equal(part.ranks, whole.ranks)
    # keep only the first simulation in the checkpoint, as a run killed after it leaves it
    with np.load(ck) as z:
        key, kept, conv = z["key"], z["kept"][:1], z["converged"][:1]
    np.savez(ck, key=key, kept=kept, converged=conv)
    resumed = sbc(ConstantRates(), rng=7, checkpoint=ck, **kw)
    np.testing.assert_array_equal(resumed.ranks, whole.ranks)
    np.testing.assert_array_equal(resumed.posterior, whole.posterior)
    with pytest.raises(BadInput, match="other settings"):
        sbc(ConstantRates(), rng=8, checkpoint=ck, **kw)
