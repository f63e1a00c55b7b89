"""Exact, faster versions of the loops that take most of three library detectors' time.

The detectors stay the libraries' own: wfdb's XQRS and NeuroKit2's Hamilton (2002) and
Elgendi (2010) methods. On a 30-min 360 Hz lead their cost is Python loops over every
sample: wfdb's ``find_local_peaks`` (a ``max`` over a window at each sample; about 90% of
XQRS's 5-9 s), and NeuroKit2's loops over every sample of Hamilton's moving average (1.6-1.9
s) and of Elgendi's block sequence (3.5 s). Each function here returns exactly what the
library's returns, and only the loop changes: it visits the samples where the library's loop
does something (a local maximum, a block edge) instead of every sample.
``tests/test_signals_fastpaths.py`` compares each with the library's on real leads and on
random signals with plateaus. Written against wfdb 4.3 and NeuroKit2 0.3 (``__all__`` names
the library function each one mirrors).
"""

from __future__ import annotations

import contextlib
from bisect import insort
from collections import deque

import numpy as np

__all__ = ["elgendi", "hamilton", "local_peaks", "xqrs_speedup"]


def local_peaks(sig, radius: int) -> np.ndarray:
    """``wfdb.processing.find_local_peaks``: the samples that are the largest of
    ``sig[i - radius : i + radius]``, taken in order at least ``radius`` apart (after a peak
    wfdb's scan skips ``radius`` samples, so its next peak is the first such sample beyond).
    The window maximum is a sliding maximum instead of a ``max`` per sample."""
    from scipy.ndimage import maximum_filter1d

    sig = np.asarray(sig, dtype=np.float64)
    if sig.size == 0 or np.min(sig) == np.max(sig):
        return np.empty(0)
    # size 2 radius, origin 0: the window of sample i is [i - radius, i + radius - 1]
    top = maximum_filter1d(sig, size=2 * radius, mode="constant", cval=-np.inf)
    peaks, after = [], 0
    for c in np.flatnonzero(sig == top).tolist():
        if c >= after:
            peaks.append(c)
            after = c + radius
    return np.array(peaks, dtype=np.int64)


@contextlib.contextmanager
def xqrs_speedup():
    """XQRS with :func:`local_peaks` in place of wfdb's ``find_local_peaks`` (the name its
    ``qrs`` module calls) while the block runs."""
    from wfdb.processing import qrs

    slow = qrs.find_local_peaks
    qrs.find_local_peaks = local_peaks
    try:
        yield
    finally:
        qrs.find_local_peaks = slow


def elgendi(signal, sampling_rate: float) -> np.ndarray:
    """NeuroKit2's ``_ecg_findpeaks_elgendi``: QRS blocks where the 120 ms moving average of
    |signal| exceeds the 600 ms one, each block over 80 ms giving its largest sample, at least
    300 ms after the last; the loop visits the block edges only."""
    from neurokit2.ecg.ecg_findpeaks import _ecg_findpeaks_MWA

    signal = np.asarray(signal)
    mwa_qrs = _ecg_findpeaks_MWA(abs(signal), int(0.12 * sampling_rate))
    mwa_beat = _ecg_findpeaks_MWA(abs(signal), int(0.6 * sampling_rate))
    blocks = (mwa_qrs > mwa_beat).astype(np.int8)
    duration = int(0.08 * sampling_rate)
    distance = int(0.3 * sampling_rate)
    step = np.diff(blocks)  # step[i]: blocks[i + 1] - blocks[i], NeuroKit2's pair i
    qrs: list[int] = []
    start = None
    for i in np.flatnonzero(step).tolist():
        if step[i] > 0:
            start = i
        elif start is not None and (i - 1) - start > duration:
            detection = int(np.argmax(signal[start:i])) + start
            if not qrs or detection - qrs[-1] > distance:
                qrs.append(detection)
    return np.array(qrs, dtype="int")


def _mean8(d) -> float:
    """``np.mean`` of up to 8 floats, rounded as numpy rounds it: its pairwise sum adds
    fewer than 8 values in order and 8 as ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))."""
    if len(d) == 8:
        a = d
        return (((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))) / 8
    total = 0.0
    for v in d:
        total += v
    return total / len(d)


def hamilton(signal, sampling_rate: float) -> np.ndarray:
    """NeuroKit2's ``_ecg_findpeaks_hamilton`` (Hamilton 2002, from py-ecg-detectors): its
    adaptive-threshold loop, run over the local maxima of the 80 ms moving average of |dx|
    (the only samples where its loop body runs) instead of over every sample."""
    import scipy.signal

    diff = np.abs(np.diff(np.asarray(signal)))
    b = np.ones(int(0.08 * sampling_rate))
    b = b / int(0.08 * sampling_rate)
    ma = scipy.signal.lfilter(b, [1], diff)
    ma[0 : len(b) * 2] = 0
    n_pks = deque([], maxlen=8)
    n_pks_ave = 0.0
    s_pks = deque([], maxlen=8)
    s_pks_ave = 0.0
    qrs = [0]
    rr = deque([], maxlen=8)
    rr_ave = 0.0
    th = 0.0
    idx: list[int] = []
    peaks: list[int] = []
    values = ma.tolist()
    inner = ma[1:-1]
    maxima = np.flatnonzero((ma[:-2] < inner) & (ma[2:] < inner)) + 1
    for peak in maxima.tolist():
        peaks.append(peak)
        if values[peak] > th and (peak - qrs[-1]) > 0.3 * sampling_rate:
            qrs.append(peak)
            idx.append(peak)
            s_pks.append(float(ma[peak]))
            s_pks_ave = _mean8(s_pks)
            if rr_ave != 0.0 and qrs[-1] - qrs[-2] > 1.5 * rr_ave:
                # as NeuroKit2 0.3 has it: the slice indexes the list of peaks by samples
                added = False
                for missed in peaks[idx[-2] + 1 : idx[-1]]:
                    if missed - peaks[idx[-2]] > int(0.36 * sampling_rate) and (
                        values[missed] > 0.5 * th
                    ):
                        insort(qrs, missed)
                        added = True
                        break
                if added:
                    continue
            if len(qrs) > 2:
                rr.append(qrs[-1] - qrs[-2])
                rr_ave = int(np.mean(rr))
        else:
            n_pks.append(float(ma[peak]))
            n_pks_ave = _mean8(n_pks)
        th = n_pks_ave + 0.45 * (s_pks_ave - n_pks_ave)
    qrs.pop(0)
    return np.array(qrs, dtype="int")
