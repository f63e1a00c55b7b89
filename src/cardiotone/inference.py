"""Bayesian fitting of any cardiotone model with emcee: :func:`fit`, :class:`Fit`,
:func:`load_fit`, :func:`compare`.

The procedure
-------------
1. Priors (:mod:`cardiotone.priors`): the defaults, overridden by name; the sampling
   parametrisation maps each parameter to the real line through its prior's support.
2. Start: ``max(3, chains)`` independent global searches for the posterior mode in that
   parametrisation (:func:`cardiotone._mcmc.find_mode`: scipy's differential evolution, each
   from a population of 64 of 512 prior draws inside the support plus the model's
   data-informed candidates ``model.start_candidates``; the best end point refined by
   Nelder-Mead). Ensemble k starts at the end point of search k (best first), in a small
   ball (a tenth of the conditional posterior width) with every walker inside the support:
   the ensembles start apart, so a search that ended in another mode shows up as ensembles
   that disagree (next step) instead of being averaged away. A search whose end lies more
   than the lag threshold (below) under the best end is a known minor mode, which an
   ensemble started there could not leave: that ensemble starts at the best end instead.
3. Sampling: emcee's EnsembleSampler (``vectorize=True``) with differential-evolution moves
   (DEMove 0.8 + DESnookerMove 0.2), in blocks until converged: after discarding a burn-in of
   >= 2 tau, the kept chain is longer than 50 tau for every parameter (integrated
   autocorrelation time, walker-averaged), the rank-normalised split R-hat (one chain per
   walker, split in time) is < 1.01, the bulk ESS >= 400, the ensembles agree (their R-hat,
   one chain per ensemble, < 1.01 and no ensemble's median log density more than half of
   chi2.isf(1e-9, ndim) / 2 below another's) and no walker lags in a minor mode (its median
   log density more than that below the others'); or ``max_steps`` steps per
   ensemble, with a :class:`ConvergenceWarning` naming the criteria that failed. Draws are
   thinned by tau/2. Between blocks, lagging walkers (at most a quarter of an ensemble) are
   moved onto other walkers' positions and the burn-in then covers that step; the burn-in
   also lasts until every walker's log density has reached the bulk. The number moved is in
   the provenance (``sampler.lagging_walkers_moved``).
4. Minor modes: an ensemble whose estimated posterior mass (Gelfand-Dey, from its own draws)
   is below 1e-3 of the largest ensemble's sits in a minor mode. It is set aside: the
   criteria of step 3 and the posterior use the other ensembles, and
   ``Convergence.set_aside`` and ``ensemble_log_mass`` (and the report) say which and how
   small. Leaving it out moves no posterior probability by more than its share. Ensembles in
   modes of comparable mass are never set aside: they disagree, and the fit does not
   converge.

Chain layout of :attr:`Fit.posterior`
--------------------------------------
ArviZ's layout for ensemble samplers, as ``arviz.from_emcee`` writes it: ``chain`` is one
walker (chain = ensemble * nwalkers + walker, with coordinates ``ensemble`` and ``walker``)
and ``draw`` the kept, thinned steps in time order (coordinate ``step``: the sampler
iteration). So ``arviz.rhat(fit.posterior)`` is the split R-hat that compares the first and
second halves of every walker's run with each other and across walkers, and
``arviz.ess(fit.posterior)`` sees each walker's autocorrelation; both give exactly the
figures in :attr:`Fit.convergence` and the report. (Walkers of one ensemble are not
independent; the ensembles are, and ``Convergence.ensemble_rhat`` compares them.) Fits saved
with the earlier walker-major layout (one chain per ensemble) are refused by
:func:`load_fit`.

Parallel runs
-------------
``pool`` (anything with a ``map``, e.g. ``multiprocessing.Pool``) runs the ensembles' blocks in
parallel; emcee itself ignores a pool with ``vectorize=True``. Set ``OMP_NUM_THREADS=1`` in the
environment of the workers so that numpy's threads do not oversubscribe the cores.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import time
import warnings
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import numpy as np

from . import _mcmc
from . import priors as _priors
from ._validate import as_rng
from .errors import BadInput, TooFewIntervals
from .fitresult import CHAIN_LAYOUT, Convergence, ConvergenceWarning, Fit, _datatree, _jsonable
from .fitresult import LooWarning as LooWarning  # re-exported: documented in fitresult
from .fitresult import compare as compare
from .fitresult import load_fit as load_fit
from .records import RRSeries

__all__ = ["MIN_INTERVALS", "fit"]  # Fit, load_fit, compare, ...: cardiotone.fitresult

MIN_INTERVALS = 10
INITIAL_BLOCK = 500
_DEPENDENCIES = (
    "numpy", "scipy", "pandas", "emcee", "arviz", "arviz-base", "arviz-stats", "xarray",
    "h5py", "h5netcdf",
)  # fmt: skip


# ---------------------------------------------------------------------------------- fit
def fit(
    model,
    data: RRSeries,
    *,
    priors: Mapping | None = None,
    nwalkers: int | None = None,
    chains: int = 4,
    max_steps: int = 20_000,
    rng=None,
    progress: bool = True,
    backend=None,
    pool=None,
    max_loglik_bytes: int = 2**29,
) -> Fit:
    """Sample the posterior of ``model``'s parameters given ``data`` (see the module notes).

    Parameters
    ----------
    model : cardiotone.models.Model
        Any model following the contract (e.g. ``ConstantRates()``).
    data : RRSeries
        At least ``MIN_INTERVALS`` intervals beyond the model's conditioning intervals.
    priors : mapping of parameter name -> frozen scipy.stats distribution, optional
        Overrides of the defaults of :mod:`cardiotone.priors`.
    nwalkers : int, optional
        Walkers per ensemble, default max(32, 4 * ndim); at least 2 * ndim.
    chains : int
        Independent ensembles (>= 2), each separately seeded and started from its own mode
        search; the between-ensemble R-hat compares them.
    max_steps : int
        Largest chain length per walker; reaching it unconverged warns.
    rng : None, int or numpy Generator
        Seeds everything (mode search, balls, every block).
    progress : bool
        A tqdm bar (on stderr) once a run lasts more than a second; False is silent.
    backend : str or Path, optional
        HDF5 file of a resumable run: if it holds the same run (model, data, priors, nwalkers,
        chains) the sampler continues from the stored chains, with the stored seed, so an
        interrupted run ends exactly as an uninterrupted one would.
    pool : object with ``map``, optional
        Runs the ensembles' blocks in parallel (set OMP_NUM_THREADS=1 for its workers).
    max_loglik_bytes : int
        Cap on the size of the pointwise log-likelihood group (float64), reached by using an
        evenly spaced subset of the draws: 512 MiB holds ~630 draws of a 24 h record (~1e5
        intervals), enough for PSIS-LOO, and keeps a saved fit well under 2 GB.

    Returns
    -------
    Fit

    Raises
    ------
    BadInput
        Data the model cannot use, unknown prior names, priors with no mass in the support,
        a bad backend path or bad settings. TooFewIntervals (a BadInput) for short data.

    Warns
    -----
    ConvergenceWarning
        ``max_steps`` reached before convergence; the message names the failed criteria.
    """
    t_start = time.perf_counter()
    model.check_data(data)
    model = model.bind(data)
    used = len(data) - model.n_conditioning
    if used < MIN_INTERVALS:
        raise TooFewIntervals(
            f"fitting {model.name} needs at least {MIN_INTERVALS} intervals beyond the "
            f"{model.n_conditioning} it conditions on; {data!r} has {len(data)}"
        )
    median = float(np.median(data.rr))
    if not 0.05 < median < 10.0:
        raise BadInput(
            f"the median RR of {data!r} is {median:g}; RR intervals must be in seconds "
            "(a value this size suggests milliseconds or samples)"
        )
    pri = _priors.resolve(model, priors)
    ndim = model.ndim
    nwalkers = max(32, 4 * ndim) if nwalkers is None else _int(nwalkers, "nwalkers")
    if nwalkers < 2 * ndim:
        raise BadInput(f"nwalkers={nwalkers} must be at least 2 * ndim = {2 * ndim}")
    chains = _int(chains, "chains")
    if chains < 2:
        raise BadInput(f"chains={chains} must be >= 2 (R-hat compares independent ensembles)")
    max_steps = _int(max_steps, "max_steps")
    if max_steps < 50:
        raise BadInput(f"max_steps={max_steps} must be >= 50")
    post = _mcmc.LogPosterior(model, data, pri)
    spec = _model_spec(model)
    fingerprint = hashlib.sha256(
        json.dumps([spec, data.sha256, pri.to_json(), nwalkers, chains]).encode()
    ).hexdigest()
    ckpt = _mcmc.Checkpoint(backend, fingerprint) if backend is not None else None
    stored = ckpt.load() if ckpt is not None else None

    if stored is not None and stored[1].shape[1] > 0:
        entropy, z, lp, accepted, last_move = stored
        start = {"resumed_at_step": int(z.shape[1])}
    else:
        entropy = _entropy(rng)
        mode_rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(2**32,)))
        z_ends, lp_ends = _mcmc.find_mode(post, mode_rng, restarts=max(3, chains))
        # ensemble k starts at search k's end point, unless that end lies more than the lag
        # threshold below the best one: it is then known to be a minor mode (posterior mass
        # ~e^-25 of the best's at 6 parameters) that an ensemble started there cannot leave, and
        # the ensemble starts at the best end instead (recorded in ensemble_starts). Searches
        # ending in comparable modes still start separate ensembles, which then disagree.
        minor = lp_ends < lp_ends[0] - _mcmc.lag_threshold(ndim)
        starts = [0 if minor[k % len(z_ends)] else k % len(z_ends) for k in range(chains)]
        balls = [_mcmc.initial_ball(post, z_ends[k], nwalkers, mode_rng) for k in starts]
        z = np.stack([b[0] for b in balls])[:, None]  # the ball as step "-1", dropped below
        lp = np.stack([b[1] for b in balls])[:, None]
        accepted = np.zeros((chains, nwalkers))
        last_move = 0
        ends = pri.from_unconstrained(z_ends)[0]
        start = {
            "mode": dict(zip(model.param_names, map(float, ends[0]), strict=True)),
            "mode_log_density": float(lp_ends[0]),
            "ensemble_starts": [
                {"search": k, "log_density": float(lp_ends[k]),
                 **dict(zip(model.param_names, map(float, ends[k]), strict=True))}
                for k in starts
            ],
        }  # fmt: skip
    z, lp, accepted, diag, moved = _sample(
        post, z, lp, accepted, last_move, entropy, max_steps, progress, pool, ckpt,
        meta={"model": spec, "record": data.record, "priors": pri.describe()},
        fresh="mode" in start,
    )  # fmt: skip
    wall = time.perf_counter() - t_start
    if not diag.converged:
        warnings.warn(
            ConvergenceWarning(
                f"{model.name} on {data!r} did not converge in max_steps={max_steps}: "
                + "; ".join(diag.failed)
            ),
            stacklevel=2,
        )
    names = model.param_names
    conv = Convergence(
        converged=diag.converged,
        failed=diag.failed,
        n_steps=int(z.shape[1]),
        burn=diag.burn,
        thin=diag.thin,
        n_draws=int(nwalkers * len(range(diag.burn, z.shape[1], diag.thin))),
        nwalkers=nwalkers,
        chains=chains,
        tau=_named(names, diag.tau),
        rhat=_named(names, diag.rhat),
        ess_bulk=_named(names, diag.ess_bulk),
        ess_tail=_named(names, diag.ess_tail),
        wall_time_s=wall,
        ess_per_s=float(np.min(diag.ess_bulk) / wall),
        ensemble_rhat=_named(names, diag.ensemble_rhat),
        ensemble_medians={p: diag.ensemble_medians[:, j].tolist() for j, p in enumerate(names)},
        ensemble_lp=diag.ensemble_lp.tolist(),
        ensemble_log_mass=diag.log_mass.tolist(),
        set_aside=tuple(int(k) for k in np.flatnonzero(~diag.kept)),
    )
    provenance = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": _versions(),
        "model": spec,
        "likelihood": _likelihood_of(model, data),
        "priors": pri.describe(),
        "priors_json": pri.to_json(),
        "data": _data_info(data),
        "sampler": {
            "nwalkers": nwalkers,
            "chains": chains,
            "max_steps": max_steps,
            "moves": "emcee DEMove 0.8 + DESnookerMove 0.2, vectorize=True",
            "parametrisation": dict(zip(names, pri.kinds, strict=True)),
            "seed_entropy": str(entropy),
            "backend": None if backend is None else str(backend),
            "chain_layout": CHAIN_LAYOUT,
            "lagging_walkers_moved": moved,
            **start,
        },
        "convergence": conv.to_dict(),
        "wall_time_s": wall,
    }
    tree = _datatree(model, data, pri, z, lp, diag, max_loglik_bytes, provenance)
    return Fit(posterior=tree, model=model, data=data, priors=pri, convergence=conv)


def _sample(post, z, lp, accepted, last_move, entropy, max_steps, progress, pool, ckpt, meta,
            fresh):  # fmt: skip
    """Run blocks until converged or max_steps; returns (z, lp, accepted, diagnostics, number
    of lagging walkers moved in this call). ``last_move``: the step at which walkers were last
    moved (burn-in covers it).

    With ``fresh`` the first "step" of z/lp is the initial ball, which is dropped."""
    from tqdm.auto import tqdm

    mapper = map if pool is None else pool.map
    names = post.model.param_names
    chains = z.shape[0]
    n_done = 0 if fresh else z.shape[1]
    moved = 0
    target = min(max_steps, INITIAL_BLOCK) if fresh else None
    bar = tqdm(total=chains * max_steps, disable=not progress, delay=1.0, unit="step",
               desc=f"fit {post.model.name}", leave=False)  # fmt: skip
    bar.update(chains * n_done)
    try:
        while True:
            if target is None:
                diag = _mcmc.diagnose(z, lp, post.priors, names, min_burn=last_move)
                if diag.converged or n_done >= max_steps:
                    return z, lp, accepted, diag, moved
                target = _mcmc.next_length(diag, max_steps)
                bar.set_postfix_str(diag.failed[0].split(":")[0], refresh=False)
            n = target - n_done
            starts, m = _restarts(z, lp, entropy, n_done, fresh)
            if m:
                moved, last_move = moved + m, n_done
            tasks = [
                (post, *starts[k], n, _mcmc.block_seed(entropy, k, n_done)) for k in range(chains)
            ]
            results = []
            for res in mapper(_mcmc.run_block, tasks):
                results.append(res)
                bar.update(n)
            z_new = np.stack([r[0] for r in results])
            lp_new = np.stack([r[1] for r in results])
            if fresh:
                z, lp, fresh = z[:, :0], lp[:, :0], False
            z = np.concatenate([z, z_new], axis=1)
            lp = np.concatenate([lp, lp_new], axis=1)
            accepted = accepted + np.stack([r[2] for r in results])
            n_done, target = target, None
            if ckpt is not None:
                ckpt.save(entropy, z, lp, accepted, meta, last_move)
    finally:
        bar.close()


def _restarts(z, lp, entropy, n_done, fresh):
    """Each ensemble's starting (z, lp) for the next block and the number of walkers moved:
    its last state, with walkers that lag in a minor mode over the last steps moved onto
    other walkers (:func:`_mcmc.replace_lagging`; a function of the stored chains and the
    seed, so a resumed run moves the same walkers)."""
    last = [(z[k, -1], lp[k, -1]) for k in range(z.shape[0])]
    if fresh:
        return last, 0
    lagging = _mcmc.lagging_walkers(lp[:, -_mcmc.LAG_WINDOW :], z.shape[-1])
    out, moved = [], 0
    for k, (zk, lpk) in enumerate(last):
        rng = np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=(k, n_done, 1)))
        zk, lpk, m = _mcmc.replace_lagging(zk, lpk, lagging[k], rng)
        out.append((zk, lpk))
        moved += m
    return out, moved


# ------------------------------------------------------------------------ helpers
def _int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise BadInput(f"{name}={value!r} must be an integer")
    return int(value)


def _entropy(rng) -> int:
    """The run's seed entropy: the int seed itself, or drawn from a Generator / fresh."""
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return int(rng)
    if rng is None:
        return int(np.random.SeedSequence().entropy)
    return int(as_rng(rng).integers(0, 2**63))


def _named(names, values) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


def _model_spec(model) -> dict[str, Any]:
    cls = type(model)
    return {
        "class": f"{cls.__module__}.{cls.__qualname__}",
        "config": model.config(),
        "param_names": list(model.param_names),
        "n_conditioning": int(model.n_conditioning),
    }


def _likelihood_of(model, data) -> dict[str, str]:
    choice = getattr(model, "likelihood_for", None)
    if choice is None:
        return {"likelihood": str(model.config().get("likelihood", "")), "reason": ""}
    c = choice(data)
    return {"likelihood": c.likelihood, "reason": c.reason}


def _data_info(data: RRSeries) -> dict[str, Any]:
    return {
        "record": data.record,
        "db": data.db,
        "n": len(data),
        "sha256": data.sha256,
        "fs": data.fs,
        "resolution": data.resolution,
        "window": data.meta.get("window"),
        "meta": json.loads(json.dumps(dict(data.meta), default=_jsonable)),
        "cleaning": None if data.cleaning is None else data.cleaning.to_dict(),
    }


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("cardiotone", *_DEPENDENCIES):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out
