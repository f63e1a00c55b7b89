"""The observation terms of the tracking grid: for a block of intervals, the model's pointwise
log-likelihood and one-step PIT parts at every grid row (:func:`cardiotone.track`).

The rows are independent, so they are split over threads (:func:`threads`); the compiled
kernels of the models release the GIL. Under the ``censored`` likelihood the log-likelihood
term of an interval is the log of its bin's mass, which the PIT parts already hold, so the
forward pass does not evaluate the likelihood a second time.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from .records import RRSeries

__all__ = ["block_terms", "threads"]

MIN_ROWS_PER_THREAD = 8  # below this a block's rows are not split


def threads() -> int:
    """Threads that the grid rows are split over: ``NUMBA_NUM_THREADS`` when set (the cohort
    executors set it to 1 in their workers), else numba's default (the machine's cores)."""
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    if env:
        return max(1, int(env))
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def _split(fn, rows: np.ndarray):
    """``fn(rows)`` (a tuple of arrays with rows first) evaluated on chunks of rows in
    threads, concatenated back in order."""
    n = min(threads(), rows.shape[0] // MIN_ROWS_PER_THREAD)
    if n <= 1:
        return fn(rows)
    with ThreadPoolExecutor(n) as pool:
        parts = list(pool.map(fn, np.array_split(rows, n)))
    return tuple(np.concatenate(p) for p in zip(*parts, strict=True))


def block_terms(model, rows, data: RRSeries, seg_start: int, a: int, b: int, pit: bool = True):
    """Pointwise log-likelihood terms of intervals a..b-1 at every row, and their PIT parts.

    Parameters
    ----------
    model : Model
        A bound model with ``pit_parts``.
    rows : ndarray (G, ndim)
        Parameter rows (the grid).
    data : RRSeries
    seg_start : int
        First interval of the segment holding the block (its history is not read before it).
    a, b : int
        The block's intervals [a, b).
    pit : bool
        Also compute the PIT parts (the forward pass); False for the smoother and the search.

    Returns
    -------
    L : ndarray (G, b - a)
        Log-likelihood terms, 0 where an interval is conditioned on or impossible.
    lower, mass : ndarray (G, b - a)
        The PIT parts (``model.pit_parts``); ``lower`` is NaN where conditioned on (and
        everywhere when ``pit`` is False).
    impossible : ndarray of bool (b - a,)
        Intervals that no row can produce (probability 0 under the static parameters, e.g.
        below the shifted first threshold): they do not update (terms 0), keep their PIT (0 or
        1, a misfit the KS shows) and are counted in the track's meta.
    """
    c = model.n_conditioning
    lo = max(seg_start, a - c)
    win = replace(data, times=data.times[lo:b], rr=data.rr[lo:b], symbols=data.symbols[lo:b])
    mask = model.modelled(win)  # also prepares the model's per-window cache before threading
    G = rows.shape[0]
    lower = np.full((G, mask.size), np.nan)
    mass = np.zeros((G, mask.size))
    censored = getattr(model, "likelihood", None) == "censored" and win.resolution is not None

    def loglik(chunk):
        return (model.log_likelihood(chunk, win, pointwise=True),)

    if pit:
        lower[:, mask], mass[:, mask] = _split(lambda r: model.pit_parts(r, win), rows)
    if pit and censored and mass[:, mask].max(axis=0).min() > 0:
        L = np.zeros((G, mask.size))
        with np.errstate(divide="ignore"):
            L[:, mask] = np.log(mass[:, mask])  # the bin's mass is the censored term
    else:
        (L,) = _split(loglik, rows)  # (G, len(win) - c)
    L = np.where(mask, L, 0.0)
    impossible = ~np.isfinite(L.max(axis=0))
    L[:, impossible] = 0.0
    skip = (b - a) - mask.size  # entries before the first modelled one at a segment start
    pad = ((0, 0), (skip, 0))
    return (
        np.pad(L, pad)[:, -(b - a) :],
        np.pad(lower, pad, constant_values=np.nan)[:, -(b - a) :],
        np.pad(mass, pad)[:, -(b - a) :],
        np.pad(impossible, (skip, 0))[-(b - a) :],
    )
