"""Beat annotations to RR intervals: which intervals are kept, as PhysioNet's HRV tools do.

Pure numpy (no wfdb): it works on any sequence of annotation samples and symbols, whether read
from a PhysioNet annotation file or made by a beat detector.
"""

from __future__ import annotations

import numpy as np

from .errors import BadInput
from .records import CleaningReport

__all__ = ["BEAT_SYMBOLS", "clean_intervals"]

#: Annotation symbols that mark a beat: WFDB's ``isqrs`` set as tabulated by wfdb-python
#: (``wfdb.io.annotation.is_qrs``), fixed here so that importing cardiotone needs no wfdb.
BEAT_SYMBOLS = frozenset("NLRaVFJASEj/Q?B!enfr")


def _check_range(rr_range) -> tuple[float, float] | None:
    if rr_range is None:
        return None
    try:
        lo, hi = (float(v) for v in rr_range)
    except (TypeError, ValueError):
        raise BadInput(
            f"rr_range must be two numbers (lo, hi) in seconds, got {rr_range!r}"
        ) from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise BadInput(f"rr_range must satisfy 0 <= lo < hi (seconds), got {rr_range!r}")
    return lo, hi


def clean_intervals(samples, symbols, fs: float, *, clean: str | None = "nn", rr_range=None):
    """Beat-to-beat intervals of an annotation sequence, cleaned.

    An interval joins two consecutive *beat* annotations (symbols in :data:`BEAT_SYMBOLS`).
    Its length is the integer sample difference divided by ``fs``, so it is an exact multiple
    of ``1/fs``.

    Rule ``"nn"`` drops, in this order (each interval counted under the first reason only):

    1. intervals with a non-beat annotation between their two beats (``~`` signal-quality
       change/noise, ``|`` isolated artefact, ``+`` rhythm change, ...: any non-beat symbol);
       the reason names the symbols spanned,
    2. intervals whose starting or ending beat is not ``N``,
    3. intervals of zero samples (two beats at one sample),
    4. with ``rr_range=(lo, hi)``, intervals outside ``lo <= rr <= hi`` seconds.

    Rule ``None`` / ``"none"`` keeps every beat-to-beat interval (non-beat annotations are
    ignored, any beat type kept) except zero-sample ones, then applies ``rr_range`` if given.

    Parameters
    ----------
    samples : array of int
        Annotation sample numbers, non-decreasing.
    symbols : array of str
        Annotation symbols.
    fs : float
        Sampling frequency (Hz).

    Returns
    -------
    end : ndarray of int
        Annotation index of the beat ending each kept interval.
    length : ndarray of int64
        Kept interval lengths in samples.
    report : CleaningReport
    """
    if clean is None:
        clean = "none"
    if clean not in ("nn", "none"):
        raise BadInput(f"clean must be 'nn' or None, got {clean!r}")
    lim = _check_range(rr_range)
    samples = np.asarray(samples, dtype=np.int64)
    symbols = np.asarray(symbols)
    beat_idx = np.flatnonzero(np.isin(symbols, sorted(BEAT_SYMBOLS)))
    start, end = beat_idx[:-1], beat_idx[1:]
    length = samples[end] - samples[start]
    keep = np.ones(length.shape, dtype=bool)
    removed: dict[str, int] = {}

    def drop(mask, reason):
        mask = mask & keep
        if mask.any():
            removed[reason] = removed.get(reason, 0) + int(mask.sum())
            keep[mask] = False

    if clean == "nn":
        spanning = np.flatnonzero(end - start > 1)
        spanned = ["".join(sorted(set(symbols[start[k] + 1 : end[k]]))) for k in spanning]
        for between in sorted(set(spanned)):
            mask = np.zeros(keep.shape, dtype=bool)
            mask[spanning[[s == between for s in spanned]]] = True
            drop(mask, f"spans non-beat annotation {between!r}")
        drop((symbols[start] != "N") | (symbols[end] != "N"), "non-N beat at either end")
    drop(length <= 0, "zero length (two beats at one sample)")
    rule = clean
    if lim is not None:
        lo, hi = lim
        rule += f", rr_range [{lo:g}, {hi:g}] s"
        rr = length / fs
        drop((rr < lo) | (rr > hi), f"outside rr_range [{lo:g}, {hi:g}] s")
    report = CleaningReport(
        rule=rule,
        n_annotations=int(samples.size),
        n_beats=int(beat_idx.size),
        n_raw=int(length.size),
        n_kept=int(keep.sum()),
        removed=removed,
    )
    return end[keep], length[keep], report
