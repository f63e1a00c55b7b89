"""Fractal measures of RR series: rescaled-range Hurst exponent and DFA (numpy only).

Every function takes one series (1-D) or many equal-length series (2-D, one per row) and works
on all rows at once; the only Python loop is over the (few) window sizes. The conventions are
those of nolds (Schölzel, https://github.com/CSchoel/nolds) so that, given the same window sizes,
the results agree with ``nolds.hurst_rs(fit="poly")`` and ``nolds.dfa(fit_exp="poly")`` to
rounding (tested to 1e-8).

The paper reads heart health from Hurst exponents without saying which estimator produced its
numbers; report the estimator (:class:`HurstResult` / :class:`DfaResult` carry their settings).

References
----------
.. [1] H. E. Hurst, "Long-term storage capacity of reservoirs", Trans. Am. Soc. Civ. Eng. 116
   (1951) 770-799.
.. [2] A. A. Anis and E. H. Lloyd, "The expected value of the adjusted rescaled Hurst range of
   independent normal summands", Biometrika 63 (1976) 111-116; E. E. Peters, "Fractal Market
   Analysis" (Wiley, 1994); R. Weron, Physica A 312 (2002) 285-299.
.. [3] C.-K. Peng, S. Havlin, H. E. Stanley and A. L. Goldberger, "Quantification of scaling
   exponents and crossover phenomena in nonstationary heartbeat time series", Chaos 5 (1995)
   82-87 (alpha_1 over 4-16 beats, alpha_2 over 16-64 beats).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from ..errors import BadInput
from ._rows import as_rows, masked_line_fit, shaped

__all__ = [
    "ALPHA1_SCALES",
    "ALPHA2_SCALES",
    "DfaResult",
    "HurstResult",
    "default_scales",
    "default_windows",
    "dfa",
    "dfa_alpha1",
    "dfa_alpha2",
    "expected_rs",
    "hurst_rs",
]

#: Box sizes of the short-term DFA exponent alpha_1 (every integer 4..16 beats) [3].
ALPHA1_SCALES = np.arange(4, 17)
#: Box sizes of the long-term DFA exponent alpha_2 (every integer 16..64 beats) [3].
ALPHA2_SCALES = np.arange(16, 65)

_MIN_DEFAULT_RS = 10  # shortest series for which default_windows gives >= 3 window sizes
_MIN_DEFAULT_DFA = 71  # nolds' own threshold for its default DFA scales


class _Scalar:
    """``float(result)`` for a result computed on one series."""

    _value_name = ""

    def __float__(self) -> float:
        value = np.asarray(getattr(self, self._value_name))
        if value.size != 1:
            raise TypeError(
                f"float() needs a result for one series; this one has {value.size} rows "
                f"(use .{self._value_name})"
            )
        return float(value)


@dataclass(frozen=True)
class HurstResult(_Scalar):
    """Rescaled-range Hurst exponent of one or many series.

    Attributes
    ----------
    H : float or ndarray (rows,)
        The Hurst exponent (NaN for a row with fewer than two usable window sizes, e.g. a
        constant series).
    windows : ndarray of int (k,)
        Window sizes n.
    rs : ndarray (k,) or (rows, k)
        (R/S)_n, NaN where no segment had a non-zero range.
    slope, intercept : float or ndarray (rows,)
        Least-squares line through (log n, log (R/S)_n), or through
        (log n, log (R/S)_n - log E[(R/S)_n]) when ``corrected``.
    corrected : bool
        Whether the Anis-Lloyd-Peters correction was applied (then ``H = slope + 0.5``).
    """

    H: np.ndarray
    windows: np.ndarray
    rs: np.ndarray
    slope: np.ndarray
    intercept: np.ndarray
    corrected: bool

    _value_name = "H"


@dataclass(frozen=True)
class DfaResult(_Scalar):
    """Detrended-fluctuation-analysis exponent of one or many series.

    Attributes
    ----------
    alpha : float or ndarray (rows,)
        Slope of log F(n) against log n.
    scales : ndarray of int (k,)
        Box sizes n.
    fluctuations : ndarray (k,) or (rows, k)
        F(n), NaN where it is exactly zero (left out of the fit, as nolds does).
    intercept : float or ndarray (rows,)
        Intercept of the line.
    order : int
        Order of the polynomial trend removed in each box.
    overlap : bool
        Whether boxes overlapped by half.
    """

    alpha: np.ndarray
    scales: np.ndarray
    fluctuations: np.ndarray
    intercept: np.ndarray
    order: int
    overlap: bool

    _value_name = "alpha"


# ------------------------------------------------------------------------------ windows
def default_windows(n: int) -> np.ndarray:
    """Default R/S window sizes for a series of ``n`` values: nolds' ``logmid_n(n, 1/4, 15)``.

    Up to 15 logarithmically spaced sizes in the middle quarter of [0, log n] (both very small
    and very large windows add variance); e.g. 13..67 for n = 1000 and 75..1101 for 100 000.
    """
    log_n = math.log(n)
    mid = log_n * 0.375 + np.arange(15) / 15.0 * log_n * 0.25
    return np.unique(np.round(np.exp(mid)).astype(np.int64))


def default_scales(n: int) -> np.ndarray:
    """Default DFA box sizes for ``n`` values: nolds' ``logarithmic_n(4, 0.1 n, 1.2)``.

    4, 4*1.2, 4*1.2^2, ... (rounded down, duplicates dropped) up to a tenth of the length, so
    that every scale has at least ten boxes.
    """
    max_i = math.floor(math.log(0.1 * n / 4) / math.log(1.2))
    sizes = np.floor(4 * 1.2 ** np.arange(max_i + 1)).astype(np.int64)
    return np.unique(sizes)


def _sizes(sizes, what: str, *, smallest: int) -> np.ndarray:
    arr = np.asarray(sizes)
    if arr.ndim != 1 or arr.size < 2:
        raise BadInput(f"{what} must be a 1-D list of at least two sizes, got {sizes!r}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise BadInput(f"{what} must be whole numbers, got {sizes!r}")
        arr = arr.astype(np.int64)
    if np.any(arr < smallest):
        raise BadInput(f"every {what[:-1]} must be >= {smallest}, got {int(arr.min())}")
    if np.unique(arr).size != arr.size:
        raise BadInput(f"{what} must be distinct, got {sizes!r}")
    return arr.astype(np.int64)


def _too_short(func: str, length: int, minimum: int, detail: str) -> BadInput:
    return BadInput(
        f"{func} needs series of at least {minimum} values {detail}; got {length}. "
        f"Use a longer series or smaller window sizes."
    )


# ------------------------------------------------------------------------------ R/S
def expected_rs(n) -> np.ndarray:
    """Anis-Lloyd-Peters expected (R/S)_n of white noise [2], as nolds computes it.

    E[(R/S)_n] = (n - 1/2)/n * Gamma((n-1)/2) / (sqrt(pi) Gamma(n/2)) * sum_{i=1}^{n-1}
    sqrt((n-i)/i); for n > 340 the Gamma ratio is replaced by 1/sqrt(n pi/2), Peters'
    large-n form (Weron's convention, kept so that results match nolds).
    """
    out = []
    for m in np.atleast_1d(np.asarray(n, dtype=np.int64)):
        m = int(m)
        i = np.arange(1, m)
        back = np.sum(np.sqrt((m - i) / i))
        if m <= 340:
            middle = math.exp(math.lgamma((m - 1) * 0.5) - math.lgamma(m * 0.5)) / math.sqrt(
                math.pi
            )
        else:
            middle = 1.0 / math.sqrt(m * math.pi * 0.5)
        out.append((m - 0.5) / m * middle * back)
    return np.asarray(out) if np.ndim(n) else out[0]


def _rs_values(x: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """(R/S)_n for each row and window: mean over the complete, non-overlapping segments of
    length n (the tail of the series that does not fill a segment is dropped), leaving out
    segments whose range is zero; S uses ddof=1."""
    rows, length = x.shape
    out = np.empty((rows, windows.size))
    for j, n in enumerate(windows):
        m = length // n
        seg = x[:, : m * n].reshape(rows, m, n)
        dev = seg - seg.mean(axis=-1, keepdims=True)
        walk = np.cumsum(dev, axis=-1)
        r = walk.max(axis=-1) - walk.min(axis=-1)
        s = np.sqrt((dev * dev).sum(axis=-1) / (n - 1))
        ok = (r != 0) & (s != 0)
        ratio = np.where(ok, r / np.where(ok, s, 1.0), 0.0)
        count = ok.sum(axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, j] = np.where(count > 0, ratio.sum(axis=-1) / count, np.nan)
    return out


def hurst_rs(x, *, windows=None, corrected: bool = False) -> HurstResult:
    """Hurst exponent by rescaled-range (R/S) analysis [1].

    Each series is cut into non-overlapping segments of length n for every window size n; in
    each segment R is the range of the cumulated deviations from the segment mean and S its
    standard deviation (ddof=1); (R/S)_n is the mean over segments with R > 0. H is the
    least-squares slope of log (R/S)_n against log n. With ``corrected=True`` the
    Anis-Lloyd-Peters expectation for white noise is subtracted first,
    ``log (R/S)_n - log E[(R/S)_n]``, and H is that slope + 0.5 [2] (nolds' ``corrected``).

    Parameters
    ----------
    x : array_like, shape (N,) or (rows, N), or an RRSeries
        Series, one per row.
    windows : sequence of int, optional
        Window sizes (>= 2, distinct, at most N). Default :func:`default_windows` (N), the
        same as nolds' default.
    corrected : bool
        Apply the Anis-Lloyd-Peters small-sample correction.

    Returns
    -------
    HurstResult
        ``float(result)`` is H for a single series.

    Raises
    ------
    BadInput
        NaN/inf in ``x``, invalid window sizes, or a series shorter than the largest window
        (the message names the minimum length).
    """
    a, one_d = as_rows(x)
    length = a.shape[1]
    if windows is None:
        if length < _MIN_DEFAULT_RS:
            raise _too_short("hurst_rs", length, _MIN_DEFAULT_RS, "for the default windows")
        win = default_windows(length)
    else:
        win = _sizes(windows, "windows", smallest=2)
        if win.max() > length:
            raise _too_short("hurst_rs", length, int(win.max()), f"for windows up to {win.max()}")
    rs = _rs_values(a, win)
    with np.errstate(divide="ignore"):
        y = np.log(rs)
    if corrected:
        y = y - np.log(expected_rs(win))
    slope, intercept = masked_line_fit(np.log(win), y)
    h = slope + 0.5 if corrected else slope
    return HurstResult(
        H=shaped(h, one_d),
        windows=win,
        rs=shaped(rs, one_d),
        slope=shaped(slope, one_d),
        intercept=shaped(intercept, one_d),
        corrected=bool(corrected),
    )


# ------------------------------------------------------------------------------ DFA
def _fluctuations(walk: np.ndarray, scales: np.ndarray, order: int, overlap: bool) -> np.ndarray:
    """F(n) for each row and box size: RMS residual of the profile around a least-squares
    polynomial of degree ``order`` fitted in each box (boxes of n from the start, dropping the
    tail; with ``overlap`` boxes start every n//2 values, at 0 <= start < N - n)."""
    rows, length = walk.shape
    out = np.empty((rows, scales.size))
    for j, n in enumerate(scales):
        if overlap:
            starts = np.arange(0, length - n, n // 2)
            boxes = sliding_window_view(walk, n, axis=-1)[:, starts, :]
        else:
            m = length // n
            boxes = walk[:, : m * n].reshape(rows, m, n)
        # orthonormal basis of the polynomials of degree <= order on 0..n-1
        q, _ = np.linalg.qr(np.vander(np.arange(n, dtype=float), order + 1, increasing=True))
        boxes = boxes - boxes.mean(axis=-1, keepdims=True)
        resid = boxes - (boxes @ q) @ q.T
        out[:, j] = np.sqrt(np.mean(resid * resid, axis=(-2, -1)))
    return out


def dfa(x, *, scales=None, order: int = 1, overlap: bool = False) -> DfaResult:
    """Detrended fluctuation analysis exponent alpha [3].

    The profile ``y_k = sum_{i<=k} (x_i - mean x)`` is cut into boxes of n values; in each box
    a polynomial of degree ``order`` is fitted by least squares and removed; F(n) is the root
    of the mean squared residual over all boxes; alpha is the least-squares slope of log F(n)
    against log n. For fractional Gaussian noise alpha estimates H; alpha > 1 indicates a
    non-stationary (fractional-Brownian-like) series.

    Parameters
    ----------
    x : array_like, shape (N,) or (rows, N), or an RRSeries
        Series, one per row.
    scales : sequence of int, optional
        Box sizes (>= order + 2, distinct, < N). Default :func:`default_scales` (N), the same
        as nolds' default (needs N >= 71).
    order : int
        Degree of the local trend (1 = linear, DFA1).
    overlap : bool
        Boxes overlapping by half (nolds' default is True; here False, as in Peng et al.).

    Returns
    -------
    DfaResult
        ``float(result)`` is alpha for a single series.

    Raises
    ------
    BadInput
        NaN/inf in ``x``, invalid scales or order, or a series not longer than the largest box
        (the message names the minimum length).
    """
    a, one_d = as_rows(x)
    length = a.shape[1]
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise BadInput(f"order must be a non-negative integer, got {order!r}")
    if scales is None:
        if length < _MIN_DEFAULT_DFA:
            raise _too_short("dfa", length, _MIN_DEFAULT_DFA, "for the default scales")
        sc = default_scales(length)
    else:
        sc = _sizes(scales, "scales", smallest=int(order) + 2)
        if sc.max() >= length:
            raise _too_short("dfa", length, int(sc.max()) + 1, f"for scales up to {sc.max()}")
    walk = np.cumsum(a - a.mean(axis=-1, keepdims=True), axis=-1)
    f = _fluctuations(walk, sc, int(order), bool(overlap))
    f[f == 0] = np.nan
    alpha, intercept = masked_line_fit(np.log(sc), np.log(f))
    return DfaResult(
        alpha=shaped(alpha, one_d),
        scales=sc,
        fluctuations=shaped(f, one_d),
        intercept=shaped(intercept, one_d),
        order=int(order),
        overlap=bool(overlap),
    )


def dfa_alpha1(x, *, order: int = 1, overlap: bool = False) -> DfaResult:
    """Short-term DFA exponent alpha_1: :func:`dfa` over every box size 4..16 beats [3]."""
    return dfa(x, scales=ALPHA1_SCALES, order=order, overlap=overlap)


def dfa_alpha2(x, *, order: int = 1, overlap: bool = False) -> DfaResult:
    """Long-term DFA exponent alpha_2: :func:`dfa` over every box size 16..64 beats [3]."""
    return dfa(x, scales=ALPHA2_SCALES, order=order, overlap=overlap)
