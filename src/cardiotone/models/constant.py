"""Case I of the paper: constant tones, RR intervals iid with law [16].

After every beat three channels race (sympathetic, intrinsic, vagal); the first spike wins and
the beat follows after that channel's threshold time. With fixed thresholds the RR law is Eq. 16
(kernels in :mod:`._eq16`); with inverse-Gaussian or Pareto threshold times it is the mixture in
:mod:`.thresholds`.

Likelihoods (see MODELS.md, "Measurement resolution"):

- ``density``: each RR an exact point, log L = sum_k log p(RR_k)                       [16]
- ``censored``: each RR known only to its sampling bin,
  log L = sum_k log(F(RR_k + d/2) - F(RR_k - d/2)), d = ``data.resolution``.
- ``rounded``: the exact likelihood of beat times rounded to their samples, where neighbouring
  intervals share the unknown offset of their common beat (MODELS.md, "Rounded beat times"):
  the forward recursion of :mod:`._rounded` over each beat's offset inside its sample, with
  the transitions computed once per distinct RR value.

Fast paths (chosen by ``method="auto"``) are vectorised over theta rows: Eq. 16 through the
sufficient statistics of [26] (one sort, then a binary search per theta); every other case on
the distinct RR values with their counts. ``method="direct"`` evaluates per interval.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_rng
from ..errors import BadInput
from . import _eq16, _rounded, thresholds
from .base import Model

__all__ = ["ConstantRates", "LikelihoodChoice"]

CHANNELS = ("sym", "int", "vag")
THRESHOLDS = ("fixed", "inverse_gaussian", "pareto")
LIKELIHOODS = ("censored", "density", "rounded")
_SHAPE_NAME = {"inverse_gaussian": "kappa", "pareto": "alpha"}
_CHUNK = 1 << 21  # elements of the largest temporary in a direct/distinct-value evaluation


@dataclass(frozen=True)
class LikelihoodChoice:
    """The likelihood actually used for a data set, and why (for provenance)."""

    likelihood: str
    reason: str


@dataclass(frozen=True, eq=False)
class _Prepared:
    """Per-data precomputation shared by every theta row (cached per RRSeries object)."""

    rr: np.ndarray  # as given, shape (N,)
    rr_sorted: np.ndarray
    total: float  # sum RR
    rmin: float
    values: np.ndarray  # distinct RR values, ascending
    counts: np.ndarray  # their multiplicities (float64, for matmul)
    inverse: np.ndarray  # rr == values[inverse]
    resolution: float | None
    restart: np.ndarray  # True where an interval starts after a gap (and the first)


_PREPARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _prepare(data) -> _Prepared:
    """Sort, sum and count the distinct values of ``data.rr`` once per data object.

    RRSeries is immutable (its arrays are read-only), so the cache keyed by the object is safe.
    """
    prep = _PREPARED.get(data)
    if prep is None:
        rr = data.rr
        values, inverse, counts = np.unique(rr, return_inverse=True, return_counts=True)
        prep = _Prepared(
            rr=rr,
            rr_sorted=np.sort(rr),
            total=float(rr.sum()),
            rmin=float(rr.min()),
            values=values,
            counts=counts.astype(np.float64),
            inverse=inverse,
            resolution=data.resolution,
            restart=~data.contiguous,
        )
        _PREPARED[data] = prep
    return prep


class ConstantRates(Model):
    """Case I: constant rates lambda_i, iid RR intervals [4]-[16].

    Parameters
    ----------
    thresholds : {"fixed", "inverse_gaussian", "pareto"}
        Threshold times T_i: fixed [10-12]; inverse Gaussian with means ``T_*`` and shapes
        ``kappa_*``; Pareto with scales ``T_*`` and shapes ``alpha_*`` (MODELS.md, "Random
        threshold times").
    likelihood : {"censored", "density", "rounded"}
        ``censored`` uses each RR's sampling bin of width ``data.resolution``; ``rounded`` the
        exact likelihood of the beat times rounded to their samples (:mod:`._rounded`). Both
        fall back to ``density`` (Eq. 16) when the resolution is unknown;
        :meth:`likelihood_for` says which one is used for a data set and why.
    cells : int
        Offset cells per sample of the ``rounded`` recursion (its discretisation; error
        O(1/cells^2), see :mod:`._rounded`). Ignored by the other likelihoods.

    Notes
    -----
    Parameters, in ``param_names`` order: ``lam_sym, lam_int, lam_vag`` (1/s), ``T_sym, T_int,
    T_vag`` (s), then ``kappa_*`` (s) or ``alpha_*`` (dimensionless) for random thresholds.
    Support: every rate >= 0 with Lam = sum > 0 (a rate of exactly 0 is denervation),
    0 < T_sym < T_int < T_vag, shapes > 0, all finite; with data, also T_sym <= min RR (fixed
    thresholds, ``density``), T_sym < min RR (Pareto, ``density``), T_sym < min RR + d/2
    (``censored``) or T_sym < min RR + d (1 - 1 / (2 cells)) (``rounded``: the longest
    exact interval the discretised recursion reaches): below these the likelihood is 0. Off
    the support the log-likelihood is -inf, never an exception; a malformed theta (shape,
    NaN) raises BadInput naming the parameter.

    ``log_likelihood`` caches the sorted data and its distinct values per RRSeries object
    (RRSeries is immutable), so repeated calls (MCMC) do not redo them.
    """

    def __init__(
        self,
        thresholds: str = "fixed",
        likelihood: str = "censored",
        *,
        cells: int = _rounded.CELLS,
    ):
        if thresholds not in THRESHOLDS:
            raise BadInput(f"thresholds={thresholds!r}; choose one of {THRESHOLDS}")
        if likelihood not in LIKELIHOODS:
            raise BadInput(f"likelihood={likelihood!r}; choose one of {LIKELIHOODS}")
        self.thresholds = thresholds
        self.likelihood = likelihood
        self.cells = _rounded._check_cells(cells)
        self.name = f"constant_{thresholds}_{likelihood}"
        names = [f"lam_{c}" for c in CHANNELS] + [f"T_{c}" for c in CHANNELS]
        if thresholds != "fixed":
            names += [f"{_SHAPE_NAME[thresholds]}_{c}" for c in CHANNELS]
        self.param_names = tuple(names)

    def config(self) -> dict[str, Any]:
        out = {"name": self.name, "thresholds": self.thresholds, "likelihood": self.likelihood}
        if self.likelihood == "rounded":
            out["cells"] = self.cells
        return out

    # ----------------------------------------------------------------- parameters
    def _split(self, arr: np.ndarray):
        """(lam, T, shape) each (..., 3); shape is None for fixed thresholds."""
        shape = arr[..., 6:9] if self.thresholds != "fixed" else None
        return arr[..., 0:3], arr[..., 3:6], shape

    def _admissible(self, arr: np.ndarray) -> np.ndarray:
        # comparisons only (no arithmetic on inf), so no floating-point warnings can arise
        lam = arr[..., 0:3]
        ok = np.isfinite(arr).all(-1)
        ok &= lam.min(-1) >= 0
        ok &= lam.max(-1) > 0
        ok &= arr[..., 3] > 0
        ok &= arr[..., 4] > arr[..., 3]
        ok &= arr[..., 5] > arr[..., 4]
        if self.thresholds != "fixed":
            ok &= arr[..., 6:9].min(-1) > 0
        return ok

    def _first_threshold_ok(self, T1: np.ndarray, prep: _Prepared, likelihood: str) -> np.ndarray:
        """Where the smallest RR (or its bin) can be reached: T_sym <= min RR for Eq. 16;
        strict for Pareto (its density vanishes at T_sym); T_sym < min RR + d/2 if censored;
        T_sym < min RR + d (1 - 1/(2 cells)) if rounded (the longest exact interval of the
        discretised recursion). Inverse-Gaussian thresholds reach every r > 0."""
        if self.thresholds == "inverse_gaussian":
            return np.ones(T1.shape, dtype=bool)
        if likelihood == "rounded":
            return prep.rmin + prep.resolution * (1.0 - 0.5 / self.cells) > T1
        if likelihood == "censored":
            return prep.rmin + 0.5 * prep.resolution > T1
        if self.thresholds == "pareto":
            return prep.rmin > T1
        return prep.rmin >= T1

    def support(self, theta, data=None) -> np.ndarray:
        """True for theta rows inside the support (with ``data``, also the first-threshold
        condition of the likelihood used for it)."""
        arr = self.as_theta(theta)
        ok = self._admissible(arr)
        if data is not None:
            self.check_data(data)
            prep = _prepare(data)
            ok &= self._first_threshold_ok(arr[..., 3], prep, self.likelihood_for(data).likelihood)
        return ok

    # ----------------------------------------------------------------- the RR law
    def _kernels(self):
        return _eq16 if self.thresholds == "fixed" else thresholds.kernels(self.thresholds)

    def _batch(self, arr):
        lam, T, shape = self._split(arr)
        return (lam, T) if shape is None else (lam, T, shape)

    def _eval(self, fn_name: str, r, theta):
        """Evaluate kernel ``fn_name`` at ``r`` for every theta row (result theta.shape[:-1] +
        r.shape, + (3,) for origin weights), in chunks of r; off-support rows NaN."""
        arr = self.as_theta(theta)
        ok = self._admissible(arr)
        r = np.asarray(r, dtype=np.float64)
        safe = np.where(ok[..., None], arr, self._reference_theta())
        batch = self._batch(safe[..., None, :])
        fn = getattr(self._kernels(), fn_name)
        flat = r.ravel()
        step = self._chunk_size(max(ok.size, 1))
        axis = -2 if fn_name == "origin_weights" else -1
        out = np.concatenate(
            [fn(flat[i : i + step], *batch) for i in range(0, max(flat.size, 1), step)], axis=axis
        )
        out = out.reshape(ok.shape + r.shape + out.shape[ok.ndim + 1 :])
        mask = ok.reshape(ok.shape + (1,) * (out.ndim - ok.ndim))
        return np.where(mask, out, np.nan)

    def _chunk_size(self, n_rows: int) -> int:
        """Values per chunk so that the largest temporary stays near _CHUNK elements."""
        per_value = n_rows * 3 * (1 if self.thresholds == "fixed" else thresholds.N_QUAD)
        return max(1, _CHUNK // per_value)

    def _reference_theta(self) -> np.ndarray:
        """An admissible placeholder row substituted for off-support rows before evaluation."""
        ref = [1.0, 1.0, 1.0, 0.1, 0.2, 0.3]
        if self.thresholds != "fixed":
            ref += [3.0, 3.0, 3.0]
        return np.asarray(ref)

    def pdf(self, r, theta) -> np.ndarray:
        """RR density p(r) [16] (or its random-threshold mixture); shape theta.shape[:-1] +
        r.shape; NaN for theta rows off the support."""
        with np.errstate(over="ignore"):
            return np.exp(self._eval("logpdf", r, theta))

    def cdf(self, r, theta) -> np.ndarray:
        """RR distribution function F(r); shape theta.shape[:-1] + r.shape."""
        return self._eval("cdf", r, theta)

    def logpdf(self, r, theta) -> np.ndarray:
        """log p(r); shape theta.shape[:-1] + r.shape."""
        return self._eval("logpdf", r, theta)

    # ----------------------------------------------------------------- likelihood
    def _likelihood_name(self, resolution) -> str:
        return self.likelihood if resolution is not None else "density"

    def likelihood_for(self, data) -> LikelihoodChoice:
        """Which likelihood is used for ``data`` and why (``censored`` and ``rounded`` need a
        resolution)."""
        if self._likelihood_name(data.resolution) == "density":
            if self.likelihood == "density":
                return LikelihoodChoice("density", "Eq. 16 density, as configured")
            return LikelihoodChoice(
                "density",
                f"data.resolution is unknown, so the {self.likelihood} likelihood falls back to "
                "the Eq. 16 density (give RRSeries.from_rr(..., resolution=) to use it)",
            )
        if self.likelihood == "rounded":
            return LikelihoodChoice(
                "rounded",
                f"beat times rounded to samples of {data.resolution:g} s, forward recursion "
                f"over {self.cells} offset cells per sample",
            )
        return LikelihoodChoice(
            "censored", f"each RR censored to its bin of width {data.resolution:g} s"
        )

    def log_likelihood(
        self, theta, data, *, pointwise: bool = False, method: str = "auto"
    ) -> np.ndarray:
        """Log-likelihood of the RR intervals of ``data`` for every theta row.

        Parameters
        ----------
        theta : array_like (..., ndim) or dict
            Parameters in ``param_names`` order (any leading axes are vectorised over).
        data : RRSeries
        pointwise : bool
            If True, return the per-interval terms, shape (..., N) (for LOO).
        method : {"auto", "fast", "direct"}
            ``auto``/``fast``: Eq. 16 by the sufficient statistics of [26] (O(log N) per theta
            after one sort), otherwise on the distinct values with counts (``rounded``: its
            transitions once per distinct value); ``direct``: one kernel evaluation (or one
            set of transitions) per interval (for tests and benchmarks).

        Returns
        -------
        ndarray, shape theta.shape[:-1] (or (..., N) pointwise); -inf off the support.
        """
        if method not in ("auto", "fast", "direct"):
            raise BadInput(f"method={method!r}; choose 'auto', 'fast' or 'direct'")
        self.check_data(data)
        arr = self.as_theta(theta)
        prep = _prepare(data)
        lik = self._likelihood_name(prep.resolution)
        fast_eq16 = lik == "density" and self.thresholds == "fixed" and method != "direct"
        if fast_eq16 and arr.ndim == 1 and not pointwise:
            return _eq16_sufficient_row(arr, prep)
        batch_shape = arr.shape[:-1]
        flat = arr.reshape(-1, self.ndim)
        ok = self._admissible(flat)
        ok &= self._first_threshold_ok(flat[:, 3], prep, lik)
        every = bool(ok.all())
        rows = flat if every else flat[ok]
        if lik == "rounded":
            vals = self._rounded_terms(rows, prep, distinct=method != "direct")
            vals = vals if pointwise else vals.sum(axis=-1)
        elif method == "direct":
            vals = self._terms(prep.rr, rows, prep, lik, distinct=False)
            vals = vals if pointwise else vals.sum(axis=-1)
        elif pointwise:
            vals = self._terms(prep.values, rows, prep, lik, distinct=True)[:, prep.inverse]
        elif fast_eq16:
            vals = _eq16_sufficient(rows, prep)
        else:
            vals = self._terms(prep.values, rows, prep, lik, distinct=True) @ prep.counts
        if every:
            out = vals
        else:
            out = np.full((flat.shape[0], *vals.shape[1:]), -np.inf)
            out[ok] = vals
        return out.reshape(batch_shape + out.shape[1:])[()]

    def _terms(self, r, rows, prep: _Prepared, lik: str, *, distinct: bool) -> np.ndarray:
        """Per-value log-likelihood terms, shape (m, r.size), for admissible rows (m, ndim),
        in chunks of values that keep the temporaries near _CHUNK elements. ``distinct``: r
        holds distinct sorted values, so random-threshold bins may share their edges."""
        kern = self._kernels()
        batch = self._batch(rows[:, None, :])
        step = self._chunk_size(max(rows.shape[0], 1))
        out = np.empty((rows.shape[0], r.size))
        half = None if lik == "density" else 0.5 * prep.resolution
        kw = {} if self.thresholds == "fixed" else {"shared_edges": distinct}
        for i in range(0, r.size, step):
            x = r[i : i + step]
            if half is None:
                out[:, i : i + step] = kern.logpdf(x, *batch)
            else:
                lo = np.maximum(x - half, 0.0)
                out[:, i : i + step] = kern.log_bin_prob(lo, x + half, *batch, **kw)
        return out

    def _rounded_terms(self, rows, prep: _Prepared, *, distinct: bool) -> np.ndarray:
        """Pointwise rounded log-likelihood (m, N) for admissible rows: the transitions of
        every distinct RR value (or of every interval), then the forward recursion."""
        kern = self._kernels()
        kw = {} if self.thresholds == "fixed" else {"shared_edges": True}
        values, index = (
            (prep.values, prep.inverse) if distinct else (prep.rr, np.arange(prep.rr.size))
        )
        step = max(1, self._chunk_size(max(rows.shape[0], 1)) // (2 * self.cells - 1))
        T = np.empty((rows.shape[0], values.size, 2 * self.cells - 1))
        scale = np.empty((rows.shape[0], values.size))
        for i in range(0, values.size, step):
            sl = slice(i, i + step)

            def log_bin_prob(lo, hi, rows=rows):
                lo, hi, inv = _distinct_bins(lo, hi, prep.resolution / self.cells)
                if self.thresholds == "fixed":
                    return _eq16_fine_bins(lo, hi, rows)[:, inv]
                out = kern.log_bin_prob(lo, hi, *self._batch(rows[:, None, :]), **kw)
                return out[:, inv]

            T[:, sl], scale[:, sl] = _rounded.transitions(
                log_bin_prob, values[sl], prep.resolution, cells=self.cells
            )
        return _rounded.forward(T, scale, index, prep.restart)

    def origin_probabilities(self, theta, data) -> np.ndarray:
        """Posterior probability that the beat ending each interval came from channel
        sym/int/vag given its RR (MODELS.md after [21]), shape theta.shape[:-1] + (N, 3);
        NaN where p(RR) = 0 or theta is off the support."""
        self.check_data(data)
        return self._eval("origin_weights", data.rr, theta)

    # ----------------------------------------------------------------- moments
    def _moments(self, theta):
        arr = self.as_theta(theta)
        lam, T, shape = self._split(arr)
        Lam = lam.sum(axis=-1)
        P = lam / Lam[..., None]
        m1, m2 = _threshold_moments(self.thresholds, T, shape)
        ok = self._admissible(arr)
        mean = np.sum(P * m1, axis=-1) + 1.0 / Lam
        second = np.sum(P * (m2 + 2.0 * m1 / Lam[..., None]), axis=-1) + 2.0 / Lam**2
        return ok, P, np.where(ok, mean, np.nan), np.where(ok, second, np.nan)

    def mean_rr(self, theta) -> np.ndarray:
        """<RR> = 1/Lam + sum_i P_i E[T_i]; for fixed T_i this is (1 + sum lam_i T_i)/Lam [30].
        Infinite for Pareto shape <= 1; NaN off the support."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._moments(theta)[2]

    def var_rr(self, theta) -> np.ndarray:
        """Var RR from E[RR^2] = sum_i P_i (E T_i^2 + 2 E T_i / Lam + 2 / Lam^2) (MODELS.md).
        Infinite for Pareto shape <= 2; NaN off the support."""
        with np.errstate(divide="ignore", invalid="ignore"):
            _, _, mean, second = self._moments(theta)
            return np.where(np.isfinite(second), second - mean**2, second)

    def derived(self, theta) -> dict[str, np.ndarray]:
        """P_sym, P_int, P_vag = lambda_i / Lam [21], mean_rr (s) and mean_hr (beats/min)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ok, P, mean, _ = self._moments(theta)
            out = {f"P_{c}": np.where(ok, P[..., j], np.nan) for j, c in enumerate(CHANNELS)}
            out["mean_rr"] = mean
            out["mean_hr"] = 60.0 / mean
        return out

    # ----------------------------------------------------------------- simulation, PIT
    def simulate(
        self,
        theta,
        n: int,
        *,
        rng=None,
        generator: str = "depooled",
        resolution: float | None = None,
        history=None,
    ):
        """Simulate ``n`` RR intervals (Appendix I generators; see :mod:`cardiotone.simulate`).

        Parameters
        ----------
        theta : array_like (ndim,) or (m, ndim), or dict
        n : int
        rng : None, int or Generator
        generator : {"depooled", "pooled"}
        resolution : float, optional
            If given, the beat times are rounded to multiples of it (as sample-index
            annotations are), so every RR is a multiple of ``resolution``.
        history : ignored
            Present for the model contract; Case I intervals are iid.

        Returns
        -------
        RRSeries for one theta row; a list of RRSeries (one per row) for a 2-D theta. For many
        series as one (m, n) array use :func:`cardiotone.simulate.simulate_constant`.
        """
        from ..records import RRSeries
        from ..simulate import simulate_constant

        arr = self.as_theta(theta)
        if arr.ndim > 2:
            raise BadInput(f"simulate takes theta of shape (ndim,) or (m, ndim), got {arr.shape}")
        bad = ~self._admissible(arr)
        if np.any(bad):
            raise BadInput(f"cannot simulate {self.name} off the support: theta rows {arr[bad]}")
        lam, T, shape = self._split(arr)
        rr = simulate_constant(
            lam,
            T,
            n,
            thresholds=self.thresholds,
            shape=shape,
            generator=generator,
            resolution=resolution,
            rng=as_rng(rng),
        )
        meta = {"simulated": self.config() | {"generator": generator}}
        if rr.ndim == 1:
            return RRSeries.from_rr(rr, resolution=resolution, meta=meta)
        return [RRSeries.from_rr(x, resolution=resolution, meta=meta) for x in rr]

    def pit_parts(self, theta, data) -> tuple[np.ndarray, np.ndarray]:
        """F at the lower edge of every interval's bin and the bin's mass, each of shape
        theta.shape[:-1] + (N,): the randomised PIT is ``lower + V * mass`` (:meth:`pit`).
        Without a known resolution ``lower`` is F(RR_k) and ``mass`` 0."""
        self.check_data(data)
        r = data.rr
        d = data.resolution
        if d is None:
            lower = self.cdf(r, theta)
            return lower, np.zeros_like(lower)
        lo = self.cdf(np.maximum(r - 0.5 * d, 0.0), theta)
        hi = self.cdf(r + 0.5 * d, theta)
        lo, hi = np.broadcast_arrays(lo, hi)
        return lo, hi - lo

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """Probability-integral transform u_k = F(RR_k), Uniform(0, 1) under the model; for
        quantised data (known resolution d) the randomised PIT u = F(r - d/2) + V (F(r + d/2)
        - F(r - d/2)), V ~ U(0, 1) (also under ``rounded``: the bin of each interval, without
        the coupling of neighbouring intervals). Shape theta.shape[:-1] + (N,)."""
        lower, mass = self.pit_parts(theta, data)
        if data.resolution is None:
            return lower
        return lower + as_rng(rng).uniform(size=lower.shape) * mass


def _distinct_bins(lo: np.ndarray, hi: np.ndarray, width: float):
    """The distinct bins among ``lo``/``hi`` (K, S) and the map back (K, S): the fine bins of
    RR values on the sampling grid lie on one grid of ``width``, so neighbouring values share
    most of theirs (an iid law evaluates each once). Off-grid values keep all their bins."""
    key = np.rint(2.0 * lo / width)
    if not np.allclose(key * (0.5 * width), lo, rtol=0.0, atol=1e-9 * width):
        return lo.ravel(), hi.ravel(), np.arange(lo.size).reshape(lo.shape)
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    return lo.ravel()[first], hi.ravel()[first], inv.reshape(lo.shape)


def _eq16_fine_bins(lo: np.ndarray, hi: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """log(F(hi) - F(lo)) of Eq. 16 for admissible rows (m, 6) and sorted bins (G,), (m, G):
    a bin with no threshold inside has probability (1 - e^{-Lam (hi - lo)}) / Lam e^{-Lam lo}
    sum_{T_i <= lo} lam_i e^{Lam T_i}, so its log is one line of arithmetic (the sum scaled by
    e^{-Lam T_3} as in [26]); the (at most three) bins containing a threshold go through
    :func:`._eq16.log_bin_prob`."""
    lam, T = rows[:, 0:3], rows[:, 3:6]
    Lam = lam.sum(1)[:, None]
    first = np.searchsorted(lo, T)  # (m, 3): first bin with lo >= T_i
    g = np.arange(lo.size)
    with np.errstate(divide="ignore"):
        logc = np.log((lam * np.exp(Lam * (T - T[:, 2:3]))).cumsum(1))  # (m, 3)
        out = Lam * (T[:, 2:3] - lo) + np.log(-np.expm1(-Lam * (hi - lo)) / Lam)
    base = np.where(g >= first[:, 2:3], logc[:, 2:3], -np.inf)
    base = np.where(g < first[:, 2:3], logc[:, 1:2], base)
    base = np.where(g < first[:, 1:2], logc[:, 0:1], base)
    base = np.where(g < first[:, 0:1], -np.inf, base)
    out += base
    b, i = np.nonzero(first > 0)
    k = first[b, i] - 1  # the last bin starting below T_i: T_i inside it if hi > T_i
    inside = hi[k] > T[b, i]
    b, k = b[inside], k[inside]
    if b.size:
        out[b, k] = _eq16.log_bin_prob(lo[k], hi[k], lam[b], T[b])
    return out


def _eq16_sufficient(rows: np.ndarray, prep: _Prepared) -> np.ndarray:
    """log L of Eq. 16 from the sufficient statistics [26], for admissible rows (m, 6):
    log L = -Lam sum RR + n log f1 + l log(f1 + f2) + m log(f1 + f2 + f3), f_i = lam_i e^{Lam T_i},
    with n, l, m the numbers of RR in [T1, T2), [T2, T3), [T3, inf) (T1 <= min RR is checked by
    the caller). The f_i are scaled by e^{-Lam T_3} against overflow. Zero rates are allowed: a
    zero count contributes nothing, a positive count of an empty f-sum makes L = 0."""
    lam = rows[:, 0:3]
    T = rows[:, 3:6]
    Lam = lam.sum(1)
    n_tot = prep.rr_sorted.size
    below = np.searchsorted(prep.rr_sorted, T, side="left")  # counts of RR < T_i
    cnt = np.empty(below.shape)
    cnt[:, :2] = below[:, 1:] - below[:, :2]
    cnt[:, 2] = n_tot - below[:, 2]
    csum = (lam * np.exp(Lam[:, None] * (T - T[:, 2:3]))).cumsum(1)
    empty = csum <= 0.0
    out = (cnt * np.log(np.maximum(csum, 1e-300))).sum(1)
    out += Lam * (n_tot * T[:, 2] - prep.total)
    if empty.any():
        out[(empty & (cnt > 0)).any(1)] = -np.inf
    return out


def _eq16_sufficient_row(row: np.ndarray, prep: _Prepared) -> np.float64:
    """:func:`_eq16_sufficient` for one theta row in Python floats, with the support check:
    a single call costs a few microseconds instead of tens (numpy's per-call overhead)."""
    l1, l2, l3, t1, t2, t3 = row.tolist()
    Lam = l1 + l2 + l3
    if not (min(l1, l2, l3) >= 0.0 and 0.0 < Lam < math.inf and 0.0 < t1 < t2 < t3 < math.inf):
        return np.float64(-np.inf)
    if t1 > prep.rmin:
        return np.float64(-np.inf)
    b2, b3 = prep.rr_sorted.searchsorted(row[4:6]).tolist()
    n_tot = prep.rr_sorted.size
    c1 = l1 * math.exp(Lam * (t1 - t3))
    c2 = c1 + l2 * math.exp(Lam * (t2 - t3))
    c3 = c2 + l3
    out = Lam * (n_tot * t3 - prep.total)
    for count, c in ((b2, c1), (b3 - b2, c2), (n_tot - b3, c3)):
        if count:
            if c <= 0.0:
                return np.float64(-np.inf)
            out += count * math.log(c)
    return np.float64(out)


def _threshold_moments(kind: str, T: np.ndarray, shape):
    """E[T_i] and E[T_i^2] of the threshold times (fixed, inverse Gaussian, Pareto)."""
    if kind == "fixed":
        return T, T**2
    if kind == "inverse_gaussian":
        return T, T**2 + T**3 / shape
    a = shape
    m1 = np.where(a > 1, a * T / (a - 1), np.inf)
    m2 = np.where(a > 2, a * T**2 / (a - 2), np.inf)
    return m1, m2
