"""Goodness of fit by time rescaling (MODELS.md, Case III "Goodness of fit").

Under the model the rescaled intervals u_k = F(RR_k | history) are iid Uniform(0, 1) (the
time-rescaling theorem). For quantised data the PIT is randomised within each interval's bin:
exactly uniform when each RR is censored to its bin, but annotated beat times are rounded
instead, which makes each RR's error triangular on (-resolution, resolution), so on real
records u is only approximately uniform (until a rounded-beat-time likelihood exists). The
checks: a Kolmogorov-Smirnov test of uniformity with the 95% band 1.36/sqrt(N) of Brown et
al.'s KS plot, and the autocorrelation of z_k = Phi^-1(u_k) against +-1.96/sqrt(N).
:func:`goodness` repeats them for posterior draws, giving a distribution of KS distances
instead of one number at a point estimate.

The verdict is :func:`predictive_goodness`: for each posterior draw theta_s, the KS distance and
the portmanteau Q = N sum_{k=1}^{20} acf_k^2 of the record's u under theta_s are compared with
those of a record simulated from theta_s (same length, same resolution, same conditioning
intervals) and rescaled under theta_s: posterior-predictive p-values of realised
discrepancies (Gelman, Meng and Stern 1996). This uses neither the nominal band, which applied
to fitted draws is conservative and uncalibrated, nor lag 1 alone. The rule "consistent unless
either p < 0.05" was calibrated on records simulated from fitted models and refitted
(``tests/test_goodness.py::test_predictive_rule_false_alarm_rate``): see
:data:`FALSE_ALARM`.

References
----------
E. N. Brown, R. Barbieri, V. Ventura, R. E. Kass, L. M. Frank, "The time-rescaling theorem and
its application to neural spike train data analysis", Neural Computation 14 (2002) 325-346.
A. Gelman, X.-L. Meng, H. Stern, "Posterior predictive assessment of model fitness via
realized discrepancies", Statistica Sinica 6 (1996) 733-807.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import special, stats

from .._validate import as_rng
from ..errors import BadInput, TooFewIntervals

__all__ = [
    "ALPHA",
    "ACFResult",
    "FALSE_ALARM",
    "GoodnessResult",
    "KSResult",
    "PredictiveGoodness",
    "autocorrelation",
    "goodness",
    "ks_test",
    "predictive_goodness",
    "rescaled",
]

#: Level of each posterior-predictive p-value of :class:`PredictiveGoodness`.
ALPHA = 0.05
#: The rule's false-alarm rate as measured (tests/test_goodness.py, slow): 0 alarms on 20
#: records of 1000 intervals simulated from a fitted constant-rate model and refitted (95%
#: upper bound 14%); the smallest p-values were 0.23 (KS) and 0.10 (ACF): the check is
#: conservative, as realised-discrepancy p-values are.
FALSE_ALARM = (
    "on 20 records simulated from a fitted constant-rate model and refitted it raised no false "
    "alarm (95% upper bound 14%; smallest p 0.23 for KS, 0.10 for the ACF), so it is conservative."
)


@dataclass(frozen=True)
class KSResult:
    """KS test of u against Uniform(0, 1).

    Attributes
    ----------
    distance : float
        sup |ECDF(u) - u|.
    pvalue : float
        Exact/asymptotic KS p-value (scipy).
    band : float
        95% band half-width 1.36/sqrt(N) of the KS plot.
    fraction_outside : float
        Fraction of the sorted u_(k) farther than ``band`` from the uniform quantiles
        (k - 1/2)/N.
    n : int
    """

    distance: float
    pvalue: float
    band: float
    fraction_outside: float
    n: int

    @property
    def passed(self) -> bool:
        """True when the KS distance is inside the 95% band."""
        return self.distance <= self.band


@dataclass(frozen=True)
class ACFResult:
    """Autocorrelation of Phi^-1(u) at ``lags`` with the band 1.96/sqrt(N)."""

    lags: np.ndarray
    acf: np.ndarray
    band: float
    fraction_outside: float


@dataclass(frozen=True)
class GoodnessResult:
    """Per posterior draw: KS distance, p-value and the lag-1 autocorrelation of Phi^-1(u).

    ``band`` is 1.36/sqrt(N) for the distances and ``acf_band`` 1.96/sqrt(N).
    """

    distance: np.ndarray
    pvalue: np.ndarray
    acf1: np.ndarray
    band: float
    acf_band: float
    n: int

    def summary(self) -> dict[str, float]:
        """Median and 94% interval of the KS distance, the fraction of draws inside the band
        and the median lag-1 autocorrelation."""
        lo, med, hi = np.quantile(self.distance, [0.03, 0.5, 0.97])
        return {
            "ks_median": float(med),
            "ks_lo94": float(lo),
            "ks_hi94": float(hi),
            "band": self.band,
            "fraction_inside": float(np.mean(self.distance <= self.band)),
            "acf1_median": float(np.median(self.acf1)),
            "acf_band": self.acf_band,
            "n": self.n,
        }


def _as_u(u) -> np.ndarray:
    u = np.asarray(u, dtype=np.float64)
    if u.ndim != 1:
        raise BadInput(f"u must be 1-D, got shape {u.shape}")
    if u.size < 2:
        raise TooFewIntervals(f"goodness of fit needs at least 2 values of u, got {u.size}")
    if not np.all((u >= 0) & (u <= 1)):
        raise BadInput("u must lie in [0, 1] (and not be NaN)")
    return u


def ks_test(u) -> KSResult:
    """KS test of the rescaled intervals against Uniform(0, 1) with the 95% band."""
    u = _as_u(u)
    n = u.size
    res = stats.kstest(u, "uniform")
    band = 1.36 / np.sqrt(n)
    q = (np.arange(1, n + 1) - 0.5) / n
    outside = float(np.mean(np.abs(np.sort(u) - q) > band))
    return KSResult(float(res.statistic), float(res.pvalue), float(band), outside, n)


def _acf(z, lags):
    """Sample autocorrelation of each row of z (..., N) at ``lags``."""
    z = z - z.mean(axis=-1, keepdims=True)
    den = np.sum(z * z, axis=-1)
    n = z.shape[-1]
    return np.stack([np.sum(z[..., : n - k] * z[..., k:], axis=-1) / den for k in lags], -1)


def _z(u):
    tiny = np.finfo(float).tiny
    return special.ndtri(np.clip(u, tiny, 1.0 - np.finfo(float).epsneg))


def autocorrelation(u, lags=range(1, 21)) -> ACFResult:
    """Autocorrelation of z_k = Phi^-1(u_k) at ``lags`` (default 1..20) against the white-noise
    band +-1.96/sqrt(N)."""
    u = _as_u(u)
    lags = np.asarray(list(lags), dtype=int)
    if lags.size == 0 or lags.min() < 1 or lags.max() >= u.size:
        raise BadInput(f"lags must be within 1..{u.size - 1}, got {lags.tolist()}")
    acf = _acf(_z(u), lags)
    band = 1.96 / np.sqrt(u.size)
    return ACFResult(lags, acf, float(band), float(np.mean(np.abs(acf) > band)))


def rescaled(model, theta, data, *, rng=None) -> np.ndarray:
    """The time-rescaled u_k of ``data`` under ``model`` at ``theta`` (the model's PIT,
    randomised for quantised data); Uniform(0, 1) iid under the model."""
    return model.pit(theta, data, rng=as_rng(rng))


def _posterior_draws(fit, draws: int, rng) -> np.ndarray:
    post = fit.posterior["posterior"]
    cols = [np.asarray(post[p].values).reshape(-1) for p in fit.model.param_names]
    arr = np.stack(cols, axis=-1)
    if draws < arr.shape[0]:
        arr = arr[rng.choice(arr.shape[0], size=draws, replace=False)]
    return arr


def goodness(fit, *, draws: int = 100, rng=None) -> GoodnessResult:
    """KS distance, p-value and lag-1 autocorrelation of Phi^-1(u) for ``draws`` posterior
    draws of ``fit`` (``fit.model``, ``fit.data``, ``fit.posterior``)."""
    if not isinstance(draws, (int, np.integer)) or draws < 1:
        raise BadInput(f"draws={draws!r} must be a positive integer")
    rng = as_rng(rng)
    theta = _posterior_draws(fit, int(draws), rng)
    u = np.asarray(fit.model.pit(theta, fit.data, rng=rng))
    n = u.shape[-1]
    ks = [stats.kstest(row, "uniform") for row in u]
    return GoodnessResult(
        distance=np.array([k.statistic for k in ks]),
        pvalue=np.array([k.pvalue for k in ks]),
        acf1=_acf(_z(u), [1])[..., 0],
        band=float(1.36 / np.sqrt(n)),
        acf_band=float(1.96 / np.sqrt(n)),
        n=int(n),
    )


@dataclass(frozen=True)
class PredictiveGoodness:
    """Posterior-predictive time-rescaling check (see the module notes).

    Attributes
    ----------
    ks_observed, ks_replicated : ndarray (draws,)
        KS distance from Uniform(0, 1) of the record's u, and of a simulated record's u,
        under each posterior draw.
    q_observed, q_replicated : ndarray (draws,)
        Portmanteau N sum_k acf_k^2 of Phi^-1(u) over ``lags``, likewise.
    lags : ndarray
    n : int
        Rescaled intervals per record.
    """

    ks_observed: np.ndarray
    ks_replicated: np.ndarray
    q_observed: np.ndarray
    q_replicated: np.ndarray
    lags: np.ndarray
    n: int

    @property
    def p_ks(self) -> float:
        """P(KS_rep >= KS_obs) over the draws."""
        return float(np.mean(self.ks_replicated >= self.ks_observed))

    @property
    def p_acf(self) -> float:
        """P(Q_rep >= Q_obs) over the draws."""
        return float(np.mean(self.q_replicated >= self.q_observed))

    @property
    def consistent(self) -> bool:
        """Neither p-value below :data:`ALPHA`."""
        return self.p_ks >= ALPHA and self.p_acf >= ALPHA


def _portmanteau(u: np.ndarray, lags: np.ndarray) -> np.ndarray:
    return u.shape[-1] * np.sum(_acf(_z(u), lags) ** 2, axis=-1)


def _replicates(fit, theta: np.ndarray, rng) -> list:
    """One simulated record per theta row: the record's length, its conditioning intervals
    (history models) and its resolution (beat times rounded as annotations are)."""
    import inspect

    from ..records import RRSeries

    model, data = fit.model, fit.data
    n0 = model.n_conditioning
    head = data.rr[:n0]
    opts = {}
    if data.resolution is not None and "resolution" in inspect.signature(model.simulate).parameters:
        opts["resolution"] = data.resolution
    if hasattr(model, "replicate"):  # driven by a recorded signal: the record's own replicate
        return model.replicate(theta, data, rng=rng, **opts)
    sims = model.simulate(theta, len(data) - n0, rng=rng, history=head if n0 else None, **opts)
    sims = sims if isinstance(sims, (list, tuple)) else [sims]
    rows = [np.asarray(getattr(x, "rr", x), dtype=float) for x in sims]
    rows = rows[0] if len(rows) == 1 and rows[0].ndim == 2 else rows
    return [RRSeries.from_rr(np.concatenate([head, r]), resolution=data.resolution) for r in rows]


def predictive_goodness(fit, *, draws: int = 100, lags=range(1, 21), rng=None):
    """Posterior-predictive p-values of the time-rescaling KS distance and of the ACF of
    Phi^-1(u) over ``lags`` (default 1-20) for ``draws`` posterior draws of ``fit``.

    Returns
    -------
    PredictiveGoodness
    """
    if not isinstance(draws, (int, np.integer)) or draws < 1:
        raise BadInput(f"draws={draws!r} must be a positive integer")
    rng = as_rng(rng)
    theta = _posterior_draws(fit, int(draws), rng)
    model = fit.model
    u_obs = np.asarray(model.pit(theta, fit.data, rng=rng))
    lags = np.asarray(list(lags), dtype=int)
    if lags.size == 0 or lags.min() < 1 or lags.max() >= u_obs.shape[-1]:
        raise BadInput(f"lags must be within 1..{u_obs.shape[-1] - 1}, got {lags.tolist()}")
    reps = _replicates(fit, theta, rng)
    u_rep = np.stack(
        [np.asarray(model.pit(t, r, rng=rng)) for t, r in zip(theta, reps, strict=True)]
    )
    return PredictiveGoodness(
        ks_observed=np.array([stats.kstest(row, "uniform").statistic for row in u_obs]),
        ks_replicated=np.array([stats.kstest(row, "uniform").statistic for row in u_rep]),
        q_observed=_portmanteau(u_obs, lags),
        q_replicated=_portmanteau(u_rep, lags),
        lags=lags,
        n=int(u_obs.shape[-1]),
    )
