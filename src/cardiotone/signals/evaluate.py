"""Scoring detected beats against reference annotations (AAMI EC57 conventions).

Beats only (the symbols of :data:`cardiotone.cleaning.BEAT_SYMBOLS`), matched by
``wfdb.processing.compare_annotations`` within a 150 ms window, with 10 s margins at both ends
of the record left out, as the issue's anchors were measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cleaning import BEAT_SYMBOLS

__all__ = ["Score", "interval_labels", "reference_beats", "score_beats"]


@dataclass(frozen=True)
class Score:
    """Sensitivity and positive predictivity (fractions) with their counts."""

    se: float
    ppv: float
    tp: int
    fn: int
    fp: int


def reference_beats(samples, symbols):
    """The beat annotations (samples, symbols) of an annotation sequence."""
    samples = np.asarray(samples)
    symbols = np.asarray(symbols)
    beat = np.isin(symbols, sorted(BEAT_SYMBOLS))
    return samples[beat], symbols[beat]


def score_beats(ref, test, fs: float, n_samples: int, *, margin_s=10.0, window_s=0.15) -> Score:
    """Se and +P of ``test`` beat samples against ``ref`` beat samples."""
    from wfdb import processing

    m = int(margin_s * fs)
    ref = np.asarray(ref)
    test = np.asarray(test)
    ref = ref[(ref >= m) & (ref < n_samples - m)]
    test = test[(test >= m) & (test < n_samples - m)]
    c = processing.compare_annotations(ref, test, int(window_s * fs))
    return Score(
        float(c.sensitivity), float(c.positive_predictivity), int(c.tp), int(c.fn), int(c.fp)
    )


def interval_labels(samples, ref, ref_symbols, fs: float, *, window_s=0.15):
    """Reference view of the detected intervals: ``nn`` (both ends matched to consecutive
    ``N`` beats) and ``touches_v`` (either end matched to a ``V`` beat), boolean per interval."""
    samples = np.asarray(samples)
    ref = np.asarray(ref)
    j = np.searchsorted(ref, samples)
    j0 = np.clip(j - 1, 0, ref.size - 1)
    j1 = np.clip(j, 0, ref.size - 1)
    jj = np.where(np.abs(ref[j0] - samples) <= np.abs(ref[j1] - samples), j0, j1)
    ok = np.abs(ref[jj] - samples) <= window_s * fs
    sym = np.where(ok, np.asarray(ref_symbols)[jj], "?")
    consecutive = ok[:-1] & ok[1:] & (np.diff(jj) == 1)
    nn = consecutive & (sym[:-1] == "N") & (sym[1:] == "N")
    touches_v = (sym[:-1] == "V") | (sym[1:] == "V")
    return nn, touches_v
