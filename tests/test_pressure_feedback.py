"""FeedbackRates(drive="pressure"): Ottesen's pressure sigmoids against independent routes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.special import expit

from cardiotone import RRSeries
from cardiotone.errors import BadInput
from cardiotone.models import ConstantRates, FeedbackRates
from cardiotone.models.pressure_feedback import PressureFeedbackRates, sensed_pressure

THETA = {"sym": 2.0, "lam_int": 3.0, "parasym": 1.5, "T_sym": 0.45, "T_int": 0.6, "T_vag": 0.8}


def _data(rng, n=400, fs=250.0):
    """Intervals quantised at 1/fs with a systolic pressure swinging around 93 mmHg."""
    rr = np.round((0.75 + 0.05 * rng.standard_normal(n)).clip(0.5) * fs) / fs
    times = np.cumsum(rr)
    sys_p = 93 + 12 * np.sin(np.arange(n) / 6) + 3 * rng.standard_normal(n)
    meta = {"pressure": {"times": times, "systolic": sys_p, "mean": sys_p - 20}}
    return RRSeries.from_rr(rr, fs=fs, meta=meta), sys_p


def test_drive_builds_the_pressure_model():
    m = FeedbackRates(drive="pressure", fixed={"tau_sym": 2, "tau_vag": 1})
    assert type(m) is PressureFeedbackRates and m.config()["drive"] == "pressure"
    assert "pref_sym" in m.all_params and "rrref_sym" not in m.all_params
    assert type(FeedbackRates()) is FeedbackRates
    with pytest.raises(BadInput, match="drive="):
        FeedbackRates(drive="volume")
    with pytest.raises(BadInput, match="delay_unit='beats'"):
        FeedbackRates(drive="pressure", delay_unit="seconds", fixed={"tau_sym": 2.0})


def test_rebuilt_from_its_config():
    from cardiotone.fitresult import _model_from_spec
    from cardiotone.inference import _model_spec

    m = FeedbackRates(drive="pressure", pressure="mean", fixed={"tau_sym": 3, "tau_vag": 1})
    r = _model_from_spec(_model_spec(m))
    assert type(r) is PressureFeedbackRates and r.config() == m.config()


def test_likelihood_against_constant_rates_per_interval(rng):
    """Each modelled interval has the Eq. 16 law at the rates of its sensed pressure: the sum
    of one-interval ConstantRates likelihoods at those rates (an independent route)."""
    data, p = _data(rng, n=60)
    m = FeedbackRates(drive="pressure", fixed={"tau_sym": 3, "tau_vag": 1})
    theta = m.as_theta(THETA)
    total = float(m.log_likelihood(theta, data))
    direct = float(m.log_likelihood(theta, data, method="direct"))
    point = m.log_likelihood(theta, data, pointwise=True)
    want = []
    const = ConstantRates()
    for k in range(3, 60):
        ls = THETA["sym"] / (1 + (p[k - 3] / 93.0) ** 7)  # T_S(P) of the paper
        lv = THETA["parasym"] / (1 + (p[k - 1] / 93.0) ** -7)  # T_P(P)
        one = RRSeries.from_rr(data.rr[k : k + 1], fs=data.fs)
        th = [ls, THETA["lam_int"], lv, THETA["T_sym"], THETA["T_int"], THETA["T_vag"]]
        want.append(float(const.log_likelihood(np.array(th), one)))
    np.testing.assert_allclose(point, want, rtol=1e-10)
    assert total == pytest.approx(sum(want), rel=1e-10)
    assert direct == pytest.approx(sum(want), rel=1e-10)
    # the sigmoids as the paper writes them, against the model's rates
    lam = m._lam(m.full(theta[None]), p[:5], p[:5], 1)[0]
    np.testing.assert_allclose(lam[:, 0], THETA["sym"] * expit(-7 * np.log(p[:5] / 93)))


def test_simulation_passes_time_rescaling(rng):
    """Open-loop draws on a recorded pressure are uniform under the model's own PIT."""
    data, p = _data(rng, n=3000)
    m = FeedbackRates(drive="pressure", likelihood="density", fixed={"tau_sym": 2, "tau_vag": 1})
    theta = m.as_theta(THETA)
    n0 = m.n_conditioning
    sim = m.simulate_array(theta, 3000 - n0, rng=rng, history=data)
    rr = np.r_[data.rr[:n0], sim]
    new = RRSeries.from_rr(rr, meta={"pressure": {"times": np.cumsum(rr), "systolic": p}})
    u = m.pit(theta, new)
    assert u.size == 3000 - n0
    assert stats.kstest(u, "uniform").pvalue > 1e-3
    # the same draws judged by the RR-driven model with the same rates at RRref are not
    wrong = FeedbackRates(likelihood="density", fixed={"tau_sym": 2, "tau_vag": 1})
    assert stats.kstest(wrong.pit(wrong.as_theta(THETA), new), "uniform").pvalue < 1e-3


def test_sensed_pressure_errors(rng):
    data, _ = _data(rng, n=20)
    bare = RRSeries.from_rr(data.rr, fs=data.fs)
    with pytest.raises(BadInput, match="carries no systolic pressure"):
        sensed_pressure(bare)
    w = data.window(5, beats=10)
    np.testing.assert_array_equal(sensed_pressure(w), data.meta["pressure"]["systolic"][5:15])
    m = FeedbackRates(drive="pressure", fixed={"tau_sym": 2, "tau_vag": 1})
    with pytest.raises(BadInput, match="pass history="):
        m.simulate(m.as_theta(THETA), 5)


def test_replicate_keeps_the_record_and_its_pressures(rng):
    """Replicates have the record's length, its conditioning intervals and its pressures at
    their own beat times, and are uniform under the model's own PIT."""
    data, p = _data(rng, n=3000)
    m = FeedbackRates(drive="pressure", likelihood="density", fixed={"tau_sym": 2, "tau_vag": 1})
    theta = m.as_theta(THETA)
    reps = m.replicate(np.stack([theta, theta]), data, rng=rng)
    assert len(reps) == 2 and not np.array_equal(reps[0].rr, reps[1].rr)
    n0 = m.n_conditioning
    for r in reps:
        assert len(r) == len(data)
        np.testing.assert_array_equal(r.rr[:n0], data.rr[:n0])
        np.testing.assert_array_equal(sensed_pressure(r), p)
        np.testing.assert_array_equal(sensed_pressure(r, "mean"), p - 20)
    assert stats.kstest(m.pit(theta, reps[0]), "uniform").pvalue > 1e-3


def test_tones_are_ottesens_sigmoids():
    m = FeedbackRates(
        drive="pressure", free=[*THETA, "pref_vag"], fixed={"tau_sym": 2, "tau_vag": 1}
    )
    rows = np.stack([m.as_theta({**THETA, "pref_vag": v}) for v in (80.0, 100.0)])
    x = np.array([70.0, 93.0, 120.0])
    t = m.tones(rows, x)
    assert t.shape == (2, 3, 2)
    np.testing.assert_allclose(t[..., 0], np.broadcast_to(1 / (1 + (x / 93) ** 7), (2, 3)))
    np.testing.assert_allclose(t[0, :, 1], 1 / (1 + (x / 80) ** -7))
    np.testing.assert_allclose(t[1, :, 1], 1 / (1 + (x / 100) ** -7))
    assert m.tones(rows[0], x).shape == (3, 2)
