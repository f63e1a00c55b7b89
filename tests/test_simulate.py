"""The pooled and de-pooled generators of Case I: shapes, reproducibility, the race's laws
(winner's wait ~ Exp(Lam) independent of the origin, origin ~ lambda_i / Lam), quantisation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates
from cardiotone.simulate import simulate_beats, simulate_constant

LAM = np.array([3.0, 5.0, 2.0])
T = np.array([0.5, 0.65, 0.8])


@pytest.mark.parametrize("generator", ["depooled", "pooled"])
def test_shapes_and_reproducibility(generator):
    lam = np.stack([LAM, 2 * LAM, LAM[::-1]])
    rr = simulate_constant(lam, T, 100, generator=generator, rng=1)
    assert rr.shape == (3, 100)
    np.testing.assert_array_equal(rr, simulate_constant(lam, T, 100, generator=generator, rng=1))
    assert not np.array_equal(rr, simulate_constant(lam, T, 100, generator=generator, rng=2))
    shape = np.full(3, 50.0)
    for kind in ("inverse_gaussian", "pareto"):
        x = simulate_constant(lam[:, None, :], T, 7, thresholds=kind, shape=shape, rng=0)
        assert x.shape == (3, 1, 7) and np.all(x > 0)


@pytest.mark.parametrize("generator", ["depooled", "pooled"])
def test_race_laws(generator):
    """Fixed thresholds: RR - T_origin is the winner's wait, Exp(Lam) whatever the origin;
    origins occur with probability lambda_i / Lam [21]."""
    beats = simulate_beats(LAM, T, 60_000, generator=generator, rng=3)
    Lam = LAM.sum()
    wait = beats.rr - T[beats.origin]
    for i in range(3):
        w = wait[beats.origin == i]
        assert stats.kstest(w, "expon", args=(0, 1 / Lam)).pvalue > 0.01
    freq = np.bincount(beats.origin, minlength=3) / beats.origin.size
    np.testing.assert_allclose(freq, LAM / Lam, atol=0.01)


@pytest.mark.parametrize("generator", ["depooled", "pooled"])
def test_zero_rate_channel_never_wins(generator):
    beats = simulate_beats([0.0, 4.0, 3.0], T, 5000, generator=generator, rng=4)
    assert not np.any(beats.origin == 0)


def test_rows_follow_their_own_parameters():
    m = ConstantRates("fixed", "density")
    theta = np.array([[3.0, 5.0, 2.0, 0.5, 0.65, 0.8], [1.0, 1.0, 6.0, 0.4, 0.7, 0.9]])
    rr = simulate_constant(theta[:, :3], theta[:, 3:], 20_000, rng=5)
    for row, x in zip(theta, rr, strict=True):
        assert stats.kstest(x, lambda r, row=row: m.cdf(r, row)).pvalue > 0.01


@pytest.mark.parametrize("kind", ["inverse_gaussian", "pareto"])
def test_random_thresholds_are_drawn_per_beat(kind):
    """The threshold part RR - wait has the winner's threshold law: E[RR] = 1/Lam + E[T]."""
    shape = np.array([40.0, 60.0, 80.0]) if kind == "inverse_gaussian" else np.array([4, 5, 6.0])
    rr = simulate_constant(LAM, T, 200_000, thresholds=kind, shape=shape, rng=6)
    theta = np.concatenate([LAM, T, shape])
    m = ConstantRates(kind)
    assert abs(rr.mean() - m.mean_rr(theta)) < 4 * np.sqrt(m.var_rr(theta) / rr.size)
    assert np.unique(rr).size == rr.size  # continuous thresholds: no repeated values


def test_quantisation_rounds_beat_times():
    d = 1 / 128
    exact = simulate_constant(LAM, T, 1000, rng=7)
    q = simulate_constant(LAM, T, 1000, rng=7, resolution=d)
    np.testing.assert_allclose(q / d, np.rint(q / d), atol=1e-9)
    # beat times differ by at most half a step, so RR by at most one step
    assert np.max(np.abs(np.cumsum(q) - np.cumsum(exact))) <= d / 2 + 1e-12
    assert np.max(np.abs(q - exact)) <= d + 1e-12


def test_bad_arguments():
    with pytest.raises(BadInput, match="generator"):
        simulate_constant(LAM, T, 10, generator="merged")
    with pytest.raises(BadInput, match="n="):
        simulate_constant(LAM, T, 0)
    with pytest.raises(BadInput, match="last axis of 3"):
        simulate_constant(LAM[:2], T, 10)
    with pytest.raises(BadInput, match="positive sum"):
        simulate_constant([0.0, 0.0, 0.0], T, 10)
    with pytest.raises(BadInput, match="needs the shape"):
        simulate_constant(LAM, T, 10, thresholds="pareto")
    with pytest.raises(BadInput, match="thresholds="):
        simulate_constant(LAM, T, 10, thresholds="gamma", shape=LAM)
    with pytest.raises(BadInput, match="resolution"):
        simulate_constant(LAM, T, 10, resolution=0.0)
