"""Tone trajectories (cardiotone.track): the grid filter against brute force, calibration on
data simulated with a moving vagal rate, the Track contract, resume, bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import cardiotone as ct
from cardiotone import _gridfilter, _gridterms, priors, tracking
from cardiotone.errors import BadInput, TooFewIntervals
from cardiotone.models import ConstantRates, HistoryRates, InverseGaussianAR
from cardiotone.records import RRSeries

# a race whose three channels all matter (each wins 20-50% of beats), history as in nsr001
TRUTH = {"lam_sym": 1.0, "lam_int": 0.8, "lam_vag": 3.0, "T_sym": 0.35, "T_int": 0.55,
         "T_vag": 0.75, "a_1": 0.3, "a_2": 0.1}  # fmt: skip


def _path(n, shape="sine", period_s=1800.0, rr_mean=0.9):
    """theta per interval with lam_vag varying in time (log-sinusoid, step or drift)."""
    t = np.arange(n) * rr_mean
    if shape == "sine":
        lv = 3.0 * np.exp(0.6 * np.sin(2 * np.pi * t / period_s))
    elif shape == "step":
        lv = np.where(t < t[-1] / 2, 2.0, 5.0)
    else:
        lv = 2.0 * np.exp(1.0 * t / t[-1])
    theta = np.tile(
        [TRUTH[k] for k in HistoryRates(2, thresholds="fixed", center=rr_mean).param_names], (n, 1)
    )
    theta[:, 2] = lv
    return theta


@pytest.mark.parametrize(
    "axes, sigma, n",
    [
        ([[-0.5, 0.0, 0.4], [0.1, 0.6]], [0.3, 0.5], 4),
        ([[-0.5, 0.0, 0.4], [0.1, 0.6], [-1.0, -0.8]], [0.3, 0.5, 0.2], 3),
        ([[-0.5, 0.1, 0.4, 0.9]], [0.4], 4),
    ],
    ids=["2d", "3d", "1d"],
)
def test_forward_backward_equal_brute_force_enumeration(axes, sigma, n):
    # 3 x 2 (x 2) grids, a few steps: the smoothed laws and the marginal likelihood by summing
    # over all G^n state paths of the discretised walk
    rng = np.random.default_rng(3)
    K = _gridfilter.walk_kernels([np.array(a) for a in axes], sigma)
    G = int(np.prod([len(a) for a in axes]))
    L = rng.normal(size=(G, n))
    init = rng.random(G)
    init /= init.sum()
    # the joint transition on the flattened grid (C order over the axes), T[new, old]
    T = np.einsum("ad,be,cf->abcdef", *K).reshape(G, G)
    pred, filt, logml = _gridfilter.forward(init, L, K)
    gamma, _ = _gridfilter.backward(np.ones(G), L, filt, K)
    post = np.zeros((n, G))
    total = 0.0
    for path in itertools.product(range(G), repeat=n):
        w = sum(init[g0] * T[path[0], g0] for g0 in range(G))
        for k in range(1, n):
            w *= T[path[k], path[k - 1]]
        w *= np.exp(sum(L[path[k], k] for k in range(n)))
        total += w
        for k in range(n):
            post[k, path[k]] += w
    np.testing.assert_allclose(logml, np.log(total), rtol=1e-12)
    np.testing.assert_allclose(gamma, post / total, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(pred[0], T @ init, rtol=1e-12)


@pytest.mark.parametrize(
    "model",
    [HistoryRates(), HistoryRates(2, thresholds="fixed"), ConstantRates()],
    ids=["history-gauss", "history-fixed", "constant"],
)
def test_grid_terms_split_over_threads_equal_one_thread(model, monkeypatch):
    # threaded rows and the censored shortcut (log of the PIT's bin mass) against one thread
    # and the model's own pointwise log-likelihood, on a block after the segment start
    data = RRSeries.from_rr(0.8 + 0.05 * np.sin(np.arange(400) / 7.0), fs=128)
    model = model.bind(data)
    values = {**TRUTH, "a_2": 0.0, "jitter": 0.02}
    theta = np.array([values.get(n, 0.0) for n in model.param_names])
    rows = np.repeat(theta[None], 40, axis=0)
    rows[:, 1] *= np.linspace(0.7, 1.4, 40)  # lam_int varies over the rows
    monkeypatch.setenv("NUMBA_NUM_THREADS", "4")
    many = _gridterms.block_terms(model, rows, data, 0, 100, 300)
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    one = _gridterms.block_terms(model, rows, data, 0, 100, 300)
    direct = _gridterms.block_terms(model, rows, data, 0, 100, 300, pit=False)[0]
    for x, y in zip(many, one, strict=True):
        np.testing.assert_array_equal(x, y)
    assert np.isfinite(one[0]).all() and not one[3].any()
    np.testing.assert_allclose(one[0], direct, rtol=1e-9, atol=1e-11)
    assert _gridterms.threads() == 1


def test_grid_quantiles_of_a_known_law():
    # a lognormal law on a fine 1-D grid: q05/median/q95 within a cell of the exact ones
    ax = np.linspace(-3, 3, 301)
    g = _gridfilter.Grid([ax], np.exp(ax)[:, None], {})
    w = np.exp(-0.5 * (ax / 0.7) ** 2)
    q = _gridfilter.quantiles((w / w.sum())[None, :], g, ["x"])[0, 0]
    exact = np.exp(0.7 * np.array([-1.6448536, 0.0, 1.6448536]))
    np.testing.assert_allclose(np.log(q), np.log(exact), atol=0.02)


def test_grid_stays_inside_the_model_support():
    """A tracked jitter is cut where it would reach T_sym / 6 (HistoryRates' support with
    Gaussian thresholds), the rates' axes are not cut, and two tracked parameters that
    constrain each other are narrowed together until the grid is inside."""

    model = HistoryRates(2, thresholds="gaussian", center=0.8)
    pri = priors.resolve(model)
    static = np.array([1.0, 50.0, 0.5, 0.3, 0.6, 0.7, 0.3, 0.1, 0.02])
    names = list(model.param_names)
    cols = [names.index("lam_int"), names.index("jitter")]
    g = _gridfilter.make_grid(model, pri, static, cols, ("lam_int", "jitter"), 15, 2.5)
    jit = np.exp(g.axes[1])
    assert jit.max() < 0.3 / 6 < 0.02 * np.exp(2.5) and jit.max() > 0.049
    assert jit.min() == pytest.approx(0.02 * np.exp(-2.5))
    np.testing.assert_allclose(np.exp(g.axes[0][[0, -1]]), 50.0 * np.exp([-2.5, 2.5]))
    assert np.all(model.support(g.rows))
    # T_sym and the jitter constrain each other (jitter < T_sym / 6): both axes are narrowed
    # together until every point is inside
    both = [names.index("T_sym"), names.index("jitter")]
    g = _gridfilter.make_grid(model, pri, static, both, ("T_sym", "jitter"), 15, 2.5)
    assert np.all(model.support(g.rows))
    alone = _gridfilter.make_grid(model, pri, static, both[1:], ("jitter",), 15, 2.5)
    assert np.ptp(g.axes[1]) < np.ptp(alone.axes[0]) and np.ptp(g.axes[0]) > 0.1


def test_axis_scales_are_what_one_interval_resolves():
    # lam_int large (waits of 0.1 ms) and silent nerves: RR_k - s_k ~ N(T_int, jitter^2), whose
    # Fisher information per interval is T_int^2 / jitter^2 for log T_int and 2 for log jitter;
    # lam_int is barely resolved (scale 1, the rates' +-span log units)
    model = HistoryRates(2, thresholds="gaussian", likelihood="density", center=0.8)
    values = {"lam_sym": 1e-3, "lam_int": 1e4, "lam_vag": 1e-3, "T_sym": 0.5, "T_int": 0.8,
              "T_vag": 1.2, "a_1": 0.3, "a_2": 0.1, "jitter": 0.02}  # fmt: skip
    theta = np.array([values[n] for n in model.param_names])
    data = tracking.simulate_path(model, np.tile(theta, (20000, 1)), rng=6)
    names = list(model.param_names)
    cols = [names.index(n) for n in ("lam_int", "jitter", "T_int")]
    scales = _gridfilter.axis_scales(model.bind(data), data, theta, cols)
    np.testing.assert_allclose(scales, [1.0, 2**-0.5, 0.02 / 0.8], rtol=0.03)
    g = _gridfilter.make_grid(model, priors.resolve(model), theta, cols,
                              ("lam_int", "jitter", "T_int"), 9, 2.5, scales)  # fmt: skip
    np.testing.assert_allclose(np.ptp(g.axes[2]), 2 * 2.5 * 0.02 / 0.8, rtol=0.03)
    assert g.rows.shape == (9**3, model.ndim) and np.all(model.support(g.rows))


@pytest.fixture(scope="module")
def sine_track():
    model = HistoryRates(2, thresholds="fixed", center=0.9)
    theta = _path(3000)
    data = tracking.simulate_path(model, theta, rng=11, resolution=1 / 128)
    tr = ct.track(
        data, HistoryRates(2, thresholds="fixed"), grid=24, fit_beats=1500, rng=5, progress=False
    )
    return theta, data, tr


def test_bands_cover_a_moving_vagal_rate(sine_track):
    theta, data, tr = sine_track
    j = tr.parameters.index("lam_vag")
    q = tr.quantiles[j]
    ok = np.isfinite(q[:, 1])
    inside = (q[ok, 0] <= theta[ok, 2]) & (theta[ok, 2] <= q[ok, 2])
    # one seed, autocorrelated errors: a loose band around the nominal 90%
    assert 0.7 <= inside.mean() <= 1.0, inside.mean()
    # and the trajectory follows the sinusoid (not a constant)
    assert np.corrcoef(np.log(q[ok, 1]), np.log(theta[ok, 2]))[0, 1] > 0.7
    # the one-step PIT is uniform where the model holds
    ks = tr.segment_ks(1000)
    assert ks.inside.all(), ks


def test_track_contract_and_roundtrip(sine_track, tmp_path):
    _, data, tr = sine_track
    df = tr.to_dataframe()
    assert list(df.columns) == ["time_s", "parameter", "median", "q05", "q95"]
    assert {"lam_sym", "lam_vag", "P_vag"} <= set(df.parameter)
    assert np.all(df.q05 <= df["median"]) and np.all(df["median"] <= df.q95)
    u = tr.pit()
    assert u.shape == (len(data),) and np.isnan(u[:2]).all() and np.isfinite(u[2:]).all()
    assert ((u[2:] > 0) & (u[2:] < 1)).all()
    np.testing.assert_allclose(tr.time_s, data.times - (data.times[0] - data.rr[0]))
    path = tr.save(tmp_path / "track.nc")
    back = ct.load_track(path)
    np.testing.assert_array_equal(back.quantiles, tr.quantiles)
    np.testing.assert_array_equal(back.u, tr.u)
    assert back.parameters == tr.parameters and back.sigma == tr.sigma
    assert back.meta["data_sha256"] == data.sha256


def test_a_killed_run_resumes_to_the_same_track(tmp_path, monkeypatch):
    model = HistoryRates(2, thresholds="fixed", center=0.9)
    data = tracking.simulate_path(model, _path(2500, "step"), rng=2, resolution=1 / 128)
    kw = {"grid": 12, "fit_beats": 1000, "rng": 9, "progress": False}
    whole = ct.track(data, HistoryRates(2, thresholds="fixed"), **kw)
    ckpt = tmp_path / "track.ckpt.npz"
    calls = {"n": 0}
    real = tracking.block_terms

    def dying(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 3:  # the third block of the forward pass (search calls not counted)
            raise KeyboardInterrupt
        return real(*args, **kw)

    def counting(*args, **kw):
        if not kw.get("pit", True):
            calls["n"] -= 1  # calls of the search do not count
        return dying(*args, **kw)

    monkeypatch.setattr(tracking, "CHECKPOINT_EVERY", 0.0)
    monkeypatch.setattr(tracking, "block_terms", counting)
    with pytest.raises(KeyboardInterrupt):
        ct.track(data, HistoryRates(2, thresholds="fixed"), checkpoint=ckpt, **kw)
    monkeypatch.setattr(tracking, "block_terms", real)
    again = ct.track(data, HistoryRates(2, thresholds="fixed"), checkpoint=ckpt, **kw)
    np.testing.assert_array_equal(again.quantiles, whole.quantiles)
    np.testing.assert_array_equal(again.u, whole.u)
    other = tracking.simulate_path(model, _path(2500, "step"), rng=3, resolution=1 / 128)
    with pytest.raises(BadInput, match="another run"):
        ct.track(other, HistoryRates(2, thresholds="fixed"), checkpoint=ckpt, **kw)


def test_long_gaps_split_the_trajectory():
    model = ConstantRates()
    theta = np.tile([1.0, 0.8, 3.0, 0.35, 0.55, 0.75], (900, 1))
    d = tracking.simulate_path(model, theta, rng=4, resolution=1 / 128)
    # cut 300 intervals out of the middle: a gap of ~4 min
    keep = np.r_[0:300, 600:900]
    gapped = RRSeries(times=d.times[keep], rr=d.rr[keep], symbols=d.symbols[keep],
                      resolution=d.resolution)  # fmt: skip
    segs, gaps = tracking._segments(gapped, 30.0, 100, 0)
    assert segs == [(0, 300), (300, 600)] and len(gaps) == 1 and gaps[0]["gap_s"] > 100


def test_bad_input():
    model = HistoryRates(2, thresholds="fixed", center=0.9)
    data = tracking.simulate_path(model, _path(400), rng=1, resolution=1 / 128)
    with pytest.raises(TooFewIntervals, match="no run of >= 500"):
        ct.track(data, min_segment=500, progress=False)
    with pytest.raises(BadInput, match="not a parameter"):
        ct.track(data, tracked=("lam_foo",), progress=False)
    with pytest.raises(BadInput, match="only positive"):
        ct.track(data, tracked=("a_1",), progress=False)
    with pytest.raises(BadInput, match="cannot be tracked"):
        ct.track(data, InverseGaussianAR(order=2), progress=False)
    with pytest.raises(BadInput, match="grid="):
        ct.track(data, grid=3, progress=False)
    with pytest.raises(BadInput, match="at most 6400 points over the 3"):
        ct.track(data, tracked=("lam_sym", "lam_int", "lam_vag"), grid=40, progress=False)
    with pytest.raises(BadInput, match="one to three"):
        ct.track(data, tracked=("lam_sym", "lam_int", "lam_vag", "T_sym"), progress=False)
    with pytest.raises(BadInput, match="RRSeries"):
        ct.track(data.rr, progress=False)


def test_default_tracking_model_and_parameters():
    # the adequacy study's race (order 8, jittered thresholds) and what it identifies
    model = tracking.default_model()
    assert model.config() == HistoryRates().config()
    assert (model.order, model.thresholds) == (8, "gaussian")
    assert tracking.default_tracked(model) == ("lam_int", "jitter", "T_int")
    # with a static estimate: the rate and threshold of the channel carrying most beats
    vagal = {"lam_sym": 0.09, "lam_int": 2.1, "lam_vag": 38.0, "T_sym": 0.56, "T_int": 0.69,
             "T_vag": 0.74, "jitter": 0.013}  # fmt: skip
    theta = np.array([vagal.get(n, 0.0) for n in model.param_names])
    assert tracking.default_tracked(model, theta) == ("lam_vag", "jitter", "T_vag")
    theta[model.param_names.index("lam_sym")] = 90.0
    assert tracking.default_tracked(model, theta) == ("lam_sym", "jitter", "T_sym")
    assert tracking.default_tracked(HistoryRates(2, thresholds="fixed")) == ("lam_sym", "lam_vag")
    from cardiotone.workflow import TRACK_MODEL_NAMES, make_track_model

    assert TRACK_MODEL_NAMES == ("history", "history-fixed")
    assert make_track_model("history").config() == model.config()
    fixed = make_track_model("history-fixed")
    assert (fixed.order, fixed.thresholds) == (2, "fixed")
    with pytest.raises(BadInput, match="unknown tracking model 'igar'"):
        make_track_model("igar")
    with pytest.raises(BadInput, match="cohort --track follows one of history, history-fixed"):
        ct.fit_cohort(["nsr001"], out="unused", model="constant", track=True, progress=False)
