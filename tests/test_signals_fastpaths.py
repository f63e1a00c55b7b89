"""The faster loops of cardiotone.signals._fastpaths return exactly what the libraries' own
functions return: wfdb's find_local_peaks (and so XQRS's beats), NeuroKit2's Hamilton and
Elgendi detectors; on real leads (slices of mitdb 105, 208 and challenge2014/1003, both
leads) and on random signals with plateaus and noise."""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from cardiotone.signals import _fastpaths, detect, formats
from cardiotone.signals.formats import read_signal

SLICE_S = 120

with formats._quiet_wfdb():  # wfdb 4.3's import warns under pandas 3.1: import it quietly
    pass


@pytest.fixture(scope="module", params=["mitdb/105", "mitdb/208", "challenge2014/1003"])
def lead_slices(request):
    """Two minutes of each lead of a real record (from 60 s on), with its fs."""
    path = Path(os.environ["CARDIOTONE_DATA"]) / request.param
    if not path.with_suffix(".hea").is_file():
        pytest.fail(f"{path} is missing from CARDIOTONE_DATA")
    sig = read_signal(path)
    a, b = int(60 * sig.fs), int((60 + SLICE_S) * sig.fs)
    ecg = [i for i, n in enumerate(sig.names) if n.upper() not in ("ART", "ABP", "PAP", "CVP")]
    return [sig.data[a:b, i] for i in ecg[:2]], sig.fs


def test_local_peaks_equal_wfdbs_on_random_signals():
    from wfdb.processing.peaks import find_local_peaks

    rng = np.random.default_rng(7)
    for _ in range(1500):
        radius = int(rng.integers(1, 40))
        n = int(rng.integers(radius + 2, 600))
        # rounding makes plateaus: the equal-maximum cases
        sig = np.round(rng.normal(size=n) * rng.choice([0.5, 2.0, 20.0]))
        assert np.array_equal(_fastpaths.local_peaks(sig, radius), find_local_peaks(sig, radius))
    assert _fastpaths.local_peaks(np.ones(50), 5).size == 0  # flat: none, as wfdb


def test_xqrs_beats_are_unchanged(lead_slices):
    from wfdb import processing

    leads, fs = lead_slices
    for x in leads:
        xq = processing.XQRS(sig=x, fs=fs)
        xq.detect(verbose=False)
        assert np.array_equal(detect._xqrs(x, fs), np.asarray(xq.qrs_inds))
    # the speed-up is undone after the call
    from wfdb.processing import peaks, qrs

    assert qrs.find_local_peaks is peaks.find_local_peaks


@pytest.mark.parametrize("method", ["hamilton2002", "elgendi2010"])
def test_neurokit_detectors_are_unchanged(lead_slices, method):
    import neurokit2 as nk

    leads, fs = lead_slices
    ours = {"hamilton2002": _fastpaths.hamilton, "elgendi2010": _fastpaths.elgendi}[method]
    for x in leads:
        clean = nk.signal_sanitize(nk.ecg_clean(x, sampling_rate=fs, method=method))
        theirs = nk.ecg_findpeaks(clean, sampling_rate=fs, method=method)["ECG_R_Peaks"]
        assert np.array_equal(ours(clean, fs), theirs)


@pytest.mark.parametrize("method", ["hamilton2002", "elgendi2010"])
def test_neurokit_detectors_are_unchanged_on_noise(method):
    import neurokit2 as nk

    rng = np.random.default_rng(3)
    ours = {"hamilton2002": _fastpaths.hamilton, "elgendi2010": _fastpaths.elgendi}[method]
    for fs in (128.0, 250.0, 360.0):
        x = np.cumsum(rng.normal(size=int(60 * fs))) * 0.01 + rng.normal(size=int(60 * fs))
        theirs = nk.ecg_findpeaks(x, sampling_rate=fs, method=method)["ECG_R_Peaks"]
        assert np.array_equal(ours(x, fs), theirs)


def test_mean8_rounds_as_numpy():
    rng = np.random.default_rng(11)
    for n in range(1, 9):
        for _ in range(3000):
            d = deque((rng.normal(size=n) * 10.0 ** rng.integers(-4, 4)).tolist(), maxlen=8)
            assert _fastpaths._mean8(d) == np.mean(d)
