"""Generators of RR intervals for Case I (constant rates), vectorised over parameter rows.

Two generators with the same law [16] (MODELS.md, "Pooled and de-pooled generators"):

- ``depooled`` (Appendix I): after each beat draw three exponential waiting times
  w_i ~ Exp(lambda_i); the least wins and RR = w_{i*} + T_{i*}.
- ``pooled``: the three spike trains merged into one Poisson train of rate Lam; the first spike
  after the beat triggers it and its origin is i with probability lambda_i / Lam [21].

Threshold times T_i are fixed, or drawn afresh for every beat from the winning channel's
inverse-Gaussian (mean T_i, shape kappa_i) or Pareto (scale T_i, shape alpha_i) law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import as_rng
from .errors import BadInput

__all__ = [
    "GENERATORS",
    "SimulatedBeats",
    "round_to_samples",
    "simulate_beats",
    "simulate_constant",
]

GENERATORS = ("depooled", "pooled")


def _draw_origin_and_wait(lam, n, generator, rng):
    """Winning channel index and waiting time, each of shape lam.shape[:-1] + (n,)."""
    batch = lam.shape[:-1]
    if generator == "depooled":
        with np.errstate(divide="ignore"):
            waits = rng.standard_exponential(size=(*batch, n, 3)) / lam[..., None, :]
        idx = np.argmin(waits, axis=-1)
        return idx, np.take_along_axis(waits, idx[..., None], axis=-1)[..., 0]
    Lam = lam.sum(axis=-1)
    wait = rng.standard_exponential(size=(*batch, n)) / Lam[..., None]
    cum = np.cumsum(lam, axis=-1) / Lam[..., None]
    u = rng.uniform(size=(*batch, n))
    idx = np.sum(u[..., None] >= cum[..., None, :2], axis=-1)
    return idx, wait


def _pick(x, idx):
    """x (..., 3) gathered at channel idx (..., n)."""
    return np.take_along_axis(
        np.broadcast_to(x[..., None, :], (*idx.shape, 3)), idx[..., None], -1
    )[..., 0]


@dataclass(frozen=True)
class SimulatedBeats:
    """RR intervals with the origin of each beat (0 sym, 1 int, 2 vag), both (..., n)."""

    rr: np.ndarray
    origin: np.ndarray


def round_to_samples(rr: np.ndarray, resolution: float) -> np.ndarray:
    """Intervals between beat times rounded to multiples of ``resolution`` (as sample-index
    annotations are), the times being the cumulative sums of ``rr`` along its last axis.

    Raises
    ------
    BadInput
        ``resolution`` not > 0, or so coarse that two beats fall in one sample.
    """
    if not resolution > 0:
        raise BadInput(f"resolution={resolution!r} must be > 0 seconds")
    ticks = np.rint(np.cumsum(rr, axis=-1) / resolution)
    out = np.diff(ticks, axis=-1, prepend=0.0) * resolution
    if np.any(out <= 0):
        raise BadInput(f"resolution={resolution} s merges beats; use a finer one")
    return out


def simulate_beats(
    lam,
    T,
    n: int,
    *,
    thresholds: str = "fixed",
    shape=None,
    generator: str = "depooled",
    resolution: float | None = None,
    rng=None,
) -> SimulatedBeats:
    """Simulate ``n`` iid RR intervals of Case I for every parameter row, with the origin of
    each beat (the labelled beats of [17-20]).

    Parameters
    ----------
    lam : array_like (..., 3)
        Rates lambda_sym, lambda_int, lambda_vag (1/s), >= 0 with a positive sum.
    T : array_like (..., 3)
        Threshold times (fixed), inverse-Gaussian means, or Pareto scales (s).
    n : int
        Number of intervals per row.
    thresholds : {"fixed", "inverse_gaussian", "pareto", "gaussian"}
    shape : array_like (..., 3), optional
        kappa_i (inverse Gaussian), alpha_i (Pareto) or sigma_i (Gaussian sd); required for
        random thresholds.
    generator : {"depooled", "pooled"}
    resolution : float, optional
        Round the beat times (cumulative sums) to multiples of ``resolution``, as annotations at
        sample indices are; every RR is then a multiple of it.
    rng : None, int or Generator

    Returns
    -------
    SimulatedBeats
        ``rr`` and ``origin``, each of shape lam.shape[:-1] + (n,).
    """
    if generator not in GENERATORS:
        raise BadInput(f"generator={generator!r}; choose one of {GENERATORS}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise BadInput(f"n={n!r} must be a positive integer")
    lam = np.asarray(lam, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    if lam.shape[-1:] != (3,) or T.shape[-1:] != (3,):
        raise BadInput(f"lam and T need a last axis of 3, got {lam.shape} and {T.shape}")
    if np.any(lam < 0) or np.any(lam.sum(axis=-1) <= 0):
        raise BadInput("rates lam must be >= 0 with a positive sum")
    lam, T = np.broadcast_arrays(lam, T)
    rng = as_rng(rng)
    idx, wait = _draw_origin_and_wait(lam, int(n), generator, rng)
    if thresholds == "fixed":
        thr = _pick(T, idx)
    elif thresholds in ("inverse_gaussian", "pareto", "gaussian"):
        if shape is None:
            raise BadInput(f"thresholds={thresholds!r} needs the shape parameters")
        shp = _pick(np.broadcast_to(np.asarray(shape, dtype=np.float64), T.shape), idx)
        if thresholds == "inverse_gaussian":
            thr = rng.wald(_pick(T, idx), shp)
        elif thresholds == "gaussian":
            thr = rng.normal(_pick(T, idx), shp)
        else:
            thr = _pick(T, idx) * (1.0 + rng.pareto(shp))
    else:
        raise BadInput(
            f"thresholds={thresholds!r}; choose fixed, inverse_gaussian, pareto or gaussian"
        )
    rr = wait + thr
    if resolution is not None:
        if not resolution > 0:
            raise BadInput(f"resolution={resolution!r} must be > 0")
        ticks = np.rint(np.cumsum(rr, axis=-1) / resolution)
        rr = np.diff(ticks, axis=-1, prepend=0.0) * resolution
    return SimulatedBeats(rr=rr, origin=idx)


def simulate_constant(
    lam,
    T,
    n: int,
    *,
    thresholds: str = "fixed",
    shape=None,
    generator: str = "depooled",
    resolution: float | None = None,
    rng=None,
) -> np.ndarray:
    """The RR intervals of :func:`simulate_beats` alone: an array lam.shape[:-1] + (n,), e.g.
    (m, n) for m parameter rows (posterior-predictive runs)."""
    return simulate_beats(
        lam,
        T,
        n,
        thresholds=thresholds,
        shape=shape,
        generator=generator,
        resolution=resolution,
        rng=rng,
    ).rr
