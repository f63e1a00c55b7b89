"""The sampling machinery behind :func:`cardiotone.fit`: log posterior, mode search, initial
ball, emcee blocks, convergence diagnostics and the resumable checkpoint file.

Everything here works in the sampling parametrisation ``z`` of :class:`cardiotone.priors.Priors`
(each parameter mapped to the real line through its prior's support); the posterior density in
``z`` includes the Jacobian, so its samples map back to samples of the posterior in the model's
own parameters.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace
from pathlib import Path

import emcee
import numpy as np
from scipy.optimize import differential_evolution, minimize
from scipy.stats import chi2

from ._io import atomic_path
from .errors import BadInput
from .priors import Priors, draw_in_support

__all__ = [
    "Checkpoint",
    "Diagnostics",
    "LogPosterior",
    "block_seed",
    "diagnose",
    "find_mode",
    "initial_ball",
    "lagging_walkers",
    "replace_lagging",
    "run_block",
    "walker_chains",
]

TAU_FACTOR = 50  # chain length (after burn-in) > 50 tau for every parameter
RHAT_MAX = 1.01  # rank-normalised split R-hat (per walker, in time; and between ensembles)
ESS_MIN = 400  # bulk ESS
LAG_TAIL = 1e-9  # a walker is "lagging" when its log density sits beyond this chi^2 tail
LAG_WINDOW = 100  # steps over which a lagging walker's median log density is taken
MINOR_MASS = 1e-3  # an ensemble with less than this share of the largest one's mass is set aside
MINOR_GAP = 2.0  # ... and whose median log density is this far below the heaviest one's
TOO_FEW = "ensembles too few"  # the failure when fewer than two ensembles are kept
#: find_mode's second-opinion searches, and the log density by which one must win to count.
CHECK_SEARCHES = 1
CHECK_GAIN = 1.0


class LogPosterior:
    """Vectorised log posterior density in the sampling parametrisation.

    ``self(z)`` for ``z`` of shape (n, ndim) returns log prior + log likelihood + log |dx/dz|,
    -inf outside the priors' or the model's support (a NaN from the likelihood counts as
    outside). Picklable, so blocks can run in worker processes.
    """

    def __init__(self, model, data, priors: Priors):
        self.model = model
        self.data = data
        self.priors = priors

    def __call__(self, z) -> np.ndarray:
        z = np.atleast_2d(z)
        x, logj = self.priors.from_unconstrained(z)
        lp = self.priors.logpdf(x) + logj
        ok = np.isfinite(lp)
        out = np.full(z.shape[0], -np.inf)
        if ok.any():
            out[ok] = lp[ok] + self.model.log_likelihood(x[ok], self.data)
        out[np.isnan(out)] = -np.inf
        return out


def find_mode(
    post: LogPosterior,
    rng,
    *,
    candidates: int = 512,
    population: int = 64,
    restarts: int = 3,
    max_generations: int = 400,
):
    """Posterior mode in ``z``: a global search by differential evolution, then Nelder-Mead.

    The likelihoods of the threshold models are multimodal: a channel can take another's role
    (label switching under the ordering T_sym < T_int < T_vag) or fall silent with its
    threshold anywhere above the data, and every such arrangement is a local optimum. A local
    optimiser from a few prior draws settles in one of them (it did, on simulated data, 25 log
    units below the truth). So each of ``restarts`` independent searches starts a population
    of ``population`` points drawn from the priors inside the support, with the thresholds
    placed where the data are (``model.start_candidates``), and evolves it with scipy's
    vectorised differential evolution (strategy ``currenttobest1bin``: it found the best
    optimum in 8 of 8 seeds on nsr001's first 1000 intervals, where ``best1bin`` did in 5 and
    ``rand1bin`` in 5). No strategy wins everywhere, so CHECK_SEARCHES ``rand1bin`` searches,
    on a stream spawned off ``rng``, give a second opinion used only where it beats the first
    searches' best by CHECK_GAIN (nsr001 whole record, seed 1: every first end was 229 nats
    below the best). The best end is refined by Nelder-Mead. The ends place the walkers, each
    ensemble at a different one (:func:`cardiotone.fit`): a search ending in another mode
    shows as ensembles that disagree.

    Returns
    -------
    z_ends : ndarray (restarts, ndim)
        The searches' end points, best first (the first refined by Nelder-Mead).
    lp_ends : ndarray (restarts,)
        Their log posterior densities.
    """
    x = draw_in_support(post.model, post.priors, post.data, candidates, rng)  # no mass: raises
    x = np.concatenate([x, post.model.start_candidates(x, post.data, rng)])
    z = post.priors.to_unconstrained(x[post.model.support(x, post.data)])
    z = z[np.all(np.isfinite(z), axis=1)]
    # in chunks of bounded size: a per-interval likelihood (feedback, 24 h) of thousands of
    # rows at once would need rows x N floats
    rows = max(1, 2**23 // max(len(post.data), 1))
    lp = np.concatenate([post(z[k : k + rows]) for k in range(0, z.shape[0], rows)] or [[]])
    z = z[np.isfinite(lp)]
    if z.shape[0] < 5:
        raise BadInput(
            f"no prior draw inside the support of {post.model.name} has a finite likelihood "
            f"for {post.data!r}; check the data and priors ({post.priors.describe()})"
        )
    bounds = list(zip(z.min(axis=0) - 1.0, z.max(axis=0) + 1.0, strict=True))

    def energies(zt):  # (ndim, S) -> (S,), vectorised over the population
        val = post(np.ascontiguousarray(zt.T))
        return np.where(np.isfinite(val), -val, 1e300)

    def objective(v):
        return energies(v[:, None])[0]

    def search(strategy, gen):
        init = z[gen.choice(z.shape[0], min(population, z.shape[0]), replace=False)]
        return differential_evolution(
            energies,
            bounds,
            init=init,
            vectorized=True,
            updating="deferred",
            strategy=strategy,
            mutation=(0.5, 1.0),
            recombination=0.7,
            maxiter=max_generations,
            tol=0.0,
            atol=0.01,
            polish=False,
            rng=gen,
        )

    ends = sorted((search("currenttobest1bin", rng) for _ in range(restarts)), key=_fun)
    # the second opinion: its own stream (spawned, so rng's later draws are unchanged), and
    # its ends used only where they beat the first searches' best by CHECK_GAIN
    (check,) = rng.spawn(1)
    better = [
        r
        for r in (search("rand1bin", check) for _ in range(CHECK_SEARCHES))
        if r.fun < ends[0].fun - CHECK_GAIN
    ]
    ends = sorted(better + ends, key=_fun)[:restarts]
    ndim = z.shape[1]
    opts = {"maxfev": 300 * ndim, "xatol": 1e-5, "fatol": 1e-4, "adaptive": True}
    refined = minimize(objective, ends[0].x, method="Nelder-Mead", options=opts)
    if refined.fun < ends[0].fun:
        ends[0] = refined
    z_ends = np.array([np.asarray(r.x, dtype=np.float64) for r in ends])
    return z_ends, -np.array([float(r.fun) for r in ends])


def _fun(res) -> float:
    return float(res.fun)


def initial_ball(post: LogPosterior, z_mode, nwalkers: int, rng, *, scale: float = 0.1):
    """``nwalkers`` starting points in a small Gaussian ball around ``z_mode``, all inside the
    support. The ball's per-parameter width is ``scale`` times the conditional posterior
    standard deviation read off finite differences (the largest step whose drop in log density
    stays below 5); points outside the support are redrawn in a shrinking ball.

    Returns
    -------
    z0 : ndarray (nwalkers, ndim)
    lp0 : ndarray (nwalkers,)
    """
    z_mode = np.asarray(z_mode, dtype=np.float64)
    ndim = z_mode.size
    lp_mode = post(z_mode[None])[0]
    steps = 10.0 ** -np.arange(1, 7)  # 0.1 ... 1e-6
    eye = np.eye(ndim)
    pts = z_mode + np.concatenate([s * sign * eye for s in steps for sign in (1.0, -1.0)])
    drop = lp_mode - post(pts).reshape(steps.size, 2, ndim)  # (step, side, param)
    sd = np.full(ndim, 1e-6)
    for j in range(ndim):
        for k, s in enumerate(steps):
            dj = drop[k, :, j]
            if np.all(np.isfinite(dj)) and dj.max() <= 5.0:
                sd[j] = s / np.sqrt(2.0 * max(dj.mean(), s * s / 2.0))  # flat: sd ~ 1
                break
    sd = scale * np.minimum(sd, 1.0)
    z0 = z_mode + sd * rng.standard_normal((nwalkers, ndim))
    lp0 = post(z0)
    for _ in range(60):
        bad = ~np.isfinite(lp0)
        if not bad.any():
            return z0, lp0
        sd = sd * 0.7
        z0[bad] = z_mode + sd * rng.standard_normal((int(bad.sum()), ndim))
        lp0[bad] = post(z0[bad])
    raise BadInput(
        f"could not place {nwalkers} walkers inside the support of {post.model.name} around "
        f"the posterior mode (it lies on the support's edge); check the priors and data"
    )


def moves():
    """Differential-evolution moves for correlated posteriors (Nelson et al. 2013,
    ter Braak and Vrugt 2008), as in emcee's "Using different moves" tutorial."""
    return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]


def block_seed(entropy: int, ensemble: int, start: int) -> int:
    """Seed of the block of ``ensemble`` starting at iteration ``start``: fixed by the run's
    entropy, so an interrupted and resumed run draws the same numbers as an uninterrupted one."""
    ss = np.random.SeedSequence(entropy, spawn_key=(ensemble, start))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def run_block(task):
    """Advance one ensemble by ``nsteps``: ``task = (post, coords, lp, nsteps, seed)``.

    Returns (chain (nsteps, W, ndim), log_prob (nsteps, W), accepted (W,)).
    """
    post, coords, lp, nsteps, seed = task
    nwalkers, ndim = coords.shape
    sampler = emcee.EnsembleSampler(nwalkers, ndim, post, vectorize=True, moves=moves())
    state = emcee.State(coords, log_prob=lp, random_state=np.random.RandomState(seed).get_state())
    sampler.run_mcmc(state, nsteps, progress=False, skip_initial_state_check=True)
    return sampler.get_chain(), sampler.get_log_prob(), sampler.backend.accepted.copy()


# ------------------------------------------------------------------ lagging walkers
def lag_threshold(ndim: int) -> float:
    """Log-density drop beyond which a point is outside the posterior's bulk: near a mode the
    drop from the maximum is ~ chi^2_ndim / 2, so a drop of chi2.isf(LAG_TAIL, ndim) / 2 (25 at
    6 parameters) has probability ~1e-9 per draw."""
    return float(chi2.isf(LAG_TAIL, ndim) / 2.0)


def lagging_walkers(lp: np.ndarray, ndim: int) -> np.ndarray:
    """Walkers (C, W) stuck in a minor mode: their median log density over the steps of ``lp``
    (C, n, W) lies more than half of :func:`lag_threshold` below the median walker's (a
    median over many steps varies far less than one draw; a false alarm only costs a longer
    burn-in).

    An ensemble started in a small ball at a local maximum of the mode search can leave one or
    two walkers there after the rest found the main mode (seen on nsr001 with the feedback
    model and a wide prior, while its grouped likelihood still returned NaN at extreme rates:
    one walker of 32 at 100 below the others, which no R-hat saw)."""
    med = np.median(lp, axis=1)  # (C, W)
    return med < np.median(med) - 0.5 * lag_threshold(ndim)


def replace_lagging(z, lp, lagging, rng):
    """Move each lagging walker of one ensemble (``z`` (W, ndim), ``lp`` (W,), ``lagging``
    (W,)) onto the position of a distinct randomly chosen other walker, when at most a quarter
    of the ensemble lags (a larger share is still burning in, and copying it onto a few walkers
    would collapse the ensemble). The draws before a replacement are burn-in
    (``diagnose(..., min_burn=)``). Returns new (z, lp) and the number moved."""
    bad = np.flatnonzero(lagging)
    if bad.size == 0 or bad.size > lagging.size // 4:
        return z, lp, 0
    src = rng.choice(np.flatnonzero(~lagging), size=bad.size, replace=False)
    z, lp = z.copy(), lp.copy()
    z[bad], lp[bad] = z[src], lp[src]
    return z, lp, int(bad.size)


def _lag_burn(lp: np.ndarray, ndim: int) -> int:
    """First step after which no walker's log density drops below the bulk (median of the
    second half) by more than :func:`lag_threshold`: the draws of a walker still climbing
    out of a minor mode are burn-in however short the autocorrelation time is."""
    n = lp.shape[1]
    low = lp < np.median(lp[:, n // 2 :]) - lag_threshold(ndim)  # (C, n, W)
    steps = np.flatnonzero(low.any(axis=(0, 2)))
    return int(steps[-1]) + 1 if steps.size else 0


# ------------------------------------------------------------------ diagnostics
@dataclass(frozen=True)
class Diagnostics:
    """Convergence figures of the chains at one check.

    ``tau`` (steps) is the integrated autocorrelation time per parameter, estimated on the
    kept part with the autocorrelation averaged over every walker of every ensemble (emcee's
    estimator). ``rhat`` and ``ess_bulk``/``ess_tail`` are ArviZ's rank-normalised split
    R-hat and ESS on the thinned draws laid out as the Fit's posterior: one chain per walker,
    draws in time order (:func:`walker_chains`). ``ensemble_rhat`` is the same R-hat with one
    chain per ensemble (its walkers pooled step by step, :func:`ensemble_pooled`): the
    ensembles start from independent mode searches, and it measures whether they agree.
    ``ensemble_medians`` (ensemble, parameter) and ``ensemble_lp`` (median log density per
    ensemble) show where each one sits. ``log_mass`` is each ensemble's estimated log posterior
    mass relative to the largest (:func:`log_mass`) and ``kept`` which ensembles the other
    figures and the posterior use (False: set aside in a minor mode, :data:`MINOR_MASS`).
    """

    n_steps: int
    burn: int
    thin: int
    tau: np.ndarray
    rhat: np.ndarray
    ess_bulk: np.ndarray
    ess_tail: np.ndarray
    ensemble_rhat: np.ndarray
    ensemble_medians: np.ndarray
    ensemble_lp: np.ndarray
    failed: tuple[str, ...]
    log_mass: np.ndarray
    kept: np.ndarray

    @property
    def converged(self) -> bool:
        return not self.failed


def walker_chains(a: np.ndarray) -> np.ndarray:
    """(C, n, W, ...) -> (C * W, n, ...): ArviZ's layout for ensemble samplers (as
    ``arviz.from_emcee``), one chain per walker (chain = ensemble * W + walker) and the draws in
    time order, so that split R-hat compares early with late steps and ESS sees each walker's
    autocorrelation."""
    c, n, w = a.shape[:3]
    return np.swapaxes(a, 1, 2).reshape(c * w, n, *a.shape[3:])


def ensemble_pooled(a: np.ndarray) -> np.ndarray:
    """(C, n, W, ...) -> (C, n * W, ...): one chain per ensemble, the draws step by step (draw
    = step * W + walker), so that a split still divides early from late steps."""
    c, n, w = a.shape[:3]
    return a.reshape(c, n * w, *a.shape[3:])


def integrated_time(z: np.ndarray) -> np.ndarray:
    """tau per parameter of chains z (C, L, W, ndim), autocorrelation averaged over walkers;
    inf where it is undefined (a walker that never moved)."""
    c, n, w, d = z.shape
    flat = np.swapaxes(z, 0, 1).reshape(n, c * w, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = emcee.autocorr.integrated_time(flat, quiet=True, tol=0)
    return np.where(np.isfinite(tau), tau, np.inf)


def _steps(tau: np.ndarray, n: int, factor: float) -> int:
    """ceil(factor * max tau), or n when tau is infinite."""
    t = float(np.max(tau))
    return int(np.ceil(factor * t)) if np.isfinite(t) else n


def split_rhat(x: np.ndarray) -> np.ndarray:
    """ArviZ's rank-normalised split R-hat of x (chain, draw, ndim) per parameter."""
    import arviz_stats as azs

    return np.asarray(azs.rhat(x, chain_axis=0, draw_axis=1))


def diagnose(z: np.ndarray, lp: np.ndarray, priors: Priors, names, min_burn: int = 0):
    """Burn-in, thinning and the convergence criteria (a :class:`Diagnostics`) for chains z
    (C, L, W, ndim) with log densities lp (C, L, W): length > 50 tau, R-hat (one chain per
    walker, split in time), bulk ESS, the ensembles' agreement and no lagging walker in the
    kept part. Burn-in is at least 2 tau, lasts until every walker has reached the bulk
    (:func:`_lag_burn`) and covers ``min_burn`` steps (walkers moved by
    :func:`replace_lagging` at that step).

    Ensembles in a minor mode are set aside: each ensemble's posterior mass is estimated from
    its kept draws (:func:`log_mass`), and one holding less than ``MINOR_MASS`` of the
    largest ensemble's mass, with its median log density more than ``MINOR_GAP`` below that
    ensemble's (so that the noise of one estimate cannot set aside an ensemble sitting in the
    same mode), is left out of every criterion and of the Fit's posterior
    (:attr:`Diagnostics.kept` says which remain; the posterior quantiles it could move by at
    most its share). The remaining ensembles disagree when their R-hat
    (:attr:`Diagnostics.ensemble_rhat`) reaches 1.01, or when one's median log density lies
    more than half of :func:`lag_threshold` below another's (a different mode of comparable
    mass); the message names both, and nothing is averaged. Fewer than two ensembles kept
    fail too (:data:`TOO_FEW`): their agreement cannot be checked."""
    c = z.shape[0]
    diag = _diagnose(z, lp, priors, names, min_burn)
    mass = np.array([log_mass(z[k, diag.burn :], lp[k, diag.burn :]) for k in range(c)])
    rel = mass - np.nanmax(mass) if np.isfinite(mass).any() else np.zeros(c)
    heaviest = int(np.nanargmax(mass)) if np.isfinite(mass).any() else 0
    below = diag.ensemble_lp[heaviest] - diag.ensemble_lp > MINOR_GAP
    kept = ~((rel < np.log(MINOR_MASS)) & below)  # NaN (no estimate) keeps the ensemble
    if kept.all():
        return replace(diag, log_mass=rel, kept=kept)
    sub = _diagnose(z[kept], lp[kept], priors, names, min_burn, np.flatnonzero(kept))
    med = np.full_like(diag.ensemble_medians, np.nan)
    med[kept], med[~kept] = sub.ensemble_medians, diag.ensemble_medians[~kept]
    ens_lp = np.where(kept, np.nan, diag.ensemble_lp)
    ens_lp[kept] = sub.ensemble_lp
    failed = sub.failed
    if kept.sum() < 2:
        failed += (
            f"{TOO_FEW}: only ensemble {int(np.argmax(kept))} of {c} is outside a minor mode, "
            "and the agreement of independent ensembles needs two; run more chains",
        )
    return replace(
        sub, ensemble_medians=med, ensemble_lp=ens_lp, log_mass=rel, kept=kept, failed=failed
    )


def log_mass(z: np.ndarray, lp: np.ndarray) -> float:
    """log of the posterior mass an ensemble explores, from its draws ``z`` (n, W, ndim) and
    their log densities ``lp`` (n, W) (unnormalised, in the sampling parametrisation): the
    Gelfand-Dey estimator with a normal density truncated to its 95% ellipsoid (DiCiccio,
    Kass, Raftery and Wasserman 1997, JASA 92:903),

        1 / Z = E_p[ q(z) / p~(z) ],   q = N(mean, cov) restricted to its 95% region / 0.95,

    mean and covariance those of the draws. NaN when the draws do not span every dimension
    (walkers that never moved)."""
    d = z.shape[-1]
    zs = z.reshape(-1, d)
    lps = lp.reshape(-1)
    ok = np.isfinite(lps)
    zs, lps = zs[ok], lps[ok]
    if zs.shape[0] <= 2 * d:
        return float("nan")
    mu = zs.mean(axis=0)
    cov = np.atleast_2d(np.cov(zs, rowvar=False))
    sign, logdet = np.linalg.slogdet(cov)
    if sign <= 0 or not np.isfinite(logdet):
        return float("nan")
    dev = zs - mu
    m = np.einsum("ij,ij->i", dev, np.linalg.solve(cov, dev.T).T)
    inside = m <= chi2.ppf(0.95, d)
    logq = -0.5 * (m + d * np.log(2 * np.pi) + logdet) - np.log(0.95)
    terms = np.where(inside, logq - lps, -np.inf)
    top = terms.max()
    if not np.isfinite(top):
        return float("nan")
    return float(-(top + np.log(np.mean(np.exp(terms - top)))))


def _diagnose(z, lp, priors, names, min_burn, labels=None):
    """:func:`diagnose` on the ensembles given, none set aside; ``labels``: their numbers in
    the messages (default 0, 1, ...)."""
    import arviz_stats as azs

    c, n, ndim = z.shape[0], z.shape[1], z.shape[-1]
    tau_all = integrated_time(z)
    burn = min(max(_steps(tau_all, n, 2.0), _lag_burn(lp, ndim)), n // 2)
    tau = integrated_time(z[:, burn:]) if n - burn >= 8 else tau_all
    # a too-short chain keeps half (and fails the length test)
    burn = min(max(burn, _steps(tau, n, 2.0)), n // 2)
    burn = max(burn, min_burn)  # a move is followed by a whole block (>= 100 steps)
    t = float(np.max(tau))
    thin = max(1, min(int(t // 2) if np.isfinite(t) else n, (n - burn) // 8))  # >= 8 per walker
    kept = priors.from_unconstrained(z[:, burn::thin])[0]  # (C, n_kept, W, ndim)
    x = walker_chains(kept)
    rhat = split_rhat(x)
    ess_b = np.asarray(azs.ess(x, method="bulk", chain_axis=0, draw_axis=1))
    ess_t = np.asarray(azs.ess(x, method="tail", prob=(0.05, 0.95), chain_axis=0, draw_axis=1))
    ens_rhat = split_rhat(ensemble_pooled(kept))
    ens_med = np.median(kept, axis=(1, 2))  # (C, ndim)
    ens_lp = np.median(lp[:, burn:], axis=(1, 2))  # (C,)
    failed = []
    kept_steps = n - burn
    j = int(np.argmax(tau))
    if not kept_steps > TAU_FACTOR * tau[j]:
        failed.append(
            f"length: {kept_steps} steps kept after burn-in, not > {TAU_FACTOR} tau = "
            f"{TAU_FACTOR * tau[j]:.0f} (tau = {tau[j]:.1f} for {names[j]})"
        )
    j = _worst(rhat, np.inf)
    if not rhat[j] < RHAT_MAX:
        failed.append(f"R-hat: {rhat[j]:.4f} for {names[j]}, not < {RHAT_MAX}")
    j = int(np.nanargmin(np.where(np.isfinite(ess_b), ess_b, -np.inf)))
    if not ess_b[j] >= ESS_MIN:
        failed.append(f"bulk ESS: {ess_b[j]:.0f} for {names[j]}, not >= {ESS_MIN}")
    labels = np.arange(z.shape[0]) if labels is None else labels
    disagree = _disagreement(ens_rhat, ens_med, ens_lp, names, ndim, labels) if c > 1 else ""
    if disagree:
        failed.append(disagree)
    lag = lagging_walkers(lp[:, burn:], ndim)
    if lag.any():
        failed.append(
            f"lagging walkers: {int(lag.sum())} walker(s) with median log density more than "
            f"{lag_threshold(ndim):.0f} below the others (stuck in a minor mode)"
        )
    none = np.zeros(c), np.ones(c, dtype=bool)  # log_mass, kept: set by diagnose
    return Diagnostics(
        n, burn, thin, tau, rhat, ess_b, ess_t, ens_rhat, ens_med, ens_lp, tuple(failed), *none
    )


def _worst(rhat: np.ndarray, fill: float) -> int:
    """Index of the largest R-hat, a non-finite one counting as ``fill``."""
    return int(np.argmax(np.where(np.isfinite(rhat), rhat, fill)))


def _disagreement(ens_rhat, ens_med, ens_lp, names, ndim, labels) -> str:
    """The 'ensembles disagree' criterion's message, or '' when they agree (ensembles named by
    ``labels``)."""
    low, high = int(np.argmin(ens_lp)), int(np.argmax(ens_lp))
    gap = float(ens_lp[high] - ens_lp[low])
    j = _worst(ens_rhat, np.inf)
    if ens_rhat[j] < RHAT_MAX and gap <= 0.5 * lag_threshold(ndim):
        return ""
    medians = ", ".join(f"{m:.4g}" for m in ens_med[:, j])
    return (
        f"ensembles disagree: R-hat between the {ens_med.shape[0]} ensembles "
        f"{ens_rhat[j]:.4f} for {names[j]} (ensemble medians {medians}); median log density "
        f"of ensemble {labels[low]} is {gap:.1f} below ensemble {labels[high]}'s"
    )


def next_length(diag: Diagnostics, max_steps: int) -> int:
    """Total chain length to aim for next: enough for 50 tau after a 2 tau burn-in with a 20%
    margin (tau estimates from short chains run low), else half as long again."""
    n = diag.n_steps
    want = _steps(diag.tau, max_steps, 1.2 * (TAU_FACTOR + 2))
    return min(max_steps, max(want, n + max(100, n // 2)))


# ------------------------------------------------------------------ checkpoint file
class Checkpoint:
    """A resumable run in one HDF5 file, one group ``ensemble_<k>`` per ensemble in emcee's
    :class:`~emcee.backends.HDFBackend` layout (readable with
    ``emcee.backends.HDFBackend(path, name="ensemble_0", read_only=True)``; the chains are in
    the sampling parametrisation ``z``), plus the run's fingerprint and seed in the file's
    attributes.

    The whole file is rewritten after every block to a temporary file in the same folder and
    renamed over the old one (os.replace), so a process killed at any moment (SIGKILL
    included) leaves the previous complete checkpoint. emcee's own per-step HDF5 writes would
    be slower and can leave a corrupt file when killed mid-write.
    """

    def __init__(self, path, fingerprint: str):
        self.path = Path(path)
        self.fingerprint = fingerprint
        parent = self.path.parent if str(self.path.parent) else Path(".")
        if not parent.is_dir():
            raise BadInput(f"backend folder {parent} does not exist; create it first")
        if not os.access(parent, os.W_OK):
            raise BadInput(f"backend folder {parent} is not writable; choose another path")
        if self.path.exists() and not self.path.is_file():
            raise BadInput(f"backend path {self.path} exists and is not a file")

    def load(self):
        """(entropy, z (C, L, W, d), lp (C, L, W), accepted (C, W), last_move) or None if no
        file; ``last_move`` is the step at which lagging walkers were last moved (0: never)."""
        import h5py

        if not self.path.exists():
            return None
        try:
            with h5py.File(self.path, "r") as f:
                found = f.attrs.get("cardiotone_fingerprint")
                if found != self.fingerprint:
                    raise BadInput(
                        f"backend {self.path} holds a different run (model, data, priors, "
                        "nwalkers or chains differ); delete it or pass another path"
                    )
                entropy = int(f.attrs["cardiotone_entropy"])
                groups = sorted(
                    (k for k in f if k.startswith("ensemble_")), key=lambda k: int(k.split("_")[1])
                )
                it = [int(f[g].attrs["iteration"]) for g in groups]
                n = min(it)
                z = np.stack([f[g]["chain"][:n] for g in groups])
                lp = np.stack([f[g]["log_prob"][:n] for g in groups])
                acc = np.stack([f[g]["accepted"][...] for g in groups])
                last_move = int(f.attrs.get("cardiotone_last_move", 0))
        except OSError as exc:
            raise BadInput(
                f"backend {self.path} cannot be read ({exc}); delete it to start afresh"
            ) from None
        return entropy, z, lp, acc, last_move

    def save(self, entropy: int, z, lp, accepted, meta: dict, last_move: int = 0):
        """Write the whole run atomically (temporary file, then os.replace)."""
        import h5py

        c, n, w, d = z.shape
        with atomic_path(self.path) as tmp:
            for k in range(c):
                backend = emcee.backends.HDFBackend(tmp, name=f"ensemble_{k}")
                backend.reset(w, d)
                backend.grow(n, None)
                with backend.open("a") as f:
                    g = f[backend.name]
                    g["chain"][...] = z[k]
                    g["log_prob"][...] = lp[k]
                    g["accepted"][...] = accepted[k]
                    g.attrs["iteration"] = n
            with h5py.File(tmp, "a") as f:
                f.attrs["cardiotone_fingerprint"] = self.fingerprint
                f.attrs["cardiotone_entropy"] = str(entropy)
                f.attrs["cardiotone_run"] = json.dumps(meta)
                f.attrs["cardiotone_last_move"] = int(last_move)
