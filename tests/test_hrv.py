"""HRV indices: nsr001 against direct computations, known spectra, vectorisation, errors."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
import scipy.signal

from cardiotone.checks.hrv import (
    HF_BAND,
    LF_BAND,
    lf_hf,
    lomb_scargle,
    pnn50,
    rmssd,
    sd1_sd2,
    sdnn,
)
from cardiotone.errors import BadInput


# ----------------------------------------------------------------------------- time domain
def test_time_domain_indices_on_nsr001_against_loops(nsr001):
    rr = [float(v) for v in nsr001.rr[:5000]]
    diffs = [b - a for a, b in zip(rr[:-1], rr[1:], strict=True)]
    assert sdnn(nsr001.rr[:5000]) == pytest.approx(statistics.stdev(rr), rel=1e-12)
    rms = math.sqrt(sum(d * d for d in diffs) / len(diffs))
    assert rmssd(nsr001.rr[:5000]) == pytest.approx(rms, rel=1e-12)
    nn50 = sum(1 for d in diffs if abs(d) > 0.05)
    assert pnn50(nsr001.rr[:5000]) == pytest.approx(100.0 * nn50 / len(diffs), rel=1e-12)
    p = sd1_sd2(nsr001.rr[:5000])
    across = [(b - a) / math.sqrt(2) for a, b in zip(rr[:-1], rr[1:], strict=True)]
    along = [(b + a) / math.sqrt(2) for a, b in zip(rr[:-1], rr[1:], strict=True)]
    assert p.sd1 == pytest.approx(statistics.stdev(across), rel=1e-10)
    assert p.sd2 == pytest.approx(statistics.stdev(along), rel=1e-10)
    assert p.ratio == pytest.approx(p.sd1 / p.sd2)
    # the whole record: plausible healthy-adult values
    assert 0.05 < sdnn(nsr001.rr) < 0.25 and 0.0 < pnn50(nsr001.rr) < 60.0


def test_summary_uses_the_same_indices(nsr001):
    s = nsr001.summary()
    assert s.sdnn == pytest.approx(float(sdnn(nsr001.rr)))


def _lomb_scargle_direct(t, y, f):
    """Textbook Lomb-Scargle with an explicit tau, one frequency at a time."""
    out = []
    for fk in f:
        w = 2 * math.pi * fk
        tau = math.atan2(np.sum(np.sin(2 * w * t)), np.sum(np.cos(2 * w * t))) / (2 * w)
        c, s = np.cos(w * (t - tau)), np.sin(w * (t - tau))
        out.append(0.5 * (np.dot(y, c) ** 2 / np.dot(c, c) + np.dot(y, s) ** 2 / np.dot(s, s)))
    return np.array(out)


def test_lf_hf_on_nsr001_against_direct_lomb_scargle(nsr001):
    rec = nsr001.window(0, 1000)  # the paper's worked example: the first 1000 intervals
    rr, t = rec.rr, rec.times
    bands = lf_hf(rr, times=t)
    # independent route: linear detrend by polyfit, direct periodogram, scipy, band sums
    y = rr - np.polyval(np.polyfit(t, rr, 1), t)
    df = 0.001
    f = np.arange(0.04 + df / 2, 0.40, df)
    p_direct = _lomb_scargle_direct(t, y, f)
    p_scipy = scipy.signal.lombscargle(t, y, 2 * np.pi * f)
    assert np.allclose(p_direct, p_scipy, rtol=1e-8)
    psd = 2 * p_direct * rr.mean()
    lf = psd[f < 0.15].sum() * df
    hf = psd[f > 0.15].sum() * df
    assert bands.lf == pytest.approx(lf, rel=1e-8)
    assert bands.hf == pytest.approx(hf, rel=1e-8)
    assert bands.ratio == pytest.approx(lf / hf, rel=1e-8)
    assert np.allclose(bands.freqs, f)
    assert lf_hf(rec).lf == pytest.approx(bands.lf, rel=1e-12)  # an RRSeries gives its times


@pytest.mark.parametrize(("f0", "band"), [(0.1, "lf"), (0.25, "hf")])
def test_sinusoid_power_lands_in_its_band(f0, band):
    t = 0.8 * np.arange(1, 1001)
    amp = 0.03
    rr = 0.8 + amp * np.sin(2 * np.pi * f0 * t + 0.3)
    b = lf_hf(rr, times=t)
    inside, outside = (b.lf, b.hf) if band == "lf" else (b.hf, b.lf)
    assert inside == pytest.approx(amp**2 / 2, rel=0.02)  # power of a sinusoid
    assert outside < 0.01 * inside


def test_white_noise_psd_level_is_parseval(rng):
    """Evenly sampled white noise of variance s^2 at spacing d: flat one-sided PSD 2 d s^2."""
    d, s = 0.8, 0.04
    rr = d + s * rng.standard_normal((40, 1000))
    t = np.broadcast_to(d * np.arange(1, 1001), rr.shape)
    b = lf_hf(rr, times=t, detrend="mean")
    level = 2 * d * s**2
    width_lf, width_hf = LF_BAND[1] - LF_BAND[0], HF_BAND[1] - HF_BAND[0]
    assert b.lf.mean() == pytest.approx(level * width_lf, rel=0.05)
    assert b.hf.mean() == pytest.approx(level * width_hf, rel=0.05)


def test_lomb_scargle_matches_scipy_rowwise(rng):
    rr = 0.8 + 0.05 * rng.standard_normal((3, 400))
    t = np.cumsum(rr, axis=1)
    y = rr - rr.mean(axis=1, keepdims=True)
    f = np.linspace(0.01, 0.6, 37)
    p = lomb_scargle(t, y, f)
    for k in range(3):
        assert np.allclose(p[k], scipy.signal.lombscargle(t[k], y[k], 2 * np.pi * f), rtol=1e-9)


# ----------------------------------------------------------------------------- vectorisation
def test_rows_match_single_series(rng):
    rr = 0.8 + 0.05 * rng.standard_normal((4, 300))
    b = lf_hf(rr)
    p = sd1_sd2(rr)
    for k in range(4):
        assert sdnn(rr)[k] == pytest.approx(sdnn(rr[k]))
        assert rmssd(rr)[k] == pytest.approx(rmssd(rr[k]))
        assert pnn50(rr)[k] == pytest.approx(pnn50(rr[k]))
        assert p.sd1[k] == pytest.approx(sd1_sd2(rr[k]).sd1)
        assert b.lf[k] == pytest.approx(lf_hf(rr[k]).lf, rel=1e-12)
        assert b.hf[k] == pytest.approx(lf_hf(rr[k]).hf, rel=1e-12)
    assert b.psd.shape == (4, b.freqs.size)


def test_differences_option():
    rr = np.array([0.8, 0.9, 0.82, 0.83])
    d = np.diff(rr)
    assert rmssd(d, differences=True) == pytest.approx(rmssd(rr))
    assert pnn50(d, differences=True) == pytest.approx(200 / 3)
    assert pnn50(rr, threshold=0.02) == pytest.approx(200 / 3)


# ----------------------------------------------------------------------------- errors
def test_errors():
    rr = np.full(100, 0.8)
    rr[3] = np.nan
    for func in (sdnn, rmssd, pnn50, sd1_sd2, lf_hf):
        with pytest.raises(BadInput, match="non-finite"):
            func(rr)
    with pytest.raises(BadInput, match="at least 2 intervals"):
        sdnn([0.8])
    with pytest.raises(BadInput, match="at least 3 intervals"):
        sd1_sd2([0.8, 0.9])
    with pytest.raises(BadInput, match="at least 25 s"):
        lf_hf(np.full(20, 0.8))
    good = 0.8 + 0.01 * np.sin(np.arange(100.0))
    with pytest.raises(BadInput, match="detrend"):
        lf_hf(good, detrend="cubic")
    with pytest.raises(BadInput, match="df"):
        lf_hf(good, df=0.007)
    with pytest.raises(BadInput, match="strictly increasing"):
        lf_hf(good, times=np.ones(100))
    with pytest.raises(BadInput, match="threshold"):
        pnn50(good, threshold=-1)
