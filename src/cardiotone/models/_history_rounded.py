"""The ``rounded`` likelihood of the race with history (``HistoryRates(likelihood="rounded")``):
the forward recursion of :mod:`._rounded` over each beat's offset inside its sample, with the
law of every exact interval given its recorded past.

Each modelled interval k has a law of its own, so its transition is built from its own 2 M - 1
fine bins R_k + (m +- 1/2) h d (m = -(M - 1)..M - 1, h = 1/M, M = ``cells``), evaluated by the
model's censored kernels as a censored problem whose "intervals" are the bin centres, each with
interval k's history. The recursion restarts, with a uniform offset, at the first modelled
interval of every run of consecutive ones (after the conditioning intervals and each cleaning
gap: the offset of the beat it starts at is not tracked).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import _rounded
from .conditioning import _Prepared

__all__ = ["pit_parts", "terms"]

_CHUNK = 1 << 22  # elements of the largest fine-bin array (rows x intervals x bins)


def fine_bins(model, prep: _Prepared) -> tuple[_Prepared, np.ndarray]:
    """Every modelled interval's fine bins as a censored problem (bin centres R + m h d, each
    with its interval's history, half-width h d / 2), and where the recursion restarts;
    cached on the model for its prepared data."""
    cache = model._fine_cache
    if cache is not None and cache[0] is prep:
        return cache[1]
    M = model.cells
    S, H = 2 * M - 1, 2.0 * prep.half / M
    m = np.arange(-(M - 1), M)
    fine = replace(
        prep,
        kind="censored",
        r=(prep.r[:, None] + m * H).ravel(),
        X=np.ascontiguousarray(np.repeat(prep.X, S, axis=0)),
        half=0.5 * H,
    )
    restart = np.concatenate([[True], np.diff(prep.cols) != 1])
    model._fine_cache = (prep, (fine, restart))
    return fine, restart


def _chunks(model, n_rows: int, prep: _Prepared) -> list[slice]:
    """Row slices whose fine-bin arrays stay within _CHUNK elements."""
    per_row = prep.r.size * (2 * model.cells - 1)
    step = max(1, _CHUNK // max(per_row, 1))
    return [slice(i, i + step) for i in range(0, n_rows, step)]


def _transitions(model, n_rows: int, prep: _Prepared, log_fine: np.ndarray):
    """:func:`._rounded.transitions` from the fine bins' log probabilities (B, K S): the bins
    of :func:`fine_bins` are those ``transitions`` asks for."""
    K, S = prep.r.size, 2 * model.cells - 1
    return _rounded.transitions(
        lambda lo, hi: log_fine.reshape(n_rows, K, S), prep.r, 2.0 * prep.half, cells=model.cells
    )


def terms(model, rows, prep: _Prepared, method: str) -> np.ndarray:
    """Pointwise ``rounded`` log-likelihood (B, K) of the modelled intervals for admissible
    rows: the fine bins, then the forward recursion, in row chunks."""
    fine, restart = fine_bins(model, prep)
    out = np.empty((rows.shape[0], prep.r.size))
    index = np.arange(prep.r.size)
    for sl in _chunks(model, rows.shape[0], prep):
        sub = rows[sl]
        T, scale = _transitions(model, sub.shape[0], prep, model._terms(sub, fine, method))
        out[sl] = _rounded.forward(T, scale, index, restart)
    return out


def pit_parts(model, flat, prep: _Prepared) -> tuple[np.ndarray, np.ndarray]:
    """PIT parts (B, K) under ``rounded``: the one-step predictive law of each recorded
    interval given the recorded beats before it (:func:`._rounded.predictive_parts`)."""
    fine, restart = fine_bins(model, prep)
    K, S = prep.r.size, 2 * model.cells - 1
    lower, mass = np.empty((flat.shape[0], K)), np.empty((flat.shape[0], K))
    for sl in _chunks(model, flat.shape[0], prep):
        f_lo, f_mass = model._parts(flat[sl], fine)
        with np.errstate(divide="ignore"):
            T, scale = _transitions(model, f_lo.shape[0], prep, np.log(f_mass))
        F0 = f_lo.reshape(-1, K, S)[:, :, 0]
        lower[sl], mass[sl] = _rounded.predictive_parts(T, scale, F0, np.arange(K), restart)
    return lower, mass
