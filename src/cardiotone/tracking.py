"""Tone trajectories: a model's parameters as random walks through a whole record.

Method: a point-mass (grid) state-space filter and smoother
-------------------------------------------------------------
The tracked parameters (by default the intrinsic rate, the threshold jitter and the intrinsic
threshold of the race with history, :class:`~cardiotone.models.HistoryRates`, see
:func:`default_tracked`) are the state z_k = log(theta_k) of interval k; every other parameter
phi (the other thresholds, the history filter, the nerve rates) is static::

    z_k = z_{k-1} + sigma * eps_k,  eps_k ~ N(0, I)          (independent walks, per beat)
    RR_k | past, z_k ~ the model's conditional law at (z_k, phi)

The state lives on a regular grid of ``grid`` points per tracked parameter (a log range of
+-``span`` times the axis' scale around the static estimate, cut to the prior's and the model's
support; the scale is what one interval resolves, :func:`._gridfilter.axis_scales`), the walk
is the Gaussian kernel as diffusion on the grid, and the observation term is the model's own
exact (censored) pointwise likelihood. Forward filtering and backward smoothing on the grid
then give the posterior of z_k given the whole record exactly, up to the grid (Kitagawa 1987,
JASA 82:1032; the point-mass filter): no particle degeneracy, no Gaussian approximation, and
bands that are posterior quantiles, not point estimates. With several tracked parameters the
joint posterior is kept, so functions of them (P_vag = lam_vag / Lam) get their own quantiles.

Why this route: the tones move slowly and the state is low-dimensional (1-3), so a grid is
exact where a particle filter would need thousands of particles per beat and a Laplace step
would miss the skewed, bounded posteriors of rates near a prior edge. The pointwise likelihood
of HistoryRates is a compiled kernel, so the grid costs (grid points) x (intervals) kernel
evaluations per pass.

Hyperparameters (empirical Bayes): phi and sigma maximise the filter's marginal likelihood
times phi's prior density on a subsample of the record (``fit_beats`` intervals in blocks
spread over it), on a coarser grid (20 points per axis, 8 with three tracked parameters). The
search starts from each distinct end of three global searches for the posterior mode of the
model with constant parameters on the same subsample (those of :func:`cardiotone.fit`) whose
objective, with sigma alone fitted, is highest, and phi and sigma are then searched together
from there: the race's likelihood is multimodal (a channel can fall silent, its threshold above
the data, while another takes its role), and on simulated data with a step in lam_vag the best
constant mode was such a silent-vagal arrangement, under which lam_vag cannot be tracked at
all. A mode of constant parameters alone would also be biased: with the tones moving, the
pooled intervals are a mixture that the static parameters would have to absorb. The walk sd is
then set once more, phi fixed, on ``SIGMA_BEATS`` intervals in pieces of ``SIGMA_PIECE``: a
walk slower than the subsample's short pieces is not seen in them (:func:`_empirical_bayes`).
phi and sigma are plug-in: the bands are the posterior of the trajectory given them and do not
carry their uncertainty, which shows where a reported function depends on a static parameter
(P_vag on lam_int: under-covered in analyses/11).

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
from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from . import _mcmc
from ._gridfilter import (
    Grid,
    axis_scales,
    backward,
    edge_mass,
    forward,
    initial_law,
    make_grid,
    quantiles,
    walk_kernels,
)
from ._gridterms import block_terms
from ._trackstate import TrackState
from ._validate import as_rng
from .errors import BadInput, TooFewIntervals
from .priors import resolve
from .records import RRSeries
from .simulate import round_to_samples
from .trackresult import Track

__all__ = ["default_model", "default_tracked", "simulate_path", "track"]

SIGMA_RANGE = (1e-4, 0.5)  # per-beat walk sd in log units searched by the marginal likelihood
BLOCK = 1000  # intervals per likelihood block
GRID = {1: 40, 2: 40, 3: 12}  # default grid points per axis, by the number of tracked parameters
EB_GRID = {1: 20, 2: 20, 3: 8}  # the same while phi and sigma are estimated
MAX_GRID_POINTS = 6400  # grid points in all (80 x 80 or 18 x 18 x 18)
SIGMA_BEATS = 30000  # intervals, in pieces of SIGMA_PIECE, on which sigma is set last (phi fixed)
SIGMA_PIECE = 10000
MODES = 3  # searches for the constant-parameter mode; each distinct end starts an EB search
EB_EVALS = 20  # filter passes per searched coordinate in the joint search of phi and sigma
CHECKPOINT_EVERY = 20.0  # s between checkpoint writes


def default_model():
    """The default tracking model: ``HistoryRates()``, the race with history of the
    model-adequacy study (order 8, Gaussian thresholds, censored).

    Why: it is the race configuration that passes time rescaling on the cohort windows
    (analyses/10 at the final code: KS and lag-1 ACF inside their bands on 23 of 25 windows).
    Order 2 with fixed thresholds (``cardiotone track --model history-fixed``, 4-5x cheaper
    per grid point) left 0 of 105 segments of nsr001 inside the KS band; this model, 42 of
    102 tracking lam_int and jitter, 37 of 102 tracking lam_int, jitter and T_int, and 92 of
    102 tracking the dominant channel's rate and threshold with the jitter (seed 1).
    """
    from .models import HistoryRates

    return HistoryRates()


def default_tracked(model, theta=None) -> tuple[str, ...]:
    """The parameters tracked when ``track(tracked=None)``: for a model with jittered
    thresholds, the rate and threshold of the channel with the largest share P_i at
    ``theta`` and the jitter (``("lam_int", "jitter", "T_int")`` without ``theta``), else
    ``("lam_sym", "lam_vag")``. :func:`track` resolves it at every start of its static search.

    Why these three: given its history, an interval of the jittered race is, for the winning
    intrinsic channel, a threshold (location), an exponential wait (scale 1 / lam_int) and a
    Gaussian jitter (spread), and on a whole record all three change. Refitting a subset per
    1000-interval segment of nsr001, the other parameters at the 24 h MAP (analyses/16),
    in-sample: lam_int + jitter 30 of 105 segments inside the KS band, jitter + T_int 48,
    lam_int + T_int 66, all three 102 (a common shift of the three thresholds in place of
    T_int: 103). Which channel carries the beats is not identified: the static search's ends
    on nsr001 put the vagal, the intrinsic or the sympathetic channel at about 0.74 s with
    38-89 /s, the others nearly silent, and tracking a silent channel's rate and threshold left
    37 of 102 segments inside (the README's tracking section). So the tracked rate and
    threshold are those of the channel with the largest share. Models without a jitter track
    the two nerve rates, as the paper's tones are.
    """
    if "jitter" not in model.param_names:
        return ("lam_sym", "lam_vag")
    if theta is None:
        return ("lam_int", "jitter", "T_int")
    shares = model.derived(np.asarray(theta, dtype=np.float64)[None])
    ch = max(("sym", "int", "vag"), key=lambda c: float(np.ravel(shares[f"P_{c}"])[0]))
    return (f"lam_{ch}", "jitter", f"T_{ch}")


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
        rr = round_to_samples(rr, resolution)
    return RRSeries.from_rr(rr, resolution=resolution, meta={"simulated": model.config()})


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
    grid: int | None = None,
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
        None: :func:`default_model`, ``HistoryRates()`` (order 8, Gaussian thresholds).
    tracked : sequence of str, optional
        One to three positive parameters to track (walked in log). Default
        :func:`default_tracked`: ``("lam_int", "jitter", "T_int")`` with jittered thresholds,
        else ``("lam_sym", "lam_vag")``; the others are static.
    priors : mapping, optional
        Prior overrides (as :func:`cardiotone.fit`): the static mode search uses them, and the
        grid stays inside the tracked parameters' prior supports.
    grid : int, optional
        Grid points per tracked parameter (8-80, at most 6400 in all). None: 40 with one or
        two tracked parameters, 12 with three.
    span : float
        Half-width of each grid axis around the static estimate, in log units times the
        axis' width scale (:func:`axis_scales`: 1 for the rates, about jitter / T for a
        threshold), cut to the prior's and the model's support.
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
    if not (0.1 <= span <= 6):
        raise BadInput(f"span={span!r} must be from 0.1 to 6 (log units)")
    model.check_data(data)
    model = model.bind(data)
    pri = resolve(model, priors)
    auto = tracked is None  # default_tracked at each start of the static search
    tracked = tuple(default_tracked(model) if auto else tracked)
    if not 1 <= len(tracked) <= 3 or len(set(tracked)) != len(tracked):
        raise BadInput(f"tracked={tracked!r}: give one to three distinct parameter names")
    grid = GRID[len(tracked)] if grid is None else grid
    if not (
        isinstance(grid, (int, np.integer)) and 8 <= grid <= 80
        and grid ** len(tracked) <= MAX_GRID_POINTS
    ):  # fmt: skip
        raise BadInput(
            f"grid={grid!r} must be an integer from 8 to 80 with at most {MAX_GRID_POINTS} "
            f"points over the {len(tracked)} tracked parameter(s)"
        )
    for name in tracked:
        if name not in model.param_names:
            raise BadInput(f"{name!r} is not a parameter of {model.name} ({model.param_names})")
        if not pri[name].support()[0] >= 0:
            raise BadInput(f"{name!r} has a prior on negative values: only positive parameters")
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
            [data.sha256, model.config(), "default" if auto else tracked, settings, pri.describe()],
            default=str,
        ).encode()
    ).hexdigest()
    state = TrackState.load(checkpoint, fingerprint)

    # 1. static parameters and walk sd on a subsample (empirical Bayes, plug-in)
    sub = _subsample(data, segments, fit_beats)
    if state.static is None:
        post = _mcmc.LogPosterior(model, sub, pri)
        eb_bar = _bar(progress, None, f"static parameters and walk sd of {data!r}", "pass")
        z_ends, _ = _mcmc.find_mode(post, np.random.default_rng([entropy, 0]), restarts=MODES)
        screened = []  # every distinct end of the searches, scored with sigma alone fitted
        # distinct as rounded, used exact: rounding can merge two thresholds a search left a
        # hair apart (T_int < T_vag by < 1e-6), which puts the end outside the support
        _, first = np.unique(np.round(z_ends, 6), axis=0, return_index=True)
        for z in z_ends[np.sort(first)]:
            start = pri.from_unconstrained(z[None])[0][0]
            names_z = default_tracked(model, start) if auto else tracked
            cols = [model.param_names.index(n) for n in names_z]
            scales = axis_scales(model, sub, start, cols)
            g = make_grid(model, pri, start, cols, names_z, min(grid, EB_GRID[len(cols)]), span,
                          scales)  # fmt: skip
            eb = _empirical_bayes(model, pri, sub, start, cols, g, joint=False, tick=eb_bar.update)
            screened.append((eb, g, names_z))
        (start, _, _), g, state.tracked = max(screened, key=lambda x: x[0][2])
        cols = [model.param_names.index(n) for n in state.tracked]
        state.static, _, _ = _empirical_bayes(model, pri, sub, start, cols, g, tick=eb_bar.update)
        eb_bar.close()
        state.save(checkpoint)
    tracked = tuple(str(n) for n in state.tracked)
    cols = [model.param_names.index(n) for n in tracked]
    scales = axis_scales(model, sub, state.static, cols)
    if state.sigma is None:  # the walk sd again, phi fixed, on long stretches (_empirical_bayes)
        long = _subsample(data, segments, SIGMA_BEATS, piece=SIGMA_PIECE)
        g = make_grid(model, pri, state.static, cols, tracked, min(grid, EB_GRID[len(cols)]),
                      span, scales)  # fmt: skip
        sigma_bar = _bar(progress, None, f"walk sd of {data!r} on long stretches", "pass")
        _, state.sigma, _ = _empirical_bayes(
            model, pri, long, state.static, cols, g, joint=False, tick=sigma_bar.update,
            skip_impossible=True,
        )  # fmt: skip
        sigma_bar.close()
        state.save(checkpoint)
    g = make_grid(model, pri, state.static, cols, tracked, grid, span, scales)
    K = walk_kernels(g.axes, state.sigma)
    names = list(tracked) + sorted(g.derived)

    # 2. forward filter and backward smoother over every segment, block by block
    N = len(data)
    blocks = [(s, ab) for s in segments for ab in _blocks(s[0], s[1], BLOCK)]
    state.init(N, len(names))
    bar = _bar(progress, 2 * len(blocks) - state.done, f"tracking {data!r}")
    last = time.perf_counter()
    init = initial_law(g, state.static, cols)
    for i, ((s0, _), (a, b)) in enumerate(blocks):  # forward
        if i < state.n_forward:
            continue
        L, lower, mass, impossible = block_terms(model, g.rows, data, s0, a, b)
        state.impossible += int(impossible.sum())
        alpha = init if a == s0 else state.alpha[i - 1]
        pred, filt, logml = forward(alpha, L, K)
        v = np.random.default_rng([entropy, 1, a]).random(b - a)
        u = np.einsum("kg,gk->k", pred, np.nan_to_num(lower)) + v * np.einsum(
            "kg,gk->k", pred, mass
        )
        # into [0, 1]: the sums over the grid can exceed 1 by roundoff (1 + 2e-16, nsrdb 16265)
        state.u[a:b] = np.where(np.isnan(lower[0]), np.nan, np.clip(u, 0.0, 1.0))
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
        L = block_terms(model, g.rows, data, s0, a, b, pit=False)[0]
        alpha = init if a == s0 else state.alpha[i - 1]
        _, filt, _ = forward(alpha, L, K)
        gamma, state.beta = backward(beta, L, filt, K)
        state.q[:, a:b] = quantiles(gamma, g, names)
        state.n_backward += 1
        bar.update(1)
        last = _maybe_save(state, checkpoint, last)
    bar.close()
    state.save(checkpoint)

    t_start = data.times[0] - data.rr[0]
    edge = edge_mass(state, g, tracked)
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


def _empirical_bayes(
    model, pri, sub: RRSeries, start, cols, g: Grid, joint: bool = True, tick=lambda: None,
    skip_impossible: bool = False,
):  # fmt: skip
    """phi, sigma and the objective at them: the filter's marginal likelihood on the subsample
    plus phi's log prior density (type-II maximum a posteriori), first sigma alone at ``start``
    (the terms computed once, Nelder-Mead), then phi and sigma together in the priors'
    unconstrained coordinates by COBYQA (Powell's derivative-free trust-region method with
    quadratic models, scipy >= 1.14), ``EB_EVALS`` filter passes per coordinate
    (``joint=False``: sigma alone, phi = ``start``: the screening of the starts, and the last
    step of :func:`track`, on long stretches). Why COBYQA:
    on 1000 intervals of nsr001 (HistoryRates, 15 coordinates) it reached an objective of
    -2142.12 in 300 passes, where Nelder-Mead was at -2143.00 after 300 and needed 800 for
    -2142.11. The grid ``g`` (placed around ``start``) stays fixed. Any
    interval that phi makes impossible for every grid point makes the objective -inf (with
    ``skip_impossible``, for sigma alone at a fixed phi, it is left out, as the tracking
    passes leave it out).
    ``tick()`` is called after every filter pass over the subsample (a progress bar).

    Why sigma is set again on long stretches: the subsample's pieces of 500 intervals each
    restart the filter from its broad initial law, so a walk slower than a piece is not seen.
    Tracking lam_int, jitter and T_int on nsr001's first 20 000 intervals, the sigma of the
    joint search (1.2e-4, 0.068, 1e-4 per beat: two of three at the floor of SIGMA_RANGE)
    gave a marginal likelihood of -37 312 over the 20 000; (0.03, 0.068, 2.7e-4), -37 147."""
    c = model.n_conditioning
    pieces = _segments(sub, 1e-3, c + 10, c)[0]
    free = np.array([j for j in range(model.ndim) if j not in cols])
    init = initial_law(g, start, cols)
    lo_s, hi_s = np.log(SIGMA_RANGE)

    def logml(rows, logs, terms=None):
        K = walk_kernels(g.axes, np.exp(np.clip(logs, lo_s, hi_s)))
        tot = 0.0
        for i, (a, b) in enumerate(pieces):
            L, impossible = (
                terms[i] if terms else block_terms(model, rows, sub, a, a, b, pit=False)[::3]
            )
            if impossible.any() and not skip_impossible:
                return -np.inf
            tot += forward(init, L, K)[2]
        tick()
        return tot

    fixed = [block_terms(model, g.rows, sub, a, a, b, pit=False)[::3] for a, b in pieces]
    first = minimize(lambda w: -logml(g.rows, w, fixed), np.full(len(cols), np.log(0.02)),
                     method="Nelder-Mead", options={"xatol": 0.05, "fatol": 0.1})  # fmt: skip
    if not joint:
        return start, np.exp(np.clip(first.x, lo_s, hi_s)), -first.fun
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
    opts = {"maxfev": EB_EVALS * w0.size, "initial_tr_radius": 0.3, "final_tr_radius": 1e-3}
    res = minimize(neg, w0, method="COBYQA", options=opts)
    w, fun = (res.x, res.fun) if res.fun < neg(w0) else (w0, neg(w0))
    z = z0.copy()
    z[free] = w[: free.size]
    static = pri.from_unconstrained(z[None])[0][0]
    return static, np.exp(np.clip(w[free.size :], lo_s, hi_s)), -fun


def _maybe_save(state: TrackState, path, last: float) -> float:
    now = time.perf_counter()
    if path is not None and now - last > CHECKPOINT_EVERY:
        state.save(path)
        return now
    return last


def _bar(progress: bool, total: int | None, desc: str, unit: str = "block"):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, unit=unit, delay=1.0)
