"""Tone trajectories: a model's rates as random walks through a whole record.

Method: a point-mass (grid) state-space filter and smoother
-------------------------------------------------------------
The tracked parameters (by default the sympathetic and vagal rates of the race with history,
:class:`~cardiotone.models.HistoryRates`) are the state z_k = log(theta_k) of interval k; every
other parameter phi (thresholds, the history filter, the intrinsic rate) is static::

    z_k = z_{k-1} + sigma * eps_k,  eps_k ~ N(0, I)          (independent walks, per beat)
    RR_k | past, z_k ~ the model's conditional law at (z_k, phi)

The state lives on a regular grid of ``grid`` points per tracked parameter (a log range of
+-``span`` around the static estimate, cut to the prior's support), the walk is the Gaussian
kernel restricted to the grid, and the observation term is the model's own exact (censored)
pointwise likelihood. Forward filtering and backward smoothing on the grid then give the
posterior of z_k given the whole record exactly, up to the grid (Kitagawa 1987, JASA 82:1032;
the point-mass filter): no particle degeneracy, no Gaussian approximation, and bands that are
posterior quantiles, not point estimates. With two tracked parameters the joint posterior is
kept, so functions of both (P_vag = lam_vag / Lam) get their own quantiles.

Why this route: the tones move slowly and the state is low-dimensional (1-2), so a grid is
exact where a particle filter would need thousands of particles per beat and a Laplace step
would miss the skewed, bounded posteriors of rates near a prior edge. The pointwise likelihood
of HistoryRates is a compiled kernel, so the grid costs (grid points) x (intervals) kernel
evaluations per pass.

Hyperparameters (empirical Bayes): phi and sigma maximise the filter's marginal likelihood
times phi's prior density on a subsample of the record (``fit_beats`` intervals in blocks
spread over it), on a coarser grid (20 points per axis) placed around the posterior mode of
the model with constant parameters on the same subsample (the global search of
:func:`cardiotone.fit`), which also starts the search. A mode of constant parameters alone
would be biased: with the tones moving, the pooled intervals are a mixture that the static
parameters would have to absorb. Both are plug-in: the bands are the posterior of the
trajectory given phi and sigma and do not carry their uncertainty, which shows where a
reported function depends on a static parameter (P_vag on lam_int: under-covered in
analyses/11).

One-step-ahead PIT: u_k = sum_g w_k(g) F_g(lower_k) + V_k sum_g w_k(g) mass_g,k with the
predictive weights w_k (the filter before interval k), V_k ~ U(0, 1): the randomised PIT of
the predictive mixture (Uniform(0, 1) if the model holds), NaN where an interval is
conditioned on.

Gaps: a cleaning gap longer than ``max_gap`` seconds splits the trajectory (the filter restarts
from its initial law; :attr:`Track.segments`); shorter gaps leave intervals conditioned on
(no update; the walk goes on). Segments shorter than ``min_segment`` intervals are not tracked.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from . import _mcmc
from ._io import atomic_path
from ._validate import as_rng
from .errors import BadInput, TooFewIntervals
from .priors import resolve
from .records import RRSeries

__all__ = ["DEFAULT_TRACKED", "Track", "default_model", "load_track", "simulate_path", "track"]

DEFAULT_TRACKED = ("lam_sym", "lam_vag")
QUANTILES = (0.05, 0.5, 0.95)
SIGMA_RANGE = (1e-4, 0.5)  # per-beat walk sd in log units searched by the marginal likelihood
BLOCK = 1000  # intervals per likelihood block
EB_GRID = 20  # grid points per tracked parameter while phi and sigma are estimated
CHECKPOINT_EVERY = 20.0  # s between checkpoint writes


def default_model():
    """The default tracking model: HistoryRates(order=2), fixed thresholds, censored."""
    from .models import HistoryRates

    return HistoryRates(order=2)


def simulate_path(model, theta, *, rng=None, resolution=None) -> RRSeries:
    """Simulate one interval per row of ``theta`` (n, ndim): interval k drawn from the model's
    law at theta[k] given the intervals before it (time-varying parameters, for calibration).

    Models with history (``n_conditioning`` p > 0) start from p intervals at their center;
    ``resolution`` rounds the beat times to its multiples, as sample-index annotations are.
    """
    theta = np.asarray(theta, dtype=np.float64)
    if theta.ndim != 2 or theta.shape[1] != model.ndim:
        raise BadInput(f"theta must have shape (n, {model.ndim}), got {theta.shape}")
    rng = as_rng(rng)
    p = model.n_conditioning
    if p == 0:
        rr = np.array([x.rr[0] for x in model.simulate(theta, 1, rng=rng)])
    else:
        rr = np.empty(theta.shape[0] + p)
        rr[:p] = model.center
        for k in range(theta.shape[0]):
            rr[p + k] = model.simulate_array(theta[k], 1, rng=rng, history=rr[k : k + p])[0]
        rr = rr[p:]
    if resolution is not None:
        ticks = np.rint(np.cumsum(rr) / resolution)
        rr = np.diff(ticks, prepend=0.0) * resolution
        if np.any(rr <= 0):
            raise BadInput(f"resolution={resolution} s merges beats; use a finer one")
    return RRSeries.from_rr(rr, resolution=resolution, meta={"simulated": model.config()})


# ----------------------------------------------------------------- the result
@dataclass(frozen=True)
class Track:
    """Posterior trajectories of a model's parameters through a record (:func:`track`).

    Attributes
    ----------
    time_s : ndarray (N,)
        End of every interval, s since the series start (the start of its first interval).
    rr : ndarray (N,)
    parameters : tuple of str
        Tracked parameters, then derived ones (``P_sym``, ``P_vag``, ...).
    quantiles : ndarray (len(parameters), N, 3)
        q05, median, q95 of the smoothed posterior; NaN outside the tracked segments.
    u : ndarray (N,)
        One-step-ahead PIT; NaN where an interval is conditioned on.
    segments : ndarray (S, 2)
        [start, stop) interval ranges tracked, each with its own filter run.
    static : dict
        The static parameters phi (plug-in).
    sigma : dict
        The per-beat walk sd of each tracked parameter (log units).
    meta : dict
        Model, settings, grid, marginal log-likelihood, data provenance, versions, timing.
    """

    time_s: np.ndarray
    rr: np.ndarray
    parameters: tuple
    quantiles: np.ndarray
    u: np.ndarray
    segments: np.ndarray
    static: dict
    sigma: dict
    meta: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"Track({self.meta.get('record', 'unnamed')}, N={self.rr.size}, "
            f"tracked={self.meta.get('tracked')}, segments={len(self.segments)})"
        )

    def to_dataframe(self):
        """Long format: columns time_s, parameter, median, q05, q95 (tracked intervals only)."""
        import pandas as pd

        ok = np.isfinite(self.quantiles[0, :, 1])
        frames = [
            pd.DataFrame(
                {
                    "time_s": self.time_s[ok],
                    "parameter": name,
                    "median": self.quantiles[j, ok, 1],
                    "q05": self.quantiles[j, ok, 0],
                    "q95": self.quantiles[j, ok, 2],
                }
            )
            for j, name in enumerate(self.parameters)
        ]
        return pd.concat(frames, ignore_index=True)

    def pit(self) -> np.ndarray:
        """u_k of every interval from the one-step-ahead predictive law (NaN where conditioned
        on or outside the tracked segments)."""
        return self.u.copy()

    def segment_ks(self, size: int = 1000):
        """KS distance of u over consecutive ``size``-interval segments (finite u only, in
        order; the last partial segment dropped), with the 95% band 1.36/sqrt(n).

        Returns a DataFrame: start_s, stop_s, n, ks, band, inside."""
        import pandas as pd

        from .checks.goodness import ks_test

        idx = np.flatnonzero(np.isfinite(self.u))
        rows = []
        for i in range(0, idx.size - size + 1, size):
            sel = idx[i : i + size]
            res = ks_test(self.u[sel])
            rows.append(
                {
                    "start_s": float(self.time_s[sel[0]] - self.rr[sel[0]]),
                    "stop_s": float(self.time_s[sel[-1]]),
                    "n": int(sel.size),
                    "ks": res.distance,
                    "band": res.band,
                    "inside": bool(res.passed),
                }
            )
        return pd.DataFrame(rows, columns=["start_s", "stop_s", "n", "ks", "band", "inside"])

    def save(self, path) -> Path:
        """Write the track as NetCDF (h5netcdf), atomically; :func:`load_track` reads it."""
        import xarray as xr

        ds = xr.Dataset(
            {
                "rr": ("interval", self.rr),
                "u": ("interval", self.u),
                "quantiles": (("parameter", "interval", "quantile"), self.quantiles),
                "segments": (("segment", "bound"), self.segments.reshape(-1, 2)),
            },
            coords={
                "time_s": ("interval", self.time_s),
                "parameter": list(self.parameters),
                "quantile": list(QUANTILES),
            },
            attrs={
                "cardiotone_track": json.dumps(
                    {"static": self.static, "sigma": self.sigma, "meta": self.meta}, default=str
                )
            },
        )
        path = Path(path)
        with atomic_path(path) as tmp:
            ds.to_netcdf(tmp, engine="h5netcdf")
        return path


def load_track(path) -> Track:
    """Read a track written by :meth:`Track.save`."""
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise BadInput(f"no track file at {path}")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            ds = ds.load()
        extra = json.loads(ds.attrs["cardiotone_track"])
    except (OSError, KeyError, ValueError) as exc:
        raise BadInput(f"{path} is not a cardiotone track file ({exc})") from None
    return Track(
        time_s=ds["time_s"].values,
        rr=ds["rr"].values,
        parameters=tuple(str(p) for p in ds["parameter"].values),
        quantiles=ds["quantiles"].values,
        u=ds["u"].values,
        segments=ds["segments"].values.astype(int).reshape(-1, 2),
        static=extra["static"],
        sigma=extra["sigma"],
        meta=extra["meta"],
    )


# ----------------------------------------------------------------- the grid filter
@dataclass
class _Grid:
    """The state grid: axes (log values) of the tracked parameters and the theta rows."""

    axes: list  # per tracked parameter, (n,) log values
    rows: np.ndarray  # (G, ndim) theta at every grid point (C order over the axes)
    derived: dict  # name -> (G,) values at the grid points

    @property
    def shape(self) -> tuple:
        return tuple(a.size for a in self.axes) + (1,) * (2 - len(self.axes))


def _kernels(axes, sigma):
    """Column-stochastic walk matrices K[i, i'] = P(z_i | z_i') on each axis: the Gaussian
    walk of variance sigma^2 per beat as diffusion on the grid, K = expm(sigma^2 / 2 * D2)
    with D2 the second-difference operator (spacing h, reflecting ends). It keeps the
    variance sigma^2 per step however small sigma is against h (a sampled Gaussian kernel
    would round a walk narrower than a cell to standing still). Identity padding to two
    axes."""
    out = []
    for ax, s in zip(axes, sigma, strict=True):
        n = ax.size
        h = (ax[-1] - ax[0]) / (n - 1)
        D2 = (np.diag(np.full(n - 1, 1.0), 1) + np.diag(np.full(n - 1, 1.0), -1)
              - 2.0 * np.eye(n))  # fmt: skip
        D2[0, 0] = D2[-1, -1] = -1.0
        lam, V = np.linalg.eigh(D2 / h**2)
        K = (V * np.exp(0.5 * s**2 * lam)) @ V.T
        K = np.clip(K, 0.0, None)
        out.append(K / K.sum(axis=0, keepdims=True))
    while len(out) < 2:
        out.append(np.ones((1, 1)))
    return out


def _forward(alpha, L, K1, K2, shape):
    """Filter through a block: alpha (G,) the filtered law before the block, L (G, n) the
    log-likelihood terms (0 where conditioned on). Returns the predictive laws (n, G), the
    filtered laws (n, G) and the block's log marginal likelihood."""
    n = L.shape[1]
    G = alpha.size
    pred = np.empty((n, G))
    filt = np.empty((n, G))
    logml = 0.0
    a = alpha.reshape(shape)
    for k in range(n):
        p = K1 @ a @ K2.T
        pred[k] = p.ravel()
        lk = L[:, k]
        m = lk.max()
        if not np.isfinite(m):
            return pred, filt, -np.inf
        w = pred[k] * np.exp(lk - m)
        tot = w.sum()
        if not tot > 0:
            return pred, filt, -np.inf
        logml += m + np.log(tot)
        filt[k] = w / tot
        a = filt[k].reshape(shape)
    return pred, filt, logml


def _backward(beta, L, filt, K1, K2, shape):
    """Smooth a block backwards: beta (G,) the backward message after the block's last
    interval. Returns the smoothed laws (n, G) and the message before the block."""
    n = L.shape[1]
    gamma = np.empty_like(filt)
    b = beta
    for k in range(n - 1, -1, -1):
        g = filt[k] * b
        gamma[k] = g / g.sum()
        lk = L[:, k]
        w = (np.exp(lk - lk.max()) * b).reshape(shape)
        b = (K1.T @ w @ K2).ravel()
        b /= b.max()
    return gamma, b


def _quantiles(gamma, grid: _Grid, names):
    """(len(names), n, 3) posterior quantiles from the smoothed laws gamma (n, G)."""
    n = gamma.shape[0]
    out = np.empty((len(names), n, len(QUANTILES)))
    qs = np.asarray(QUANTILES)
    for j, name in enumerate(names):
        if j < len(grid.axes):  # a tracked axis: interpolate the marginal CDF between cells
            ax = grid.axes[j]
            marg = gamma.reshape(n, *grid.shape).sum(axis=2 - j if len(grid.axes) == 2 else 2)
            marg = marg.reshape(n, ax.size)
            h = np.diff(ax).mean() if ax.size > 1 else 1.0
            edges = np.concatenate([[ax[0] - h / 2], ax + h / 2])
            cdf = np.concatenate([np.zeros((n, 1)), np.cumsum(marg, axis=1)], axis=1)
            for i, q in enumerate(qs):
                pos = np.clip((cdf < q).sum(axis=1) - 1, 0, ax.size - 1)
                lo, hi = cdf[np.arange(n), pos], cdf[np.arange(n), pos + 1]
                frac = np.where(hi > lo, (q - lo) / np.where(hi > lo, hi - lo, 1.0), 0.5)
                z = edges[pos] + np.clip(frac, 0, 1) * h
                out[j, :, i] = np.exp(np.clip(z, ax[0], ax[-1]))  # inside the grid's range
        else:  # a derived function of the grid point
            f = grid.derived[name]
            order = np.argsort(f, kind="stable")
            cum = np.cumsum(gamma[:, order], axis=1)
            for i, q in enumerate(qs):
                idx = np.minimum((cum < q).sum(axis=1), f.size - 1)
                out[j, :, i] = f[order][idx]
    return out


# ----------------------------------------------------------------- data layout
def _segments(data: RRSeries, max_gap: float, min_segment: int, order: int):
    """[start, stop) runs of intervals between cleaning gaps longer than ``max_gap`` s,
    keeping those with at least ``min_segment`` intervals."""
    starts = data.times - data.rr
    gap = np.zeros(len(data))
    gap[1:] = starts[1:] - data.times[:-1]
    cuts = np.flatnonzero(gap > max_gap)
    bounds = np.concatenate([[0], cuts, [len(data)]])
    segs = [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    kept = [s for s in segs if s[1] - s[0] >= max(min_segment, order + 10)]
    long_gaps = [
        {"after_s": float(data.times[c - 1] - starts[0]), "gap_s": float(gap[c])} for c in cuts
    ]
    return kept, long_gaps


def _blocks(start: int, stop: int, size: int):
    """[a, b) blocks of about ``size`` intervals covering [start, stop) (the last one
    absorbs a short remainder)."""
    edges = list(range(start, stop, size))
    if len(edges) > 1 and stop - edges[-1] < size // 2:
        edges.pop()
    return list(zip(edges, [*edges[1:], stop], strict=True))


def _block_terms(model, rows, data: RRSeries, seg_start: int, a: int, b: int, pit: bool = True):
    """Pointwise log-likelihood terms (G, b - a) of intervals a..b-1 (0 where conditioned
    on), their PIT parts (lower, mass) (G, b - a) (NaN lower where conditioned on), and the
    intervals (b - a,) that no grid point can produce (probability 0 under the static
    parameters, e.g. below the shifted first threshold): they are not used to update (terms
    0), keep their PIT (0 or 1, a misfit the KS shows) and are counted in the track's meta."""
    c = model.n_conditioning
    lo = max(seg_start, a - c)
    win = replace(data, times=data.times[lo:b], rr=data.rr[lo:b], symbols=data.symbols[lo:b])
    L = model.log_likelihood(rows, win, pointwise=True)  # (G, len(win) - c)
    mask = model.modelled(win)
    G = rows.shape[0]
    lower = np.full((G, mask.size), np.nan)
    mass = np.zeros((G, mask.size))
    if pit:
        lower[:, mask], mass[:, mask] = model.pit_parts(rows, win)  # over the modelled entries
    L = np.where(mask, L, 0.0)
    impossible = ~np.isfinite(L.max(axis=0))
    L[:, impossible] = 0.0
    skip = (b - a) - mask.size  # entries before the first modelled one at a segment start
    pad = ((0, 0), (skip, 0))
    return (
        np.pad(L, pad)[:, -(b - a) :],
        np.pad(lower, pad, constant_values=np.nan)[:, -(b - a) :],
        np.pad(mass, pad)[:, -(b - a) :],
        np.pad(impossible, (skip, 0))[-(b - a) :],
    )


def _subsample(data: RRSeries, segments, beats: int, piece: int = 500) -> RRSeries:
    """About ``beats`` intervals in contiguous pieces of ``piece`` spread evenly over the
    segments (the whole series if it is shorter)."""
    idx = np.concatenate([np.arange(a, b) for a, b in segments])
    if idx.size <= beats:
        sel = idx
    else:
        n_pieces = max(1, beats // piece)
        starts = np.linspace(0, idx.size - piece, n_pieces).astype(int)
        sel = np.unique(np.concatenate([idx[s : s + piece] for s in starts]))
    return replace(data, times=data.times[sel], rr=data.rr[sel], symbols=data.symbols[sel])


# ----------------------------------------------------------------- the public entry point
def track(
    data: RRSeries,
    model=None,
    *,
    tracked=None,
    priors=None,
    grid: int = 40,
    span: float = 2.5,
    fit_beats: int = 4000,
    max_gap: float = 30.0,
    min_segment: int = 300,
    rng=None,
    progress: bool = True,
    checkpoint=None,
) -> Track:
    """Posterior trajectories of a model's rates through a record (see the module notes).

    Parameters
    ----------
    data : RRSeries
        A whole record (e.g. ``load_record("nsr001", db="nsr2db")``), cleaned.
    model : cardiotone.models.Model, optional
        A model with constant parameters and ``pit_parts`` (HistoryRates, ConstantRates).
        None: :func:`default_model`, HistoryRates(order=2).
    tracked : sequence of str, optional
        One or two positive parameters to track (walked in log). Default
        ``("lam_sym", "lam_vag")``; the others are static.
    priors : mapping, optional
        Prior overrides (as :func:`cardiotone.fit`): the static mode search uses them, and the
        grid stays inside the tracked parameters' prior supports.
    grid : int
        Grid points per tracked parameter (10-80).
    span : float
        Half-width of the grid in log units around the static estimate (cut to the prior).
    fit_beats : int
        Intervals of the subsample that phi and sigma are estimated on.
    max_gap : float
        A cleaning gap longer than this (s) splits the trajectory.
    min_segment : int
        Segments with fewer intervals are not tracked.
    rng : None, int or Generator
        Seeds the static mode search and the randomised PIT.
    progress : bool
        A tqdm bar over the blocks of both passes.
    checkpoint : str or Path, optional
        File that keeps the run's state; a run killed mid-way and restarted with the same
        arguments continues from it and ends exactly as an uninterrupted run.

    Returns
    -------
    Track

    Raises
    ------
    BadInput
        Unknown or non-positive tracked parameters, a model without ``pit_parts``, bad
        settings, a checkpoint of another run. TooFewIntervals when no segment is long enough.
    """
    from . import __version__
    from .inference import _entropy, _versions

    t0 = time.perf_counter()
    if not isinstance(data, RRSeries):
        raise BadInput(f"track needs an RRSeries (e.g. from load_record), got {type(data)}")
    model = default_model() if model is None else model
    if not hasattr(model, "pit_parts"):
        raise BadInput(
            f"{model.name} cannot be tracked: it has no pit_parts (the one-step PIT of a "
            "mixture); use HistoryRates or ConstantRates"
        )
    if not (isinstance(grid, (int, np.integer)) and 10 <= grid <= 80):
        raise BadInput(f"grid={grid!r} must be an integer from 10 to 80")
    if not (0.1 <= span <= 6):
        raise BadInput(f"span={span!r} must be from 0.1 to 6 (log units)")
    model.check_data(data)
    model = model.bind(data)
    pri = resolve(model, priors)
    tracked = tuple(DEFAULT_TRACKED if tracked is None else tracked)
    if not 1 <= len(tracked) <= 2 or len(set(tracked)) != len(tracked):
        raise BadInput(f"tracked={tracked!r}: give one or two distinct parameter names")
    for name in tracked:
        if name not in model.param_names:
            raise BadInput(f"{name!r} is not a parameter of {model.name} ({model.param_names})")
        if not pri[name].support()[0] >= 0:
            raise BadInput(f"{name!r} has a prior on negative values: only positive parameters")
    cols = [model.param_names.index(n) for n in tracked]
    segments, long_gaps = _segments(data, max_gap, min_segment, model.n_conditioning)
    if not segments:
        raise TooFewIntervals(
            f"track: {data!r} has no run of >= {min_segment} intervals between cleaning gaps "
            f"longer than {max_gap} s; tracking needs one (lower min_segment or raise max_gap)"
        )
    entropy = _entropy(rng)
    settings = {
        "grid": int(grid),
        "span": float(span),
        "fit_beats": int(fit_beats),
        "max_gap": float(max_gap),
        "min_segment": int(min_segment),
        "block": BLOCK,
        "entropy": entropy,
    }
    fingerprint = hashlib.sha256(
        json.dumps(
            [data.sha256, model.config(), tracked, settings, pri.describe()], default=str
        ).encode()
    ).hexdigest()
    state = _State.load(checkpoint, fingerprint)

    # 1. static parameters and walk sd on a subsample (empirical Bayes, plug-in)
    if state.static is None:
        sub = _subsample(data, segments, fit_beats)
        post = _mcmc.LogPosterior(model, sub, pri)
        z_ends, _ = _mcmc.find_mode(post, np.random.default_rng([entropy, 0]), restarts=2)
        start = pri.from_unconstrained(z_ends[:1])[0][0]
        g = _make_grid(model, pri, start, cols, tracked, min(grid, EB_GRID), span)
        state.static, state.sigma = _empirical_bayes(model, pri, sub, start, cols, g)
        state.save(checkpoint)
    g = _make_grid(model, pri, state.static, cols, tracked, grid, span)
    K1, K2 = _kernels(g.axes, state.sigma)
    names = list(tracked) + sorted(g.derived)

    # 2. forward filter and backward smoother over every segment, block by block
    N = len(data)
    blocks = [(s, ab) for s in segments for ab in _blocks(s[0], s[1], BLOCK)]
    state.init(N, len(names))
    bar = _bar(progress, 2 * len(blocks) - state.done, f"tracking {data!r}")
    last = time.perf_counter()
    init = _initial(g, state.static, cols)
    for i, ((s0, _), (a, b)) in enumerate(blocks):  # forward
        if i < state.n_forward:
            continue
        L, lower, mass, impossible = _block_terms(model, g.rows, data, s0, a, b)
        state.impossible += int(impossible.sum())
        alpha = init if a == s0 else state.alpha[i - 1]
        pred, filt, logml = _forward(alpha, L, K1, K2, g.shape)
        v = np.random.default_rng([entropy, 1, a]).random(b - a)
        u = np.einsum("kg,gk->k", pred, np.nan_to_num(lower)) + v * np.einsum(
            "kg,gk->k", pred, mass
        )
        state.u[a:b] = np.where(np.isnan(lower[0]), np.nan, u)
        state.alpha.append(filt[-1].copy())
        state.logml += logml
        state.n_forward += 1
        bar.update(1)
        last = _maybe_save(state, checkpoint, last)
    beta = None
    for i in range(len(blocks) - 1, -1, -1):  # backward
        (s0, s1), (a, b) = blocks[i]
        if i >= len(blocks) - state.n_backward:
            continue
        if b == s1 or state.beta is None:
            state.beta = np.ones(g.rows.shape[0])
        beta = state.beta
        L = _block_terms(model, g.rows, data, s0, a, b, pit=False)[0]
        alpha = init if a == s0 else state.alpha[i - 1]
        _, filt, _ = _forward(alpha, L, K1, K2, g.shape)
        gamma, state.beta = _backward(beta, L, filt, K1, K2, g.shape)
        state.q[:, a:b] = _quantiles(gamma, g, names)
        state.n_backward += 1
        bar.update(1)
        last = _maybe_save(state, checkpoint, last)
    bar.close()
    state.save(checkpoint)

    t_start = data.times[0] - data.rr[0]
    edge = _edge_mass(state, g, tracked)
    meta = {
        "record": f"{data.db}/{data.record}" if data.record else "unnamed",
        "data_sha256": data.sha256,
        "model": model.config(),
        "model_description": model.describe() if hasattr(model, "describe") else model.name,
        "tracked": list(tracked),
        "settings": settings,
        "priors": pri.describe(),
        "log_marginal_likelihood": float(state.logml),
        "grid": {
            n: [float(np.exp(ax[0])), float(np.exp(ax[-1])), ax.size]
            for n, ax in zip(tracked, g.axes, strict=True)
        },  # fmt: skip
        "edge_mass": edge,
        "impossible_intervals": int(state.impossible),
        "long_gaps": long_gaps,
        "base_time": data.meta.get("base_time"),
        "series_start_s": float(t_start),  # time_s 0 in s since the record's start
        "base_date": data.meta.get("base_date"),
        "method": "point-mass grid filter and smoother; phi and sigma empirical Bayes",
        "seconds": time.perf_counter() - t0,
        "cardiotone": __version__,
        "versions": _versions(),
    }
    return Track(
        time_s=data.times - t_start,
        rr=data.rr.copy(),
        parameters=tuple(names),
        quantiles=state.q,
        u=state.u,
        segments=np.array(segments, dtype=int).reshape(-1, 2),
        static={
            n: float(x)
            for n, x in zip(model.param_names, state.static, strict=True)
            if n not in tracked
        },  # fmt: skip
        sigma={n: float(s) for n, s in zip(tracked, state.sigma, strict=True)},
        meta=meta,
    )


def _make_grid(model, pri, static, cols, tracked, n, span) -> _Grid:
    axes = []
    for c, name in zip(cols, tracked, strict=True):
        lo, hi = (float(v) for v in pri[name].support())
        centre = np.log(static[c])
        a = max(centre - span, np.log(max(lo, 1e-12)))
        b = min(centre + span, np.log(hi) if np.isfinite(hi) else np.inf)
        axes.append(np.linspace(a, b, n))
    mesh = np.meshgrid(*axes, indexing="ij")
    rows = np.tile(static, (mesh[0].size, 1))
    for c, m in zip(cols, mesh, strict=True):
        rows[:, c] = np.exp(m.ravel())
    der = {}
    for name, val in model.derived(rows).items():
        val = np.asarray(val, dtype=np.float64)
        if val.shape == (rows.shape[0],) and np.ptp(val) > 1e-12 * max(1, np.abs(val).max()):
            der[name] = val
    return _Grid(axes, rows, der)


def _initial(g: _Grid, static, cols) -> np.ndarray:
    """The filter's law at a segment start: N(log phi, 1) per tracked axis on the grid."""
    w = np.ones(g.rows.shape[0])
    for c in cols:
        w *= np.exp(-0.5 * (np.log(g.rows[:, c]) - np.log(static[c])) ** 2)
    return w / w.sum()


def _empirical_bayes(model, pri, sub: RRSeries, start, cols, g: _Grid):
    """phi and sigma maximising the filter's marginal likelihood on the subsample, plus phi's
    log prior density (type-II maximum a posteriori): first sigma alone at phi = ``start``
    (the terms computed once), then phi and sigma together by Nelder-Mead in the priors'
    unconstrained coordinates. The grid ``g`` (placed around ``start``) stays fixed. Any
    interval that phi makes impossible for every grid point makes the objective -inf."""
    c = model.n_conditioning
    pieces = _segments(sub, 1e-3, c + 10, c)[0]
    free = np.array([j for j in range(model.ndim) if j not in cols])
    init = _initial(g, start, cols)
    lo_s, hi_s = np.log(SIGMA_RANGE)

    def logml(rows, logs, terms=None):
        K1, K2 = _kernels(g.axes, np.exp(np.clip(logs, lo_s, hi_s)))
        tot = 0.0
        for i, (a, b) in enumerate(pieces):
            L, _, _, impossible = (
                terms[i] if terms else _block_terms(model, rows, sub, a, a, b, pit=False)
            )
            if impossible.any():
                return -np.inf
            tot += _forward(init, L, K1, K2, g.shape)[2]
        return tot

    fixed = [_block_terms(model, g.rows, sub, a, a, b, pit=False) for a, b in pieces]
    first = minimize(lambda w: -logml(g.rows, w, fixed), np.full(len(cols), np.log(0.02)),
                     method="Nelder-Mead", options={"xatol": 0.05, "fatol": 0.1})  # fmt: skip
    z0 = pri.to_unconstrained(start[None])[0]

    def neg(w):
        z = z0.copy()
        z[free] = w[: free.size]
        x, logj = pri.from_unconstrained(z[None])
        lp = pri.logpdf(x)[0] + logj[0]
        if not np.isfinite(lp):
            return 1e300
        rows = g.rows.copy()
        rows[:, free] = x[0, free]
        val = logml(rows, w[free.size :]) + lp
        return -val if np.isfinite(val) else 1e300

    w0 = np.concatenate([z0[free], first.x])
    opts = {"maxfev": 60 * w0.size, "xatol": 1e-3, "fatol": 0.05, "adaptive": True}
    res = minimize(neg, w0, method="Nelder-Mead", options=opts)
    w = res.x if res.fun < neg(w0) else w0
    z = z0.copy()
    z[free] = w[: free.size]
    static = pri.from_unconstrained(z[None])[0][0]
    return static, np.exp(np.clip(w[free.size :], lo_s, hi_s))


def _edge_mass(state, g: _Grid, tracked) -> dict:
    """Share of tracked intervals whose q05 or q95 sits in the outermost grid cell of each
    tracked axis (a trajectory pressed against the grid or prior edge)."""
    out = {}
    for j, ax in enumerate(g.axes):
        q = state.q[j]
        ok = np.isfinite(q[:, 1])
        h = np.diff(ax).mean() if ax.size > 1 else 0.0
        low = np.log(q[ok, 0]) < ax[0] + h / 2
        high = np.log(q[ok, 2]) > ax[-1] - h / 2
        out[tracked[j]] = {"low": float(np.mean(low)), "high": float(np.mean(high))}
    return out


# ----------------------------------------------------------------- resumable state
@dataclass
class _State:
    fingerprint: str
    static: np.ndarray | None = None
    sigma: np.ndarray | None = None
    alpha: list = field(default_factory=list)
    n_forward: int = 0
    n_backward: int = 0
    beta: np.ndarray | None = None
    u: np.ndarray | None = None
    q: np.ndarray | None = None
    logml: float = 0.0
    impossible: int = 0

    @property
    def done(self) -> int:
        return self.n_forward + self.n_backward

    def init(self, n: int, p: int) -> None:
        if self.u is None:
            self.u = np.full(n, np.nan)
            self.q = np.full((p, n, len(QUANTILES)), np.nan)

    @classmethod
    def load(cls, path, fingerprint: str) -> _State:
        if path is None or not Path(path).exists():
            return cls(fingerprint)
        try:
            with np.load(path, allow_pickle=False) as z:
                stored = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise BadInput(f"tracking checkpoint {path} is unreadable ({exc}); delete it") from None
        if str(stored.get("fingerprint")) != fingerprint:
            raise BadInput(
                f"tracking checkpoint {path} belongs to another run (other data, model or "
                "settings); delete it or use another output folder"
            )
        st = cls(fingerprint)
        st.static = stored.get("static")
        st.sigma = stored.get("sigma")
        st.alpha = list(stored["alpha"]) if "alpha" in stored else []
        st.n_forward, st.n_backward = int(stored["n_forward"]), int(stored["n_backward"])
        st.beta = stored.get("beta")
        st.u, st.q = stored.get("u"), stored.get("q")
        st.logml = float(stored["logml"])
        st.impossible = int(stored["impossible"])
        return st

    def save(self, path) -> None:
        if path is None:
            return
        arrays = {
            "fingerprint": np.array(self.fingerprint),
            "n_forward": np.array(self.n_forward),
            "n_backward": np.array(self.n_backward),
            "logml": np.array(self.logml),
            "impossible": np.array(self.impossible),
        }
        for name in ("static", "sigma", "beta", "u", "q"):
            if getattr(self, name) is not None:
                arrays[name] = getattr(self, name)
        if self.alpha:
            arrays["alpha"] = np.array(self.alpha)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)


def _maybe_save(state: _State, path, last: float) -> float:
    now = time.perf_counter()
    if path is not None and now - last > CHECKPOINT_EVERY:
        state.save(path)
        return now
    return last


def _bar(progress: bool, total: int, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, unit="block", delay=1.0)
