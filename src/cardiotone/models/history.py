"""The race with history: Eq. 16 for every interval, moved by the intervals before it.

MODELS.md, "Beyond the paper". For interval k, with x_j = RR_{k-j} - c (j = 1..p, c =
``center``)::

    thresholds   T_i,k = T_i + s_k,   s_k = sum_j a_j x_j                (one common shift)
    rates        lam_sym,k = lam_sym exp(sum_j b_sym,j x_j),  lam_int,k = lam_int,
                 lam_vag,k = lam_vag exp(sum_j b_vag,j x_j)              (``rate_feedback``)
    RR_k | past  ~ the Case I law with T_i,k and lam_i,k

With inverse-Gaussian thresholds the shift moves the whole threshold time: RR_k - s_k has the
Case I law with IG(T_i, kappa_i) thresholds (so the shape of the threshold law does not change
with the shift, and the exact tilting kernels of :mod:`.thresholds` apply at RR_k - s_k).

With Gaussian thresholds (``thresholds="gaussian"``) the node's threshold is jittered beat to
beat: T_i,k = T_i + s_k + e_k with e_k ~ N(0, jitter^2), one e_k whichever channel wins (the
jitter belongs to the node, not to a nerve; only the winner's threshold enters RR_k, so a
per-channel jitter of equal sd would give the same law). RR_k - s_k is then a mixture over the
channels (weights P_i) of T_i + Exp(Lam) + N(0, jitter^2), the exponentially modified Gaussian
of :mod:`.thresholds`, in closed form; jitter -> 0 gives Eq. 16. Why this structure: the
fixed-threshold law rises in three steps at the shifted thresholds, and real conditional RR
rise smoothly (analyses/10: the fixed model's KS distance stays outside its band while its
ACF is inside). An AR(2) residual of the cohort windows is fitted within the KS band by
exponential-plus-Gaussian noise, with a mean wait of 4-13 ms that its skewness identifies
(README, "Model adequacy").

The b's are the small-signal (log-linear) form of the paper's baroreflex sigmoids: a
baroreflex sympathetic limb has b_sym > 0 (S rises with the sensed RR), a vagal limb
b_vag < 0. The first p intervals, and any whose p predecessors are cut by a cleaning gap
(``RRSeries.contiguous`` False), are conditioned on (:meth:`HistoryRates.modelled`).

Support of the Gaussian jitter: 0 < jitter < T_sym / 6, so that a threshold below 0 has
probability < Phi(-6) = 1e-9 (the closed forms integrate the threshold over the whole line).

Stationarity rule (support): the shift filter must be stable, every root of
z^p - a_1 z^(p-1) - ... - a_p inside the unit circle (spectral radius of the companion matrix
< 1). Without rate feedback x_k then follows a stable AR(p) driven by iid race noise, so
simulated RR stay bounded. Rate feedback cannot make them explode: lam_int > 0 is required with
it, which bounds every interval's mean wait by 1/lam_int, and the thresholds' shift is the
stable filter.

Likelihoods: ``censored`` (each RR known to its sampling bin, log(F_k(r + d/2) - F_k(r - d/2)),
the default), ``density``, or ``rounded``: the exact likelihood of beat times rounded to their
samples (:mod:`._rounded`; neighbouring intervals share the rounding offset of their common
beat, so their errors are triangular and negatively correlated). Under ``rounded`` the history
x_j is the recorded intervals, as under the other likelihoods: the model is the law of the
exact interval given the recorded past, and the forward recursion over each beat's offset
restarts, with a uniform offset, at the first modelled interval of every run (after the
conditioning intervals and after each cleaning gap); :mod:`._history_rounded` holds it. Each
interval's 2 cells - 1 fine bins come from the same kernels as ``censored``, so a ``rounded``
evaluation costs about 2 cells - 1 censored ones plus the recursion (cells^2 per interval and
row). The compiled kernels are used where they exist: without rate feedback those of
:mod:`._kernels` (the region lookup for fixed thresholds, ``history_ig`` for inverse-Gaussian
ones), and ``history_gauss`` for Gaussian ones, with rate feedback too; everything else is
evaluated per interval with the kernels of :mod:`._eq16` / :mod:`.thresholds`
(``method="direct"`` forces that route).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .._validate import as_rng
from ..errors import BadInput
from . import _eq16, _gauss_kernel, _history_rounded, _kernels, _rounded
from . import thresholds as _thresholds
from .base import Model
from .conditioning import _Prepared, assemble, check_history_data, prepare_history, stationary

__all__ = ["MAX_ORDER", "HistoryRates"]

MAX_ORDER = 30
CHANNELS = ("sym", "int", "vag")
THRESHOLDS = ("fixed", "inverse_gaussian", "gaussian")
LIKELIHOODS = ("censored", "density", "rounded")
_CHUNK = 1 << 22  # elements of the largest (rows x intervals [x channels x nodes]) temporary


class HistoryRates(Model):
    """The race model with history (MODELS.md, "Beyond the paper").

    Parameters
    ----------
    order : int
        p, the number of past intervals the thresholds (and rates) depend on; 1..30.
        The defaults (order 8, Gaussian thresholds) are the configuration the cohort study
        (``analyses/10_model_adequacy.py``) finds best: Gaussian thresholds lead fixed ones by
        PSIS-LOO wherever both were fitted and are inside the KS band on every window (fixed:
        2 of 7); order 8 leads order 4 by LOO on every window where both were fitted, and
        order 4 leads order 2 on 10 of 11. Order 8 is the least order whose least-squares
        residuals are white on all 83 windows (order 4: 80, order 2: 53; RESULTS.md).
    center : float, optional
        c (s), subtracted from the past intervals. None: the mean RR of the data the model is
        fitted to (``cardiotone.fit`` binds it through :meth:`bind`, so it is recorded in the
        model's configuration and in every saved fit).
    thresholds : {"fixed", "inverse_gaussian", "gaussian"}
        Fixed threshold times, inverse-Gaussian ones (means ``T_*``, shapes ``kappa_*``), or
        Gaussian ones (means ``T_*``, one common sd ``jitter``).
    likelihood : {"censored", "density", "rounded"}
        ``censored`` and ``rounded`` fall back to ``density`` (with a warning) when the data's
        resolution is unknown.
    rate_feedback : bool
        Let the sympathetic and vagal rates depend log-linearly on the past intervals.
    cells : int
        Offset cells per sample of the ``rounded`` recursion (its discretisation; error
        O(1/cells^2), see :mod:`._rounded`). Ignored by the other likelihoods.

    Notes
    -----
    Parameters, in ``param_names`` order: ``lam_sym, lam_int, lam_vag`` (1/s), ``T_sym, T_int,
    T_vag`` (s), ``a_1..a_p`` (dimensionless), then ``b_sym_1..b_sym_p, b_vag_1..b_vag_p``
    (1/s) with rate feedback, then ``kappa_sym, kappa_int, kappa_vag`` (s) for IG thresholds
    or ``jitter`` (s) for Gaussian ones.
    Support: rates >= 0 with a positive sum (lam_int > 0 with rate feedback), 0 < T_sym <
    T_int < T_vag, a stable shift filter (:func:`stationary`), shapes > 0, 0 < jitter <
    T_sym / 6; with data and fixed
    thresholds also T_sym + s_k below every modelled interval (its bin's upper edge when
    censored, the longest exact interval of the recursion, r + d (1 - 1/(2 cells)), when
    rounded).
    """

    def __init__(
        self,
        order: int = 8,
        center: float | None = None,
        thresholds: str = "gaussian",
        likelihood: str = "censored",
        rate_feedback: bool = False,
        *,
        cells: int = _rounded.CELLS,
    ):
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise BadInput(f"order={order!r} must be an integer from 1 to {MAX_ORDER}")
        if not 1 <= order <= MAX_ORDER:
            raise BadInput(f"order={order} must be from 1 to {MAX_ORDER}")
        if center is not None:
            center = float(center)
            if not (np.isfinite(center) and center > 0):
                raise BadInput(f"center={center!r} must be a positive RR in seconds (or None)")
        if thresholds not in THRESHOLDS:
            raise BadInput(
                f"thresholds={thresholds!r}; use 'fixed', 'inverse_gaussian' or 'gaussian'"
            )
        if likelihood not in LIKELIHOODS:
            raise BadInput(f"likelihood={likelihood!r}; use 'censored', 'density' or 'rounded'")
        self.order = int(order)
        self.center = center
        self.thresholds = thresholds
        self.likelihood = likelihood
        self.rate_feedback = bool(rate_feedback)
        self.cells = _rounded._check_cells(cells)
        short = {"fixed": "fixed", "inverse_gaussian": "ig", "gaussian": "gauss"}[thresholds]
        self.name = f"history{order}_{short}" + ("_rf" if rate_feedback else "")
        self.name += "_rounded" if likelihood == "rounded" else ""
        p = self.order
        names = [f"lam_{c}" for c in CHANNELS] + [f"T_{c}" for c in CHANNELS]
        names += [f"a_{j}" for j in range(1, p + 1)]
        if self.rate_feedback:
            names += [f"b_sym_{j}" for j in range(1, p + 1)]
            names += [f"b_vag_{j}" for j in range(1, p + 1)]
        if thresholds == "inverse_gaussian":
            names += [f"kappa_{c}" for c in CHANNELS]
        if thresholds == "gaussian":
            names.append("jitter")
        self.param_names = tuple(names)
        self._cache = None
        self._fine_cache = None

    @property
    def n_conditioning(self) -> int:
        return self.order

    def config(self) -> dict[str, Any]:
        out = {
            "name": self.name,
            "order": self.order,
            "center": self.center,
            "thresholds": self.thresholds,
            "likelihood": self.likelihood,
            "rate_feedback": self.rate_feedback,
        }
        if self.likelihood == "rounded":
            out["cells"] = self.cells
        return out

    def describe(self) -> str:
        """One line saying which configuration this is (for reports)."""
        thr = {"fixed": "fixed", "inverse_gaussian": "inverse-Gaussian", "gaussian": "jittered"}[
            self.thresholds
        ]
        fb = ", log-linear rate feedback" if self.rate_feedback else ", constant rates"
        c = "the data's mean RR" if self.center is None else f"{self.center:.4f} s"
        lik = self.likelihood + (f" ({self.cells} cells)" if self.likelihood == "rounded" else "")
        return (
            f"race with history: order {self.order}, {thr} thresholds shifted by an AR filter "
            f"of the past intervals{fb}, center {c}, {lik} likelihood"
        )

    def bind(self, data) -> HistoryRates:
        """This model with ``center`` set to the mean RR of ``data`` when it is None."""
        if self.center is not None:
            return self
        self.check_data(data)
        cfg = {k: v for k, v in self.config().items() if k != "name"}
        return HistoryRates(**(cfg | {"center": float(np.mean(data.rr))}))

    def default_priors(self) -> dict[str, Any]:
        """With Gaussian thresholds the rates are log-uniform on [0.01, 1000] /s instead of
        [0.01, 50]: the jitter carries the spread that a fixed threshold leaves to the
        exponential wait, and the cohort windows' waits are 4-13 ms (Lam up to ~250 /s), past
        the 50 /s per channel that bounds a fixed-threshold race. 1000 /s is a 1 ms wait,
        an eighth of the 7.8 ms resolution of 128 Hz annotations: faster channels cannot be
        told apart from an instant one."""
        if self.thresholds != "gaussian":
            return {}
        import scipy.stats

        return {f"lam_{c}": scipy.stats.loguniform(0.01, 1000.0) for c in CHANNELS}

    # ----------------------------------------------------------------- parameters
    def _split(self, arr):
        """lam, T (B, 3), a (B, p), b_sym, b_vag (B, p) or None, and the threshold laws'
        shapes (B, 3) or None: kappa_i (IG), or the jitter repeated for the three channels
        (Gaussian)."""
        p = self.order
        a = arr[..., 6 : 6 + p]
        k = 6 + p
        bs = bv = shape = None
        if self.rate_feedback:
            bs, bv = arr[..., k : k + p], arr[..., k + p : k + 2 * p]
            k += 2 * p
        if self.thresholds == "inverse_gaussian":
            shape = arr[..., k : k + 3]
        elif self.thresholds == "gaussian":
            shape = np.repeat(arr[..., k : k + 1], 3, axis=-1)
        return arr[..., 0:3], arr[..., 3:6], a, bs, bv, shape

    def _admissible(self, arr: np.ndarray) -> np.ndarray:
        lam, T, a, _, _, kappa = self._split(arr)
        ok = np.isfinite(arr).all(-1)
        ok &= (lam.min(-1) >= 0) & (lam.max(-1) > 0)
        if self.rate_feedback:
            ok &= lam[..., 1] > 0
        ok &= (T[..., 0] > 0) & (T[..., 1] > T[..., 0]) & (T[..., 2] > T[..., 1])
        if kappa is not None:
            ok &= kappa.min(-1) > 0
        if self.thresholds == "gaussian":
            ok &= 6.0 * kappa[..., 0] < T[..., 0]
        ok &= stationary(np.where(ok[..., None], a, 0.0))
        return ok

    def support(self, theta, data=None) -> np.ndarray:
        """True for admissible theta rows; with ``data`` and fixed thresholds, also where the
        shifted first threshold lies below every modelled interval (its bin's upper edge when
        censored), so the likelihood is positive."""
        arr = self.as_theta(theta)
        ok = self._admissible(arr)
        if data is None or self.thresholds != "fixed":
            return ok
        prep = self._prepare(data)
        reach = prep.half  # how far above r the longest interval of the likelihood reaches
        if prep.kind == "rounded":
            reach = 2.0 * prep.half * (1.0 - 0.5 / self.cells)
        flat, okf = arr.reshape(-1, self.ndim), ok.reshape(-1)
        step = max(1, _CHUNK // max(prep.r.size, 1))
        for i in range(0, flat.shape[0], step):
            rows = flat[i : i + step]
            s = rows[:, 6 : 6 + self.order] @ prep.X.T
            okf[i : i + step] &= np.min(prep.r + reach - s, axis=1) > rows[:, 3]
        return okf.reshape(ok.shape)

    # ----------------------------------------------------------------- data
    def _center(self, data) -> float:
        return self.center if self.center is not None else float(np.mean(data.rr))

    def check_data(self, data) -> None:
        check_history_data(self, data)

    def _prepare(self, data) -> _Prepared:
        if self._cache is not None and self._cache[0] is data:
            return self._cache[1]
        self.check_data(data)
        rounded = self.likelihood == "rounded"
        lik = "censored" if rounded else self.likelihood  # the resolution check and fallback
        prep = prepare_history(data, self.order, lik, self.name)
        kind = "rounded" if rounded and prep.kind == "censored" else prep.kind
        prep = replace(prep, kind=kind, X=np.ascontiguousarray(prep.X - self._center(data)))
        self._cache = (data, prep)
        return prep

    def modelled(self, data) -> np.ndarray:
        """Mask over the ``len(data) - order`` pointwise entries: True where the interval's p
        predecessors are in the data (not cut by a cleaning gap)."""
        prep = self._prepare(data)
        mask = np.zeros(prep.n_out, dtype=bool)
        mask[prep.cols] = True
        return mask

    # ----------------------------------------------------------------- the conditional laws
    def _per_interval(self, rows, X):
        """Shift s (B, M) and rates (B, 3) or, with rate feedback, (B, M, 3)."""
        lam, T, a, bs, bv, kappa = self._split(rows)
        s = a @ X.T
        if not self.rate_feedback:
            return s, lam, T, kappa
        with np.errstate(over="ignore"):
            lam_k = np.stack(
                [
                    lam[:, 0:1] * np.exp(bs @ X.T),
                    np.broadcast_to(lam[:, 1:2], s.shape),
                    lam[:, 2:3] * np.exp(bv @ X.T),
                ],
                axis=-1,
            )
        return s, lam_k, T, kappa

    def _terms(self, rows, prep: _Prepared, method: str) -> np.ndarray:
        """log-likelihood terms (B, M) of the modelled intervals for admissible rows."""
        if prep.kind == "rounded":
            return _history_rounded.terms(self, rows, prep, method)
        if not self.rate_feedback and self.thresholds == "fixed" and method != "direct":
            lam, T, a = rows[:, 0:3], rows[:, 3:6], rows[:, 6 : 6 + self.order]
            return _kernels.history_eq16(prep.r, prep.X, a, lam, T, prep.half)
        if not self.rate_feedback and self.thresholds == "inverse_gaussian" and method != "direct":
            lam, T, a, _, _, kappa = self._split(rows)
            return _kernels.history_ig(prep.r, prep.X, a, lam, T, kappa, prep.half)
        if self.thresholds == "gaussian" and method != "direct":
            lam, T, a, bs, bv, shape = self._split(rows)
            return _gauss_kernel.history_gauss(
                prep.r, prep.X, a, lam, T, shape[:, 0], prep.half, bs=bs, bv=bv
            )
        B, M = rows.shape[0], prep.r.size
        out = np.empty((B, M))
        per = 3 * (_thresholds.N_QUAD if self.thresholds == "inverse_gaussian" else 1)
        step = max(1, _CHUNK // max(1, B * per))
        density = prep.kind == "density"
        for i in range(0, M, step):
            X, r = prep.X[i : i + step], prep.r[i : i + step]
            s, lam, T, kappa = self._per_interval(rows, X)
            lo = (r if density else np.maximum(r - prep.half, 0.0)) - s
            hi = r + prep.half - s
            lam_b = lam if lam.ndim == 3 else lam[:, None, :]
            with np.errstate(over="ignore", invalid="ignore"):
                finite = np.isfinite(lam_b.sum(-1))
                args = (np.where(finite[..., None], lam_b, 1.0), T[:, None, :])
                if kappa is None:
                    val = _eq16.logpdf(lo, *args) if density else _eq16.log_bin_prob(lo, hi, *args)
                else:
                    kw = {"kind": self.thresholds}
                    args = (*args, kappa[:, None, :])
                    val = (
                        _thresholds.logpdf(lo, *args, **kw)
                        if density
                        else _thresholds.log_bin_prob(lo, hi, *args, **kw)
                    )
            out[:, i : i + step] = np.where(finite, val, -np.inf)
        return out

    def _rows(self, theta):
        arr = self.as_theta(theta)
        flat = arr.reshape(-1, self.ndim)
        ok = self._admissible(flat)
        return arr.shape[:-1], flat, ok

    def log_likelihood(
        self, theta, data, *, pointwise: bool = False, method: str = "auto"
    ) -> np.ndarray:
        """Conditional log-likelihood of the modelled intervals given their histories.

        Parameters
        ----------
        theta : array_like (..., ndim) or dict
        data : RRSeries
        pointwise : bool
            Per-interval terms, shape (..., len(data) - order), 0 where an interval is
            conditioned on (:meth:`modelled`).
        method : {"auto", "direct"}
            ``auto``: the compiled kernels (without rate feedback, the region-lookup kernel
            of ``_kernels`` for fixed thresholds and ``history_ig`` for inverse-Gaussian
            ones; ``history_gauss`` for Gaussian ones, with rate feedback or without);
            ``direct``: the per-interval numpy kernels of ``_eq16`` / ``thresholds``.

        Returns
        -------
        ndarray, shape theta.shape[:-1] (or (..., len(data) - order)); -inf off the support.
        """
        if method not in ("auto", "direct"):
            raise BadInput(f"method={method!r}; choose 'auto' or 'direct'")
        prep = self._prepare(data)
        batch, flat, ok = self._rows(theta)
        rows = flat[ok]
        terms = self._terms(rows, prep, method) if rows.shape[0] else np.empty((0, prep.r.size))
        return assemble(terms, ok, prep, batch, pointwise)

    def pit_parts(self, theta, data) -> tuple[np.ndarray, np.ndarray]:
        """F_k at the lower edge of each modelled interval's bin and the bin's mass, each of
        shape (..., M): the randomised PIT is ``lower + V * mass`` (:meth:`pit`). Without a
        known resolution (density) ``lower`` is F_k(RR_k) and ``mass`` 0. The mixture of such
        parts over rows with one V is the PIT of the mixture (``cardiotone.track``)."""
        prep = self._prepare(data)
        batch, flat, ok = self._rows(theta)
        if not ok.all():
            raise BadInput(f"pit: theta row(s) {np.flatnonzero(~ok).tolist()} outside support")
        if prep.kind == "rounded":
            lower, mass = _history_rounded.pit_parts(self, flat, prep)
        else:
            lower, mass = self._parts(flat, prep)
        shape = (*batch, lower.shape[-1])
        return lower.reshape(shape), mass.reshape(shape)

    def _parts(self, flat, prep: _Prepared):
        """F_k at each interval's bin's lower edge and the bin's mass (B, M), for admissible
        rows (censored or density)."""
        h = prep.half
        lo_r = np.maximum(prep.r - h, 0.0)
        if not self.rate_feedback and self.thresholds == "fixed":
            lam, T, a = flat[:, 0:3], flat[:, 3:6], flat[:, 6 : 6 + self.order]
            lower = _kernels.history_eq16_cdf(lo_r, prep.X, a, lam, T)
            mass = np.exp(self._terms(flat, prep, "auto")) if h else np.zeros_like(lower)
        elif self.thresholds == "gaussian":
            lam, T, a, bs, bv, shape = self._split(flat)
            lower, mass = _gauss_kernel.history_gauss_parts(
                prep.r, prep.X, a, lam, T, shape[:, 0], h, bs=bs, bv=bv
            )
        else:
            s, lam, T, kappa = self._per_interval(flat, prep.X)
            lam_b = lam if lam.ndim == 3 else lam[:, None, :]
            args = (lam_b, T[:, None, :])
            kw = {}
            if kappa is None:
                cdf, bin_prob = _eq16.cdf, _eq16.log_bin_prob
            else:
                args, kw = (*args, kappa[:, None, :]), {"kind": self.thresholds}
                cdf, bin_prob = _thresholds.cdf, _thresholds.log_bin_prob
            lower = cdf(lo_r - s, *args, **kw)
            mass = np.exp(bin_prob(lo_r - s, prep.r + h - s, *args, **kw)) if h else 0 * lower
        return lower, mass

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """u_k = F_k(RR_k | history) of the modelled intervals, shape (..., M); under
        ``censored`` the randomised PIT F_k(r - d/2) + V (F_k(r + d/2) - F_k(r - d/2)); under
        ``rounded`` that of the recorded sample index given the recorded beats before it
        (:func:`._history_rounded.pit_parts`)."""
        lower, mass = self.pit_parts(theta, data)
        if not mass.any():
            return lower
        return lower + mass * as_rng(rng).random(lower.shape)

    # ----------------------------------------------------------------- simulation
    def simulate(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """Simulate ``n`` RR intervals after ``history``.

        Parameters
        ----------
        theta : array_like (ndim,) or (m, ndim), or dict
        n : int
        rng : None, int or Generator
        history : RR array or RRSeries, optional
            Intervals to continue from (the last ``order`` are used). Without it the run starts
            from ``order`` intervals equal to ``center``; discard a burn-in if stationarity
            matters.
        resolution : float, optional
            Round the beat times to multiples of it (as sample-index annotations are); the
            model's history uses the exact intervals.

        Returns
        -------
        RRSeries for one theta row; a list of RRSeries for a 2-D theta (as ConstantRates).
        """
        from ..records import RRSeries

        arr = self.as_theta(theta)
        if arr.ndim > 2:
            raise BadInput(f"simulate takes theta of shape (ndim,) or (m, ndim), got {arr.shape}")
        rr = self.simulate_array(arr, n, rng=rng, history=history, resolution=resolution)
        meta = {"simulated": self.config()}
        if rr.ndim == 1:
            return RRSeries.from_rr(rr, resolution=resolution, meta=meta)
        return [RRSeries.from_rr(x, resolution=resolution, meta=meta) for x in rr]

    def simulate_array(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """As :meth:`simulate`, for any batch of theta rows, returning an array (..., n)."""
        from ..simulate import round_to_samples, simulate_beats

        if not isinstance(n, (int, np.integer)) or n < 1:
            raise BadInput(f"n={n!r} must be a positive integer")
        if self.center is None:
            raise BadInput(
                f"{self.name} has no center to simulate with: give center= or use a model "
                "bound to data (fitted models are; see HistoryRates.bind)"
            )
        batch, flat, ok = self._rows(theta)
        unstable = ~stationary(flat[:, 6 : 6 + self.order])
        if unstable.any():
            raise BadInput(
                f"simulate: the shift filter a = {flat[unstable][0, 6 : 6 + self.order].tolist()}"
                " is outside the stationary region (a root of z^p - sum_j a_j z^(p-j) on or "
                "outside the unit circle): simulated RR would explode"
            )
        if not ok.all():
            raise BadInput(
                f"simulate: theta row(s) {np.flatnonzero(~ok).tolist()} are outside the support"
            )
        rng = as_rng(rng)
        p = self.order
        if history is None:
            hist = np.full(p, self.center)
        else:
            hist = np.asarray(getattr(history, "rr", history), dtype=np.float64)
            if hist.ndim != 1 or hist.size < p or not np.all(np.isfinite(hist) & (hist > 0)):
                raise BadInput(f"history must be a 1-D array (or RRSeries) of >= {p} positive RR")
            hist = hist[-p:]
        lam, T, _, _, _, kappa = self._split(flat)
        B = flat.shape[0]
        buf = np.empty((B, p + n))
        buf[:, :p] = hist
        kind = self.thresholds
        for k in range(n):
            X = buf[:, p + k - np.arange(1, p + 1)] - self.center
            s, lam_k = self._one_interval(flat, X)
            draw = simulate_beats(lam_k, T, 1, thresholds=kind, shape=kappa, rng=rng)
            buf[:, p + k] = draw.rr[:, 0] + s  # the whole threshold time shifted by s_k
        out = buf[:, p:]
        if np.any(out <= 0):
            raise BadInput(
                "simulated RR <= 0: the shift filter drove the thresholds below zero; "
                "the parameters are outside the range where the model is physical"
            )
        if resolution is not None:
            out = round_to_samples(out, resolution)
        return out.reshape(*batch, n)

    def _one_interval(self, rows, X):
        """Shift (B,) and rates (B, 3) of one interval per row, given its history X (B, p)."""
        lam, _, a, bs, bv, _ = self._split(rows)
        s = np.einsum("bj,bj->b", a, X)
        if not self.rate_feedback:
            return s, lam
        with np.errstate(over="ignore"):
            gain_s = np.exp(np.einsum("bj,bj->b", bs, X))
            gain_v = np.exp(np.einsum("bj,bj->b", bv, X))
        return s, lam * np.stack([gain_s, np.ones_like(s), gain_v], axis=-1)

    # ----------------------------------------------------------------- start and derived
    def start_candidates(self, x: np.ndarray, data, rng: np.random.Generator) -> np.ndarray:
        """Data-informed starts: the shift filter near the least-squares AR(p) fit of the
        modelled intervals (scaled by a random factor 0.5-1.1, other filter terms 0), then
        the thresholds placed as :meth:`Model.start_candidates` does, on RR_k - s_k. With
        Gaussian thresholds the jitter starts at 0.3-0.9 times the sd of RR_k - s_k and
        T_sym up to two jitters below its 10th percentile (no threshold bounds the data
        there)."""
        prep = self._prepare(data)
        p = self.order
        x = np.array(x, dtype=np.float64, copy=True)
        design = np.column_stack([np.ones(prep.r.size), prep.X])
        coef = np.linalg.lstsq(design, prep.r, rcond=None)[0][1:]
        if not stationary(coef):
            coef = coef * 0.9 / max(np.sum(np.abs(coef)), 1e-12)
        n = x.shape[0]
        a = coef[None, :] * rng.uniform(0.5, 1.1, size=(n, 1))
        x[:, 6 : 6 + p] = a
        if self.rate_feedback:
            x[:, 6 + p : 6 + 3 * p] = rng.normal(0.0, 1.0, size=(n, 2 * p))
        resid = prep.r[None, :] - a @ prep.X.T  # (n, M)
        hi = np.quantile(resid, 0.995, axis=1)
        if self.thresholds == "gaussian":
            jitter = resid.std(axis=1) * rng.uniform(0.3, 0.9, n)
            x[:, self.param_names.index("jitter")] = jitter
            t_sym = np.quantile(resid, 0.1, axis=1) - 2.0 * jitter * rng.random(n)
            hi = np.quantile(resid, 0.9, axis=1)
        else:
            lo = resid.min(axis=1)
            t_sym = lo - 0.08 * rng.random(n) * np.abs(lo)
        x[:, 3] = t_sym
        u = np.sort(rng.random((n, 2)), axis=1)
        x[:, 4] = t_sym + u[:, 0] * (hi - t_sym)
        x[:, 5] = t_sym + u[:, 1] * (hi - t_sym)
        return x

    def derived(self, theta) -> dict[str, np.ndarray]:
        """P_sym, P_int, P_vag = lambda_i / Lam [21] at x = 0 (RR history at the center), the
        mean wait 1 / Lam (s) and the filter's sum a_1 + ... + a_p (its gain at zero
        frequency: the threshold shift per second of a sustained RR change)."""
        arr = self.as_theta(theta)
        lam, _, a, _, _, _ = self._split(arr)
        ok = self._admissible(arr)
        with np.errstate(divide="ignore", invalid="ignore"):
            Lam = lam.sum(-1)
            out = {
                f"P_{c}": np.where(ok, lam[..., j] / Lam, np.nan) for j, c in enumerate(CHANNELS)
            }
            out["mean_wait"] = np.where(ok, 1.0 / Lam, np.nan)
        out["a_sum"] = np.where(ok, a.sum(-1), np.nan)
        return out
