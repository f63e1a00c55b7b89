"""The modelled intervals of the models with history and their p predecessors, shared by
:class:`~cardiotone.models.history.HistoryRates` and
:class:`~cardiotone.models.igar.InverseGaussianAR`: which intervals are modelled (not cut by
a cleaning gap), their centred histories, the assembly of per-interval terms into the
log-likelihood, and the stationarity rule of an AR filter."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import BadInput
from .base import Model

__all__ = ["assemble", "check_history_data", "prepare_history", "stationary"]


def stationary(a: np.ndarray) -> np.ndarray:
    """True where the AR filter a (..., p) is stable: every root of z^p - sum_j a_j z^(p-j)
    strictly inside the unit circle (spectral radius of the companion matrix < 1)."""
    a = np.asarray(a, dtype=np.float64)
    p = a.shape[-1]
    flat = a.reshape(-1, p)
    ok = np.all(np.isfinite(flat), axis=1)
    if p == 1:
        ok &= np.abs(flat[:, 0]) < 1.0
        return ok.reshape(a.shape[:-1])
    comp = np.zeros((flat.shape[0], p, p))
    comp[:, 0, :] = np.where(ok[:, None], flat, 0.0)
    comp[:, np.arange(1, p), np.arange(p - 1)] = 1.0
    ok &= np.max(np.abs(np.linalg.eigvals(comp)), axis=1) < 1.0
    return ok.reshape(a.shape[:-1])


@dataclass(frozen=True)
class _Prepared:
    kind: str  # "censored" | "density"
    n_out: int  # len(data) - order
    cols: np.ndarray  # positions of the modelled intervals in the pointwise output
    r: np.ndarray  # (M,) RR of the modelled intervals
    X: np.ndarray  # (M, p) RR_{k-j} (minus the center, in HistoryRates)
    half: float  # half the resolution (censored), else 0


def prepare_history(data, order: int, likelihood: str, name: str) -> _Prepared:
    """The modelled intervals of ``data`` and their p predecessors RR_{k-j} (j = 1..p).

    Interval k is modelled when k >= p and intervals k-p+1..k are each adjacent to the one
    before (no cleaning gap inside its history). ``censored`` falls back to ``density`` with a
    warning when the resolution is unknown.
    """
    kind = likelihood
    if kind == "censored" and data.resolution is None:
        kind = "density"
        warnings.warn(
            f"{data!r} has no known resolution: {name} uses the density likelihood "
            "(set the resolution, e.g. RRSeries.from_rr(rr, fs=128), for 'censored')",
            UserWarning,
            stacklevel=4,
        )
    rr = data.rr
    gaps = np.cumsum(~data.contiguous)
    k = np.arange(order, len(data))
    km = k[gaps[k] - gaps[k - order] == 0]
    if km.size < 10:
        raise BadInput(
            f"{name}: only {km.size} intervals of {data!r} have {order} contiguous "
            "predecessors (cleaning gaps); at least 10 are needed"
        )
    X = rr[km[:, None] - np.arange(1, order + 1)]
    half = 0.5 * data.resolution if kind == "censored" else 0.0
    return _Prepared(kind, len(data) - order, km - order, rr[km], X, half)


def assemble(terms, ok, prep: _Prepared, batch, pointwise: bool) -> np.ndarray:
    """The log-likelihood of every theta row from the terms (M,) of its admissible rows:
    summed, or pointwise over the ``len(data) - order`` entries (0 where conditioned on);
    -inf for rows off the support."""
    if pointwise:
        out = np.full((ok.size, prep.n_out), -np.inf)
        full = np.zeros((terms.shape[0], prep.n_out))
        full[:, prep.cols] = terms
        out[ok] = full
        return out.reshape(*batch, prep.n_out)
    out = np.full(ok.size, -np.inf)
    out[ok] = terms.sum(axis=1)
    return out.reshape(batch)[()]


def check_history_data(model, data) -> None:
    """BadInput unless ``data`` is an RRSeries with at least ``model.order`` + 10 intervals."""
    Model.check_data(model, data)
    order = model.order
    if len(data) - order < 10:
        raise BadInput(
            f"{model.name} needs at least {order + 10} intervals (order {order} + 10 "
            f"modelled); {data!r} has {len(data)}"
        )
