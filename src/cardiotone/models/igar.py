"""The field's standard: the history-dependent inverse-Gaussian interval law (IG-AR).

Barbieri, Matten, Alabi and Brown (2005): the RR interval is the first-passage time of a
drifting random walk (an integrate-and-fire pacemaker with noise) whose mean follows an
autoregression on the past intervals (MODELS.md, "Beyond the paper")::

    mu_k = theta0 + sum_j theta_j RR_{k-j},
    p(RR_k | past) = sqrt(kappa / (2 pi r^3)) exp(-kappa (r - mu_k)^2 / (2 mu_k^2 r)).

Fitted by the same :func:`cardiotone.fit` as the race models, so PSIS-LOO and time rescaling
compare the two families on the same intervals. Conditioning follows :class:`HistoryRates`:
the first p intervals and any whose p predecessors cross a cleaning gap are conditioned on.
Support: kappa > 0, mu_k > 0 for every modelled interval, and a stable AR filter (every root
of z^p - sum_j theta_j z^(p-j) inside the unit circle: the mean of a stationary series).

References
----------
R. Barbieri, E. C. Matten, A. A. Alabi, E. N. Brown, "A point-process model of human heartbeat
intervals: new definitions of heart rate and heart rate variability", Am. J. Physiol. Heart
Circ. Physiol. 288 (2005) H424-H435.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import as_rng
from ..errors import BadInput
from . import thresholds as _thresholds
from ._igar_kernel import igar_terms
from .base import Model
from .conditioning import assemble, check_history_data, prepare_history, stationary
from .history import HistoryRates

__all__ = ["InverseGaussianAR"]

_CHUNK = 1 << 22


class InverseGaussianAR(Model):
    """Barbieri et al. (2005)'s IG-AR model of RR intervals.

    Parameters
    ----------
    order : int
        p, the AR order of the mean (1..30).
    likelihood : {"censored", "density"}
        ``censored``: log(F_k(r + d/2) - F_k(r - d/2)) with the IG CDF (falls back to the
        density, with a warning, when the resolution is unknown); ``density``: the IG density.

    Notes
    -----
    Parameters: ``theta0`` (s), ``theta_1..theta_p``, ``kappa`` (s, the IG shape:
    Var RR_k = mu_k^3 / kappa).
    """

    def __init__(self, order: int = 9, likelihood: str = "censored"):
        HistoryRates(order=order, likelihood=likelihood)  # the same checks of the arguments
        self.order = int(order)
        self.likelihood = likelihood
        self.name = f"igar{order}"
        self.param_names = ("theta0", *(f"theta_{j}" for j in range(1, order + 1)), "kappa")
        self._cache = None

    @property
    def n_conditioning(self) -> int:
        return self.order

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "order": self.order, "likelihood": self.likelihood}

    def describe(self) -> str:
        """One line saying which configuration this is (for reports)."""
        return (
            f"inverse-Gaussian AR({self.order}) (Barbieri et al. 2005), "
            f"{self.likelihood} likelihood"
        )

    # ----------------------------------------------------------------- data and support
    def check_data(self, data) -> None:
        check_history_data(self, data)

    modelled = HistoryRates.modelled

    def _prepare(self, data):
        """The modelled intervals and their histories (:func:`.conditioning.prepare_history`)."""
        if self._cache is not None and self._cache[0] is data:
            return self._cache[1]
        self.check_data(data)
        prep = prepare_history(data, self.order, self.likelihood, self.name)
        self._cache = (data, prep)
        return prep

    def _admissible(self, arr):
        ok = np.isfinite(arr).all(-1) & (arr[..., -1] > 0)
        return ok & stationary(np.where(ok[..., None], arr[..., 1:-1], 0.0))

    def _mu(self, rows, X):
        return rows[:, :1] + rows[:, 1:-1] @ X.T

    def support(self, theta, data=None) -> np.ndarray:
        """kappa > 0, a stable AR filter, and (with data) mu_k > 0 for every modelled k."""
        arr = self.as_theta(theta)
        ok = self._admissible(arr)
        if data is None:
            return ok
        X = self._prepare(data).X
        flat, okf = arr.reshape(-1, self.ndim), ok.reshape(-1)
        step = max(1, _CHUNK // max(X.shape[0], 1))
        for i in range(0, flat.shape[0], step):
            okf[i : i + step] &= self._mu(flat[i : i + step], X).min(axis=1) > 0
        return okf.reshape(ok.shape)

    # ----------------------------------------------------------------- likelihood
    def _terms(self, rows, prep, X) -> np.ndarray:
        out = np.empty((rows.shape[0], prep.r.size))
        step = max(1, _CHUNK // max(1, rows.shape[0]))
        kappa = rows[:, -1:]
        for i in range(0, prep.r.size, step):
            sl = slice(i, i + step)
            mu = self._mu(rows, X[sl])
            r = prep.r[sl]
            with np.errstate(invalid="ignore", divide="ignore"):
                if prep.kind == "density":
                    val = _thresholds.ig_logpdf(r, mu, kappa)
                else:
                    lo, hi = np.maximum(r - prep.half, 1e-12), r + prep.half
                    val = _thresholds.log_difference(
                        np.exp(_thresholds.ig_logcdf(lo, mu, kappa)),
                        np.exp(_thresholds.ig_logsf(lo, mu, kappa)),
                        np.exp(_thresholds.ig_logcdf(hi, mu, kappa)),
                        np.exp(_thresholds.ig_logsf(hi, mu, kappa)),
                    )
            out[:, sl] = np.where(mu > 0, val, -np.inf)
        return out

    def log_likelihood(
        self, theta, data, *, pointwise: bool = False, method: str = "auto"
    ) -> np.ndarray:
        """Conditional log-likelihood of the modelled intervals.

        Parameters
        ----------
        theta : array_like (..., ndim) or dict
        data : RRSeries
        pointwise : bool
            Per-interval terms, shape (..., len(data) - order), 0 where an interval is
            conditioned on.
        method : {"auto", "direct"}
            ``auto``: the compiled kernel of :mod:`._igar_kernel`; ``direct``: numpy (the
            log-space IG CDF and survival function of :mod:`.thresholds`).

        Returns
        -------
        ndarray, shape theta.shape[:-1] (or (..., len(data) - order)); -inf off the support.
        """
        if method not in ("auto", "direct"):
            raise BadInput(f"method={method!r}; choose 'auto' or 'direct'")
        prep = self._prepare(data)
        X = prep.X
        arr = self.as_theta(theta)
        flat = arr.reshape(-1, self.ndim)
        ok = self._admissible(flat)
        rows = flat[ok]
        if method == "auto":
            terms = igar_terms(prep.r, X, rows[:, 0], rows[:, 1:-1], rows[:, -1], prep.half)
        else:
            terms = self._terms(rows, prep, X)
        return assemble(terms, ok, prep, arr.shape[:-1], pointwise)

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """u_k = F_k(RR_k) of the modelled intervals (randomised within the bin under
        ``censored``), shape (..., M)."""
        prep = self._prepare(data)
        X = prep.X
        arr = self.as_theta(theta)
        flat = arr.reshape(-1, self.ndim)
        if not self.support(flat, data).all():
            raise BadInput("pit: theta row(s) outside the support (kappa, stability, mu_k > 0)")
        mu = self._mu(flat, X)
        kappa = flat[:, -1:]
        h = prep.half
        lo = np.maximum(prep.r - h, 1e-12)
        u = np.exp(_thresholds.ig_logcdf(lo, mu, kappa))
        if h:
            hi = np.exp(_thresholds.ig_logcdf(prep.r + h, mu, kappa))
            u = u + (hi - u) * as_rng(rng).random(u.shape)
        return u.reshape(*arr.shape[:-1], u.shape[-1])

    # ----------------------------------------------------------------- simulation
    def simulate(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """Simulate ``n`` intervals after ``history`` (default: p intervals at the stationary
        mean theta0 / (1 - sum theta_j)); an RRSeries, or a list for a 2-D theta."""
        from ..records import RRSeries

        if not isinstance(n, (int, np.integer)) or n < 1:
            raise BadInput(f"n={n!r} must be a positive integer")
        arr = self.as_theta(theta)
        if arr.ndim > 2:
            raise BadInput(f"simulate takes theta of shape (ndim,) or (m, ndim), got {arr.shape}")
        flat = np.atleast_2d(arr)
        if not self._admissible(flat).all():
            raise BadInput("simulate: theta row(s) outside the support (kappa, stability)")
        rng = as_rng(rng)
        p = self.order
        B = flat.shape[0]
        buf = np.empty((B, p + n))
        if history is None:
            buf[:, :p] = (flat[:, 0] / (1.0 - flat[:, 1:-1].sum(1)))[:, None]
        else:
            h = np.asarray(getattr(history, "rr", history), dtype=np.float64)
            if h.ndim != 1 or h.size < p or not np.all(np.isfinite(h) & (h > 0)):
                raise BadInput(f"history must be a 1-D array (or RRSeries) of >= {p} positive RR")
            buf[:, :p] = h[-p:]
        for k in range(n):
            mu = flat[:, 0] + np.einsum(
                "bj,bj->b", flat[:, 1:-1], buf[:, p + k - np.arange(1, p + 1)]
            )
            if np.any(mu <= 0):
                raise BadInput("simulated mean mu_k <= 0: the parameters are not physical")
            buf[:, p + k] = rng.wald(mu, flat[:, -1])
        out = buf[:, p:]
        if resolution is not None:
            from ..simulate import round_to_samples

            out = round_to_samples(out, resolution)
        meta = {"simulated": self.config()}
        series = [RRSeries.from_rr(x, resolution=resolution, meta=meta) for x in out]
        return series[0] if arr.ndim == 1 else series

    def start_candidates(self, x, data, rng):
        """Starts around the least-squares AR(p) fit of the modelled intervals, with kappa
        from the residual variance (Var RR = mu^3 / kappa)."""
        prep = self._prepare(data)
        X = prep.X
        design = np.column_stack([np.ones(prep.r.size), X])
        coef, *_ = np.linalg.lstsq(design, prep.r, rcond=None)
        resid = prep.r - design @ coef
        kappa = np.mean(prep.r) ** 3 / max(np.var(resid), 1e-12)
        x = np.array(x, dtype=np.float64, copy=True)
        n = x.shape[0]
        x[:, :-1] = coef[None, :] + rng.normal(0, 0.02, size=(n, coef.size))
        x[:, -1] = kappa * np.exp(rng.normal(0, 0.3, size=n))
        return x

    def derived(self, theta) -> dict[str, np.ndarray]:
        """The stationary mean RR theta0 / (1 - sum theta_j) (s)."""
        arr = self.as_theta(theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = arr[..., 0] / (1.0 - arr[..., 1:-1].sum(-1))
        return {"mean_rr": np.where(self._admissible(arr), mean, np.nan)}
