"""Closed forms of Case I (constant rates, fixed thresholds; MODELS.md, "Case I").

- :func:`labelled_mle`: rates from beats whose origin is known [17-19], [22].
- :func:`origin_probability`: P_i = lambda_i / Lam [21].
- :func:`counts`: the sufficient statistics n, l, m of [26].
- :func:`mean_rr`, :func:`heart_rate`, :func:`heart_rate_sensitivity`: [30] and the derivatives
  of <HR> after it.
- :func:`histogram_estimate`: Appendix II, thresholds from the histogram maxima and rates from
  three equations in the histogram heights.

Rates are in 1/s, times in s, heart rates in beats/s (multiply by 60 for beats/min).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._validate import finite_array
from .errors import BadInput

__all__ = [
    "Counts",
    "HistogramEstimate",
    "LabelledMLE",
    "counts",
    "heart_rate",
    "heart_rate_sensitivity",
    "histogram_estimate",
    "labelled_mle",
    "mean_rr",
    "origin_probability",
]

CHANNELS = ("sym", "int", "vag")


def _triple(x, name: str) -> np.ndarray:
    a = finite_array(x, name)
    if a.shape[-1:] != (3,):
        raise BadInput(f"{name} needs a last axis of 3 (sym, int, vag), got shape {a.shape}")
    return a


def _thresholds(T) -> np.ndarray:
    T = _triple(T, "T")
    if not np.all((T[..., 0] > 0) & (T[..., 1] > T[..., 0]) & (T[..., 2] > T[..., 1])):
        raise BadInput(f"thresholds T must satisfy 0 < T_sym < T_int < T_vag, got {T.tolist()}")
    return T


def _rates(lam) -> np.ndarray:
    lam = _triple(lam, "lam")
    if np.any(lam < 0) or np.any(lam.sum(axis=-1) <= 0):
        raise BadInput(f"rates lam must be >= 0 with a positive sum, got {lam.tolist()}")
    return lam


# ----------------------------------------------------------------- [17]-[22]
@dataclass(frozen=True)
class LabelledMLE:
    """Maximum-likelihood rates from labelled beats [17-19].

    Attributes
    ----------
    lam : ndarray (3,)
        lambda_i = n_i / E with the exposure E = T - n_1 T_1 - n_2 T_2 - n_3 T_3 (s).
    se : ndarray (3,)
        Standard errors from the observed information of [20]: lambda_i / sqrt(n_i).
    n : ndarray (3,) of int
        Beats of each origin.
    exposure : float
        E, which equals n_i / lambda_i for every i [22].
    """

    lam: np.ndarray
    se: np.ndarray
    n: np.ndarray
    exposure: float


def labelled_mle(rr, labels, T) -> LabelledMLE:
    """MLE of the rates when the origin of every beat is known [17-19].

    Parameters
    ----------
    rr : array_like (N,)
        RR intervals (s); their sum is the record's duration T of [17].
    labels : array_like (N,)
        Origin of the beat ending each interval: 0/1/2 or "sym"/"int"/"vag".
    T : array_like (3,)
        Threshold times T_1 < T_2 < T_3 (s).

    Raises
    ------
    BadInput
        Unknown labels, or an interval shorter than its origin's threshold (the likelihood
        [20] is then 0 for every rate).
    """
    rr = finite_array(rr, "rr", ndim=1, positive=True)
    T = _thresholds(T)
    labels = np.asarray(labels)
    if labels.shape != rr.shape:
        raise BadInput(f"labels has shape {labels.shape} but rr has shape {rr.shape}")
    if labels.dtype.kind in "US":
        lookup = {c: i for i, c in enumerate(CHANNELS)}
        unknown = set(labels.tolist()) - set(lookup)
        if unknown:
            raise BadInput(f"unknown labels {sorted(unknown)}; use {CHANNELS} or 0, 1, 2")
        labels = np.array([lookup[x] for x in labels.tolist()], dtype=int)
    elif not np.all(np.isin(labels, (0, 1, 2))):
        raise BadInput("integer labels must be 0 (sym), 1 (int) or 2 (vag)")
    short = rr < T[labels]
    if short.any():
        raise BadInput(
            f"{short.sum()} interval(s) are shorter than the threshold of their origin "
            f"(first at index {np.flatnonzero(short)[0]}): the likelihood [20] is 0"
        )
    n = np.bincount(labels, minlength=3)
    exposure = float(rr.sum() - n @ T)
    lam = n / exposure
    with np.errstate(divide="ignore", invalid="ignore"):
        se = np.where(n > 0, lam / np.sqrt(n), np.nan)
    return LabelledMLE(lam=lam, se=se, n=n, exposure=exposure)


def origin_probability(lam) -> np.ndarray:
    """P_i = lambda_i / (lambda_1 + lambda_2 + lambda_3), the probability that a beat is of
    origin i [21]; shape lam.shape."""
    lam = _rates(lam)
    return lam / lam.sum(axis=-1, keepdims=True)


# ----------------------------------------------------------------- [26]
class Counts(NamedTuple):
    """Numbers of RR in [T_1, T_2), [T_2, T_3) and [T_3, inf) [26]."""

    n: int
    l: int
    m: int


def counts(rr, T) -> Counts:
    """The counts n, l, m of the sufficient statistics [26] (RR < T_1 fall in none)."""
    rr = np.sort(finite_array(rr, "rr", ndim=1))
    b = np.searchsorted(rr, _thresholds(T), side="left")
    return Counts(int(b[1] - b[0]), int(b[2] - b[1]), int(rr.size - b[2]))


# ----------------------------------------------------------------- [30]
def mean_rr(lam, T) -> np.ndarray:
    """<RR> = (1 + sum_i lambda_i T_i) / sum_i lambda_i [30] (s)."""
    lam, T = _rates(lam), _triple(T, "T")
    return (1.0 + np.sum(lam * T, axis=-1)) / lam.sum(axis=-1)


def heart_rate(lam, T) -> np.ndarray:
    """<HR> = 1 / <RR> (beats/s), as after [30]."""
    return 1.0 / mean_rr(lam, T)


def heart_rate_sensitivity(lam, T) -> np.ndarray:
    """d<HR>/d lambda_i, shape (..., 3) (the formulas after [30]):

    d<HR>/d lambda_i = (1 + sum_{j != i} lambda_j (T_j - T_i)) / D^2,  D = 1 + sum_j lambda_j T_j.

    The sympathetic derivative is always > 0; the vagal one < 0 unless rates are tiny.
    """
    lam, T = _rates(lam), _triple(T, "T")
    D = 1.0 + np.sum(lam * T, axis=-1, keepdims=True)
    num = 1.0 + np.sum(lam[..., None, :] * (T[..., None, :] - T[..., :, None]), axis=-1)
    return num / D**2


# ----------------------------------------------------------------- Appendix II
@dataclass(frozen=True)
class HistogramEstimate:
    """Result of the histogram method (Appendix II).

    Attributes
    ----------
    T : ndarray (3,)
        Thresholds (s): read off the three histogram maxima, or as given. NaN if fewer than
        three maxima were found.
    lam : ndarray (3,)
        Rates (1/s) solving the three equations; NaN if there is no solution.
    heights : ndarray (3,)
        Mean RR density (1/s) over the bins [T_1, T_2), [T_2, T_3), [T_3, 2 T_3 - T_2) from
        which the heights p(T_i+) of the equations are estimated (see Notes).
    positive : bool
        True when three thresholds were available and a solution with every lambda_i >= 0
        exists.
    note : str
        Plain statement of what was found (maxima, number of solutions, why none is positive).
    T_source : str
        ``"peaks"`` or ``"given"``.
    bin_width : float
        Histogram bin width (s).
    solutions : tuple of tuple
        Every real solution (lambda_1, lambda_2, lambda_3) found, positive or not.
    """

    T: np.ndarray
    lam: np.ndarray
    heights: np.ndarray
    positive: bool
    note: str
    T_source: str
    bin_width: float
    solutions: tuple = ()


def _bin_width(rr: np.ndarray, bins, resolution) -> float:
    if bins is not None:
        if not bins > 0:
            raise BadInput(f"bins={bins!r} must be a positive bin width in seconds")
        return float(bins)
    width = np.diff(np.histogram_bin_edges(rr, bins="fd")[:2])[0]
    if resolution:  # a whole number of sampling steps, so every bin holds the same grid count
        width = max(1, round(width / resolution)) * resolution
    return float(width)


def _peaks(rr: np.ndarray, width: float, resolution) -> tuple[np.ndarray, int]:
    """Left edges of the three most prominent histogram maxima, ascending, and how many
    maxima there were. Bins start half a sampling step below a grid value when the data are
    quantised, so each grid value sits inside one bin."""
    from scipy.signal import find_peaks

    start = rr.min() - (0.5 * resolution if resolution else 0.0)
    edges = start + width * np.arange(int(np.ceil((rr.max() - start) / width)) + 2)
    hist, _ = np.histogram(rr, bins=edges)
    padded = np.concatenate([[0], hist, [0]])
    idx, props = find_peaks(padded, prominence=max(3.0, 3.0 * np.sqrt(hist.max())))
    idx = idx - 1
    top = np.sort(idx[np.argsort(props["prominences"])[::-1][:3]])
    lo = edges[top] + (0.5 * resolution if resolution else 0.0)
    return lo, idx.size


def _windows(T: np.ndarray) -> np.ndarray:
    """Widths of the bins [T_1, T_2), [T_2, T_3), [T_3, T_3 + (T_3 - T_2)) the heights use."""
    return np.array([T[1] - T[0], T[2] - T[1], T[2] - T[1]])


def _heights(rr: np.ndarray, T: np.ndarray, resolution) -> np.ndarray:
    """Mean RR density over each bin of :func:`_windows`: count / (N width). Quantised values
    g stand for intervals near g, so a bin [a, b) takes the grid values in [a - d/2, b - d/2)."""
    s = np.sort(rr + (0.5 * resolution if resolution else 0.0))
    w = _windows(T)
    lo = np.searchsorted(s, T, side="left")
    hi = np.searchsorted(s, T + w, side="left")
    return (hi - lo) / (rr.size * w)


def _decay_factor(Lam: float, width: np.ndarray) -> np.ndarray:
    """p(T_i+) / (mean density over [T_i, T_i + width)): between thresholds every term of [16]
    decays as exp(-Lam (r - T_i)), so the bin mean is exactly p(T_i+) (1 - e^{-Lam w}) / (Lam w)."""
    x = Lam * width
    return x / -np.expm1(-x)


def _solve_rates(raw: np.ndarray, T: np.ndarray) -> list[np.ndarray]:
    """Every real solution of Appendix II's equations, as rows (lambda_1, lambda_2, lambda_3):

    lambda_1 = h_1,  lambda_1 e^{-Lam (T_2 - T_1)} + lambda_2 = h_2,
    (f_1 + f_2) e^{-Lam T_3} + lambda_3 = h_3,  f_i = lambda_i e^{Lam T_i}.

    Given Lam the equations are linear, so the system reduces to the scalar equation
    Lam = lambda_1 + lambda_2(Lam) + lambda_3(Lam), whose roots are bracketed on a log grid.
    """
    from scipy.optimize import brentq

    def rates(Lam):
        h = raw * _decay_factor(Lam, _windows(T))
        l1 = h[0]
        l2 = h[1] - l1 * np.exp(-Lam * (T[1] - T[0]))
        l3 = h[2] - l1 * np.exp(-Lam * (T[2] - T[0])) - l2 * np.exp(-Lam * (T[2] - T[1]))
        return np.array([l1, l2, l3])

    def phi(Lam):
        return rates(Lam).sum() - Lam

    hi = 10.0 * (raw.sum() + 1.0 / (T[1] - T[0]))
    grid = np.geomspace(1e-6, hi, 4000)
    vals = np.array([phi(x) for x in grid])
    roots = [
        brentq(phi, a, b, xtol=1e-14)
        for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True)
        if fa == 0 or fa * fb < 0
    ]
    return [rates(x) for x in roots]


def histogram_estimate(rr, *, T=None, bins=None, resolution=None) -> HistogramEstimate:
    """Appendix II: thresholds from the RR histogram's maxima, rates from its heights.

    Parameters
    ----------
    rr : array_like (N,) or RRSeries
        RR intervals (s).
    T : array_like (3,), optional
        Thresholds to use instead of the histogram maxima.
    bins : float, optional
        Bin width (s). Default: the Freedman-Diaconis width, rounded to whole sampling steps
        when the resolution is known.
    resolution : float, optional
        Sampling step of quantised RR (taken from an RRSeries when given one).

    Returns
    -------
    HistogramEstimate
        Says plainly (``positive``, ``note``) when fewer than three maxima exist or when the
        equations have no solution with every lambda_i >= 0; this is a result, not an error.

    Notes
    -----
    Under [16] p jumps up at each T_i and then decays as exp(-Lam (r - T_i)) until the next
    threshold, so the height H_{T_i} the equations need is the right-hand limit p(T_i+). It is
    estimated from the whole bin [T_i, T_{i+1}) (the last one as wide as [T_2, T_3)): the mean
    density there times Lam w / (1 - e^{-Lam w}), exact under [16]; as this depends on Lam,
    the heights and the rates are solved together. (The bare height of one narrow histogram
    bin at T_i, read literally from the paper, is noisier and biased low by the decay.) With T
    from the maxima, T_i is the lower edge of the i-th peak bin (the grid value inside it for
    quantised data). Quantisation at 1/128 s biases the rates by 10-30 % (the rates are small
    differences of heights): the method is a quick look; the likelihood
    (:class:`cardiotone.models.ConstantRates`) is the estimator.

    Raises
    ------
    BadInput
        rr not finite and positive, fewer than 10 intervals, T not increasing, bad bins.
    """
    from .records import RRSeries

    if isinstance(rr, RRSeries):
        resolution = rr.resolution if resolution is None else resolution
        rr = rr.rr
    rr = finite_array(rr, "rr", ndim=1, positive=True)
    if rr.size < 10:
        raise BadInput(f"histogram_estimate needs at least 10 intervals, got {rr.size}")
    width = _bin_width(rr, bins, resolution)
    nan3 = np.full(3, np.nan)
    if T is None:
        T_est, n_max = _peaks(rr, width, resolution)
        if T_est.size < 3:
            return HistogramEstimate(
                T=np.concatenate([T_est, nan3])[:3],
                lam=nan3,
                heights=nan3,
                positive=False,
                note=f"the histogram (bin width {width * 1e3:.2f} ms) has {n_max} maxima, "
                "not 3: no thresholds to read off",
                T_source="peaks",
                bin_width=width,
            )
        T, source = T_est, "peaks"
        note = f"{n_max} histogram maxima; the 3 most prominent give T. "
    else:
        T, source, note = _thresholds(T), "given", ""
    raw = _heights(rr, T, resolution)
    sols = _solve_rates(raw, T)
    ok = [s for s in sols if np.all(s >= 0)]
    if ok:
        lam, positive = ok[0], True
        note += f"{len(sols)} real solution(s), {len(ok)} with every rate >= 0"
        note += " (the one with the smallest Lam is reported)." if len(ok) > 1 else "."
    else:
        lam, positive = nan3, False
        why = (
            f"{len(sols)} real solution(s), each with a negative rate"
            if sols
            else "the equations have no real solution"
        )
        note += (
            f"no solution with every rate >= 0 ({why}): these thresholds and heights are not "
            "those of Eq. 16."
        )
    return HistogramEstimate(
        T=np.asarray(T, dtype=float),
        lam=lam,
        heights=raw,
        positive=positive,
        note=note,
        T_source=source,
        bin_width=width,
        solutions=tuple(tuple(map(float, s)) for s in sols),
    )
