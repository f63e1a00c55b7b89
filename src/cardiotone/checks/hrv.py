"""Time- and frequency-domain heart-rate-variability indices (numpy only).

Every index takes one series (1-D) or many equal-length series (2-D, one per row) of RR
intervals in seconds and is computed on all rows at once. Definitions follow the Task Force of
the ESC and NASPE, "Heart rate variability: standards of measurement, physiological
interpretation and clinical use", Circulation 93 (1996) 1043-1065 [1]; the Poincaré indices
follow Brennan, Palaniswami and Kamen, IEEE Trans. Biomed. Eng. 48 (2001) 1342-1347 [2]; the
spectrum is the Lomb-Scargle periodogram of the unevenly sampled series (N. R. Lomb,
Astrophys. Space Sci. 39 (1976) 447; J. D. Scargle, Astrophys. J. 263 (1982) 835) [3].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInput
from ._rows import as_rows, shaped

__all__ = [
    "HF_BAND",
    "LF_BAND",
    "Poincare",
    "SpectralBands",
    "lf_hf",
    "lomb_scargle",
    "pnn50",
    "rmssd",
    "sd1_sd2",
    "sdnn",
]

#: Low-frequency band (Hz) [1].
LF_BAND = (0.04, 0.15)
#: High-frequency band (Hz) [1].
HF_BAND = (0.15, 0.40)

_CHUNK = 4_000_000  # elements of the (rows, N, frequencies) work array per step


def _rows_at_least(rr, minimum: int, func: str, what: str = "intervals"):
    a, one_d = as_rows(rr, "rr")
    if a.shape[1] < minimum:
        raise BadInput(f"{func} needs at least {minimum} {what} per series; got {a.shape[1]}")
    return a, one_d


def _differences(rr, differences: bool, func: str):
    if differences:
        return _rows_at_least(rr, 1, func, "successive differences")
    a, one_d = _rows_at_least(rr, 2, func)
    return np.diff(a, axis=-1), one_d


def sdnn(rr) -> np.ndarray:
    """Standard deviation of the intervals (ddof=1), per row of a 1-D or 2-D array [1]."""
    a, one_d = _rows_at_least(rr, 2, "sdnn")
    return shaped(np.std(a, axis=-1, ddof=1), one_d)


def rmssd(rr, *, differences: bool = False) -> np.ndarray:
    """Root mean square of successive differences, per row [1].

    With ``differences=True`` the input already holds the successive differences (so that
    gaps left by cleaning can be excluded by the caller).
    """
    d, one_d = _differences(rr, differences, "rmssd")
    return shaped(np.sqrt(np.mean(d * d, axis=-1)), one_d)


def pnn50(rr, *, threshold: float = 0.05, differences: bool = False) -> np.ndarray:
    """Percentage of successive differences larger than 50 ms in absolute value, per row [1].

    Parameters
    ----------
    rr : array_like, shape (N,) or (rows, N)
        RR intervals (s), or their successive differences with ``differences=True``.
    threshold : float
        The threshold in seconds (0.05 = 50 ms; "pNNx" for other values); strictly greater.

    Returns
    -------
    float or ndarray
        Percent (0-100) of the N-1 differences with ``|RR_{k+1} - RR_k| > threshold``.
    """
    if not (np.isfinite(threshold) and threshold >= 0):
        raise BadInput(f"threshold must be a non-negative number of seconds, got {threshold!r}")
    d, one_d = _differences(rr, differences, "pnn50")
    return shaped(100.0 * np.mean(np.abs(d) > threshold, axis=-1), one_d)


@dataclass(frozen=True)
class Poincare:
    """Poincaré-plot indices [2] (seconds): ``sd1`` across and ``sd2`` along the identity line."""

    sd1: np.ndarray
    sd2: np.ndarray

    @property
    def ratio(self) -> np.ndarray:
        """SD1/SD2."""
        return self.sd1 / self.sd2


def sd1_sd2(rr) -> Poincare:
    """SD1 and SD2 of the Poincaré plot (RR_k, RR_{k+1}) [2].

    SD1 = std((RR_{k+1} - RR_k)/sqrt 2) and SD2 = std((RR_{k+1} + RR_k)/sqrt 2) over the N-1
    pairs, both with ddof=1 (so SD1^2 = Var(dRR)/2 and SD1^2 + SD2^2 = Var(RR_k) + Var(RR_{k+1})).
    """
    a, one_d = _rows_at_least(rr, 3, "sd1_sd2")
    lo, hi = a[:, :-1], a[:, 1:]
    sd1 = np.std((hi - lo) / np.sqrt(2.0), axis=-1, ddof=1)
    sd2 = np.std((hi + lo) / np.sqrt(2.0), axis=-1, ddof=1)
    return Poincare(sd1=shaped(sd1, one_d), sd2=shaped(sd2, one_d))


def lomb_scargle(t, y, freqs) -> np.ndarray:
    """Classical Lomb-Scargle periodogram [3] of each row of ``y`` sampled at ``t``.

    ::

        P(f) = 1/2 [ (sum_k y_k cos w(t_k - tau))^2 / sum_k cos^2 w(t_k - tau)
                   + (sum_k y_k sin w(t_k - tau))^2 / sum_k sin^2 w(t_k - tau) ],

    w = 2 pi f, tan(2 w tau) = sum sin 2wt / sum cos 2wt. ``y`` is used as given (its baseline
    is taken to be 0). Equals ``scipy.signal.lombscargle(t, y, 2*pi*freqs)`` (no floating
    mean, unnormalised) row by row; for evenly sampled data it is |sum y e^{-iwt}|^2 / N.

    Parameters
    ----------
    t, y : ndarray, shape (rows, N)
        Sample times (s) and values.
    freqs : ndarray, shape (F,)
        Frequencies in Hz (> 0).

    Returns
    -------
    ndarray, shape (rows, F)
    """
    t = t - t[:, :1]  # the periodogram is shift-invariant; small arguments keep cos accurate
    rows, n = t.shape
    out = np.empty((rows, freqs.size))
    step = max(1, _CHUNK // (rows * n))
    for j0 in range(0, freqs.size, step):
        w = 2.0 * np.pi * freqs[j0 : j0 + step]
        arg = t[:, :, None] * w
        c, s = np.cos(arg), np.sin(arg)
        cc = np.einsum("rnf,rnf->rf", c, c)
        cs = np.einsum("rnf,rnf->rf", c, s)
        ss = n - cc
        yc = np.einsum("rn,rnf->rf", y, c)
        ys = np.einsum("rn,rnf->rf", y, s)
        phi = 0.5 * np.arctan2(2.0 * cs, cc - ss)
        cp, sp = np.cos(phi), np.sin(phi)
        num_c = (yc * cp + ys * sp) ** 2
        num_s = (ys * cp - yc * sp) ** 2
        den_c = cc * cp**2 + 2.0 * cs * cp * sp + ss * sp**2
        den_s = ss * cp**2 - 2.0 * cs * cp * sp + cc * sp**2
        out[:, j0 : j0 + step] = 0.5 * (num_c / den_c + num_s / den_s)
    return out


@dataclass(frozen=True)
class SpectralBands:
    """Spectral powers (s^2) in the LF and HF bands and their ratio LF/HF.

    ``freqs`` (Hz) and ``psd`` (s^2/Hz, shape (F,) or (rows, F)) are the one-sided spectral
    density the band powers were summed from.
    """

    lf: np.ndarray
    hf: np.ndarray
    freqs: np.ndarray
    psd: np.ndarray

    @property
    def ratio(self) -> np.ndarray:
        """LF/HF."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.lf / self.hf


def lf_hf(rr, *, times=None, detrend: str = "linear", df: float = 0.001) -> SpectralBands:
    """LF (0.04-0.15 Hz) and HF (0.15-0.40 Hz) power of the RR tachogram [1] by Lomb-Scargle [3].

    The tachogram is the unevenly sampled series RR_k at its beat times t_k (the end of each
    interval), so no interpolation or resampling is done and gaps left by cleaning are
    handled by passing the true ``times``. Steps, per row:

    1. detrending: ``"linear"`` removes the least-squares line a + b t_k (default; removes the
       mean and a slow drift), ``"mean"`` only the mean;
    2. the classical Lomb-Scargle periodogram P(f) (:func:`lomb_scargle`) on a grid of bin
       centres f = 0.04 + df (j + 1/2) spanning both bands;
    3. normalisation to a one-sided density PSD(f) = 2 P(f) * mean(RR) (s^2/Hz), which for
       evenly sampled data integrates over (0, Nyquist) to the variance (Parseval);
    4. band power = sum of PSD(f) * df over the bins of the band (LF [0.04, 0.15), HF
       [0.15, 0.40)), in s^2 (multiply by 1e6 for the usual ms^2). LF/HF is :attr:`ratio`.

    Parameters
    ----------
    rr : array_like (N,) or (rows, N), or an RRSeries
        RR intervals (s); an RRSeries also supplies its beat times.
    times : array_like, optional
        Beat times (s) of the same shape; default the cumulative sum of ``rr`` (contiguous).
    detrend : {"linear", "mean"}
        Trend removed before the periodogram.
    df : float
        Frequency-grid spacing in Hz; must divide both bands (default 1 mHz).

    Raises
    ------
    BadInput
        NaN, fewer than 4 intervals, a record shorter than 25 s (one LF cycle), non-increasing
        times, an unknown ``detrend`` or a ``df`` that does not divide the bands.
    """
    if times is None and hasattr(rr, "times") and hasattr(rr, "rr"):
        times = rr.times
    a, one_d = _rows_at_least(rr, 4, "lf_hf")
    if times is None:
        t = np.cumsum(a, axis=-1)
    else:
        t, _ = as_rows(times, "times")
        if t.shape != a.shape:
            raise BadInput(f"times has shape {t.shape[1:] if one_d else t.shape}, rr {a.shape}")
        if np.any(np.diff(t, axis=-1) <= 0):
            raise BadInput("times must be strictly increasing within each series")
    duration = t[:, -1] - t[:, 0] + a[:, 0]
    if duration.min() < 1.0 / LF_BAND[0]:
        raise BadInput(
            f"lf_hf needs at least {1.0 / LF_BAND[0]:g} s of data per series (one cycle at "
            f"{LF_BAND[0]} Hz); the shortest series lasts {duration.min():.3g} s"
        )
    if detrend == "linear":
        tc = t - t.mean(axis=-1, keepdims=True)
        yc = a - a.mean(axis=-1, keepdims=True)
        slope = (tc * yc).sum(axis=-1, keepdims=True) / (tc * tc).sum(axis=-1, keepdims=True)
        y = yc - slope * tc
    elif detrend == "mean":
        y = a - a.mean(axis=-1, keepdims=True)
    else:
        raise BadInput(f"detrend must be 'linear' or 'mean', got {detrend!r}")
    n_bins = [(hi - lo) / df for lo, hi in (LF_BAND, HF_BAND)]
    if not (df > 0 and all(abs(b - round(b)) < 1e-9 and round(b) >= 1 for b in n_bins)):
        raise BadInput(f"df must be a positive spacing (Hz) dividing both bands, got {df!r}")
    n_lf, n_hf = (round(b) for b in n_bins)
    freqs = LF_BAND[0] + df * (np.arange(n_lf + n_hf) + 0.5)
    psd = 2.0 * lomb_scargle(t, y, freqs) * a.mean(axis=-1, keepdims=True)
    lf = psd[:, :n_lf].sum(axis=-1) * df
    hf = psd[:, n_lf:].sum(axis=-1) * df
    return SpectralBands(
        lf=shaped(lf, one_d), hf=shaped(hf, one_d), freqs=freqs, psd=shaped(psd, one_d)
    )
