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
   that disagree (next step) instead of being averaged away.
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
from dataclasses import asdict, dataclass
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from . import _mcmc
from . import priors as _priors
from ._io import atomic_path
from ._validate import as_rng
from .errors import BadInput, OutputExists, TooFewIntervals
from .records import CleaningReport, RRSeries

__all__ = [
    "MIN_INTERVALS",
    "Convergence",
    "ConvergenceWarning",
    "Fit",
    "LooWarning",
    "compare",
    "fit",
    "load_fit",
]

MIN_INTERVALS = 10
INITIAL_BLOCK = 500
HDI_PROB = 0.94
K_BAD = 0.7  # Pareto k above which PSIS-LOO of a point is unreliable
_DEPENDENCIES = (
    "numpy", "scipy", "pandas", "emcee", "arviz", "arviz-base", "arviz-stats", "xarray",
    "h5py", "h5netcdf",
)  # fmt: skip


LOO_DRAWS = 4000
"""Posterior draws on which the pointwise log likelihood is stored for PSIS-LOO (all draws
stay in the posterior group): enough for stable Pareto-k estimates, and it keeps a
1000-interval fit.nc near 30 MB instead of ~115 MB."""


CHAIN_LAYOUT = (
    "chain = walker (ensemble * nwalkers + walker; coordinates 'ensemble' and 'walker'); "
    "draw = kept step in time order (coordinate 'step')"
)
"""The layout of :attr:`Fit.posterior` (ArviZ's for ensemble samplers), stored in the
provenance and the posterior group's attributes; :func:`load_fit` refuses other layouts."""


class ConvergenceWarning(UserWarning):
    """The sampler stopped at ``max_steps`` before every convergence criterion was met."""


class LooWarning(UserWarning):
    """PSIS-LOO is unreliable for many intervals (Pareto k > 0.7)."""


@dataclass(frozen=True)
class Convergence:
    """Convergence figures of a fit (per parameter where a dict).

    ``n_steps`` is the chain length per walker, ``burn``/``thin`` what was discarded and the
    thinning, ``n_draws`` the kept draws per ensemble (walkers x thinned steps), ``tau`` the
    integrated autocorrelation time in steps, ``failed`` the criteria not met (empty if
    converged), ``ess_per_s`` the smallest bulk ESS over the wall time. ``rhat`` is split
    R-hat with one chain per walker (draws in time order), ``ensemble_rhat`` the same with one
    chain per ensemble, ``ensemble_medians`` each ensemble's posterior median per parameter and
    ``ensemble_lp`` each ensemble's median log density: the ensembles start from independent
    mode searches, and these show whether they found the same mode.
    """

    converged: bool
    failed: tuple[str, ...]
    n_steps: int
    burn: int
    thin: int
    n_draws: int
    nwalkers: int
    chains: int
    tau: dict[str, float]
    rhat: dict[str, float]
    ess_bulk: dict[str, float]
    ess_tail: dict[str, float]
    wall_time_s: float
    ess_per_s: float
    ensemble_rhat: dict[str, float]
    ensemble_medians: dict[str, list[float]]
    ensemble_lp: list[float]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["failed"] = list(self.failed)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> Convergence:
        return cls(**{**d, "failed": tuple(d["failed"])})

    def __str__(self) -> str:
        status = "converged" if self.converged else "NOT converged: " + "; ".join(self.failed)
        return (
            f"{status}\n{self.chains} ensembles x {self.nwalkers} walkers x {self.n_steps} steps"
            f" (burn {self.burn}, thin {self.thin}); max tau {max(self.tau.values()):.1f}, "
            f"max R-hat {max(self.rhat.values()):.4f} (between ensembles "
            f"{max(self.ensemble_rhat.values()):.4f}), min bulk ESS "
            f"{min(self.ess_bulk.values()):.0f}; {self.wall_time_s:.1f} s "
            f"({self.ess_per_s:.0f} ESS/s)"
        )


@dataclass(frozen=True, eq=False)
class Fit:
    """The result of :func:`fit`.

    Attributes
    ----------
    posterior : xarray.DataTree
        ArviZ DataTree with groups ``posterior`` (parameters and the model's derived
        quantities, e.g. P_sym, P_int, P_vag [21], mean_rr, mean_hr), ``log_likelihood``
        (variable ``rr``, pointwise per interval, on a thinned subset of the draws so that it
        stays under ``max_loglik_bytes``), ``observed_data``, ``sample_stats`` (``lp``, the
        log posterior density in the model's parameters up to a constant, and
        ``acceptance``, the walker's acceptance rate over the thinning window), and the
        provenance in ``posterior.attrs``.
    model, data, priors, convergence
        The model fitted, the RRSeries, the :class:`~cardiotone.priors.Priors` and the
        :class:`Convergence` figures.
    """

    posterior: Any
    model: Any
    data: RRSeries
    priors: _priors.Priors
    convergence: Convergence

    @property
    def provenance(self) -> dict[str, Any]:
        """Model, likelihood, priors, data identity, versions, seed, convergence, wall time."""
        return json.loads(self.posterior.attrs["cardiotone_provenance"])

    def __repr__(self) -> str:
        ok = "converged" if self.convergence.converged else "not converged"
        return f"Fit({self.model!r}, {self.data!r}, {ok})"

    def summary(self):
        """pandas DataFrame per parameter and derived quantity: mean, median, sd, 94% HDI
        (``hdi94_lb``, ``hdi94_ub``), ``ess_bulk``, ``ess_tail``, ``r_hat``, ``mcse_mean``
        and ``tau`` (steps; NaN for derived quantities)."""
        import arviz as az

        table = az.summary(self.posterior, ci_prob=HDI_PROB, ci_kind="hdi", round_to="none")
        median = self.posterior["posterior"].to_dataset().median(dim=("chain", "draw"))
        table.insert(1, "median", [float(median[v]) for v in table.index])
        table["tau"] = [self.convergence.tau.get(v, np.nan) for v in table.index]
        cols = ["mean", "median", "sd", "hdi94_lb", "hdi94_ub", "ess_bulk", "ess_tail", "r_hat"]
        return table[[*cols, "mcse_mean", "tau"]]

    def prior_edges(self, *, tail: float = 0.005, share: float = 0.05) -> dict[str, dict]:
        """Parameters whose posterior piles against an edge of their prior: at least ``share``
        of the draws lie in the prior's outermost ``tail`` of probability at one end. There
        the prior, not the data, bounds the posterior, and the summary's median and HDI are
        the prior's doing.

        Returns
        -------
        dict
            ``{name: {"edge": "lower" | "upper", "share": fraction of draws, "prior": the
            prior's description}}``, empty when no posterior reaches an edge.
        """
        post = self.posterior["posterior"]
        out = {}
        for name in self.model.param_names:
            dist = self.priors[name]
            u = dist.cdf(post[name].values.ravel())
            for edge, frac in (("lower", np.mean(u < tail)), ("upper", np.mean(u > 1 - tail))):
                if frac >= share:
                    out[name] = {
                        "edge": edge,
                        "share": float(frac),
                        "prior": _priors.describe(dist),
                    }
        return out

    def draws(self) -> np.ndarray:
        """Posterior draws of the parameters, shape (chains * draws, ndim) in
        ``model.param_names`` order."""
        post = self.posterior["posterior"]
        return np.stack([post[p].values.ravel() for p in self.model.param_names], axis=-1)

    def loo(self, *, intervals=None):
        """PSIS-LOO (arviz.loo) on the stored pointwise log likelihood; ``intervals`` selects
        interval indices (as in the ``interval`` coordinate). Returns ArviZ's ELPDData."""
        import arviz as az
        import xarray as xr

        ll = self.posterior["log_likelihood"].to_dataset()
        if intervals is not None:
            ll = ll.sel(interval=np.asarray(intervals))
        post = self.posterior["posterior"].to_dataset().sel(draw=ll["draw"])
        tree = xr.DataTree.from_dict({"posterior": post, "log_likelihood": ll})
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*Pareto.*", category=UserWarning)
            return az.loo(tree, pointwise=True, var_name="rr")

    def save(self, path, *, overwrite: bool = False) -> Path:
        """Write the posterior DataTree to NetCDF (h5netcdf) atomically: a temporary file in
        the same folder, then os.replace.

        Raises
        ------
        OutputExists
            ``path`` exists and ``overwrite`` is False.
        BadInput
            The folder does not exist or cannot be written.
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise OutputExists(f"{path} exists; pass overwrite=True or choose another path")
        parent = path.parent
        if not parent.is_dir():
            raise BadInput(f"cannot save the fit to {path}: folder {parent} does not exist")
        try:
            with atomic_path(path) as tmp:
                self.posterior.to_netcdf(tmp, engine="h5netcdf")
        except OSError as exc:
            raise BadInput(f"cannot save the fit to {path}: {exc.strerror or exc}") from None
        return path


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
        Independent ensembles (>= 2), each separately seeded; R-hat compares them.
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
        starts = [k % len(z_ends) for k in range(chains)]  # ensemble k: search k's end point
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


# ----------------------------------------------------------------------- DataTree
def _datatree(model, data, pri, z, lp, diag, max_loglik_bytes, provenance):
    import xarray as xr

    burn, thin = diag.burn, diag.thin
    ensembles, _, nwalkers, _ = z.shape
    chains = ensembles * nwalkers  # one ArviZ chain per walker
    zk = z[:, burn::thin]
    x, logj = pri.from_unconstrained(zk)
    xw = _mcmc.walker_chains(x)  # (C * W, n_kept, ndim), draws in time order
    n_draws = xw.shape[1]
    steps = np.arange(burn, z.shape[1], thin)
    coords = {
        "chain": np.arange(chains),
        "draw": np.arange(n_draws),
        "ensemble": ("chain", np.repeat(np.arange(ensembles), nwalkers)),
        "walker": ("chain", np.tile(np.arange(nwalkers), ensembles)),
        "step": ("draw", steps),
    }
    dims = ("chain", "draw")
    variables = {p: (dims, xw[..., j]) for j, p in enumerate(model.param_names)}
    for name, val in model.derived(xw).items():
        variables[name] = (dims, np.asarray(val, dtype=np.float64))
    post = xr.Dataset(variables, coords=coords, attrs={"chain_layout": CHAIN_LAYOUT})

    moved = np.zeros(z.shape[:3])
    moved[:, 1:] = np.any(z[:, 1:] != z[:, :-1], axis=-1)
    cum = np.concatenate([np.zeros((ensembles, 1, nwalkers)), np.cumsum(moved, axis=1)], axis=1)
    lo = np.maximum(steps + 1 - thin, 1)
    window = np.maximum(steps + 1 - lo, 1)
    acc = (cum[:, steps + 1] - cum[:, lo]) / window[None, :, None]
    stats = xr.Dataset(
        {
            "lp": (dims, _mcmc.walker_chains(lp[:, burn::thin] - logj)),
            "acceptance": (dims, _mcmc.walker_chains(acc)),
        },
        coords=coords,
    )

    n0 = model.n_conditioning
    keep = np.asarray(model.modelled(data), dtype=bool)  # intervals the likelihood models
    n_ll = int(keep.sum())
    # at most LOO_DRAWS draws in all (PSIS-LOO needs no more) and max_loglik_bytes of memory
    cap = min(n_draws, LOO_DRAWS // chains, max_loglik_bytes // (8 * n_ll * chains))
    per_chain = int(max(1, cap))
    idx = np.unique(np.linspace(0, n_draws - 1, per_chain).round().astype(int))
    ll = np.empty((chains, idx.size, n_ll))
    rows = xw[:, idx].reshape(-1, model.ndim)
    flat = ll.reshape(-1, n_ll)
    chunk = max(1, 2**22 // n_ll)  # draws per call: per-interval temporaries stay ~100 MB
    for i in range(0, rows.shape[0], chunk):
        pointwise = model.log_likelihood(rows[i : i + chunk], data, pointwise=True)
        flat[i : i + chunk] = pointwise[..., keep]
    loglik = xr.Dataset(
        {"rr": (("chain", "draw", "interval"), ll)},
        coords={
            "chain": np.arange(chains),
            "draw": idx,
            "interval": np.arange(n0, len(data))[keep],
            "ensemble": coords["ensemble"],
            "walker": coords["walker"],
            "step": ("draw", steps[idx]),
        },
    )
    observed = xr.Dataset(
        {
            "rr": (("interval",), data.rr),
            "times": (("interval",), data.times),
            "symbols": (("interval",), data.symbols.astype(str)),
        },
        coords={"interval": np.arange(len(data))},
    )
    tree = xr.DataTree.from_dict(
        {
            "posterior": post,
            "log_likelihood": loglik,
            "sample_stats": stats,
            "observed_data": observed,
        }
    )
    tree.attrs.update(
        {
            "cardiotone_provenance": json.dumps(provenance, default=_jsonable),
            "model": model.name,
            "likelihood": provenance["likelihood"]["likelihood"],
            "record": data.record or "",
            "db": data.db or "",
            "data_sha256": data.sha256,
            "converged": int(diag.converged),
        }
    )
    return tree


# -------------------------------------------------------------------------- load
def load_fit(path) -> Fit:
    """Read a fit written by :meth:`Fit.save`; the model is rebuilt from its configuration,
    the data from ``observed_data`` (checked against the stored sha256).

    Raises
    ------
    BadInput
        The file is missing, unreadable, or not a cardiotone fit.
    """
    import xarray as xr

    path = Path(path)
    if not path.is_file():
        raise BadInput(f"no fit file at {path}")
    try:
        with xr.open_datatree(path, engine="h5netcdf") as tree:
            tree = tree.load()
    except (OSError, ValueError) as exc:
        raise BadInput(f"cannot read {path} as a fit: {exc}") from None
    if "cardiotone_provenance" not in tree.attrs:
        raise BadInput(f"{path} is not a cardiotone fit (no provenance attribute)")
    prov = json.loads(tree.attrs["cardiotone_provenance"])
    layout = prov.get("sampler", {}).get("chain_layout")
    if layout != CHAIN_LAYOUT:
        raise BadInput(
            f"{path} was written by an older cardiotone whose posterior layout was "
            f"{layout!r}: its R-hat compared walkers, not early with late steps. Refit it "
            "(e.g. cardiotone fit ... --force); this version reads the layout "
            f"{CHAIN_LAYOUT!r}"
        )
    model = _model_from_spec(prov["model"])
    obs = tree["observed_data"]
    info = prov["data"]
    cleaning = CleaningReport(**info["cleaning"]) if info.get("cleaning") else None
    data = RRSeries(
        times=obs["times"].values,
        rr=obs["rr"].values,
        symbols=obs["symbols"].values.astype(str),
        fs=info["fs"],
        resolution=info["resolution"],
        db=info["db"],
        record=info["record"],
        meta=info["meta"],
        cleaning=cleaning,
    )
    if data.sha256 != info["sha256"]:
        raise BadInput(f"{path}: the stored data do not match their sha256; the file is damaged")
    pri = _priors.Priors.from_json(prov["priors_json"])
    conv = Convergence.from_dict(prov["convergence"])
    return Fit(posterior=tree, model=model, data=data, priors=pri, convergence=conv)


# ----------------------------------------------------------------------- compare
def compare(fits: Mapping[str, Fit]):
    """Compare fits of the same data by PSIS-LOO (arviz.compare on arviz.loo of each fit).

    Fits must be of the same intervals (same data sha256). Models conditioning on their
    first intervals (history-dependent ones) have fewer pointwise terms; the comparison then
    uses the intervals every fit has (the ``interval`` coordinates in common), so each ELPD
    is over the same observations.

    Returns
    -------
    pandas DataFrame
        ArviZ's table (rank, elpd, p, elpd_diff, weight, se, dse, ...) plus ``n_intervals``
        and the Pareto-k counts ``k_good`` (<= 0.7), ``k_bad`` (0.7-1], ``k_very_bad`` (> 1).

    Raises
    ------
    BadInput
        Fewer than two fits, fits of different data, or of different likelihood kinds
        (``density`` against ``censored``).

    Warns
    -----
    LooWarning
        More than 1% of the intervals of a fit have Pareto k > 0.7.
    """
    import arviz as az

    if not isinstance(fits, Mapping) or len(fits) < 2:
        raise BadInput("compare needs a dict of at least two fits, {name: fit}")
    for name, f in fits.items():
        if not isinstance(f, Fit):
            raise BadInput(f"compare: {name!r} is a {type(f).__name__}, not a Fit")
    shas = {name: f.data.sha256 for name, f in fits.items()}
    if len(set(shas.values())) > 1:
        raise BadInput(
            "compare needs fits of the same data; these differ: "
            + ", ".join(f"{n}: {f.data!r} ({shas[n][:10]})" for n, f in fits.items())
        )
    kinds = {name: f.posterior.attrs["likelihood"] for name, f in fits.items()}
    if len(set(kinds.values())) > 1:
        raise BadInput(
            "compare needs fits with the same kind of likelihood (a density and censored "
            f"bin probabilities are not on one scale); got {kinds}"
        )
    common = None
    for f in fits.values():
        iv = f.posterior["log_likelihood"]["interval"].values
        common = iv if common is None else np.intersect1d(common, iv)
    elpd = {name: f.loo(intervals=common) for name, f in fits.items()}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Pareto.*", category=UserWarning)
        table = az.compare(elpd, round_to="none")  # "auto" rounds to 2 significant digits
    k = {name: np.asarray(e.pareto_k).ravel() for name, e in elpd.items()}
    table["n_intervals"] = common.size
    table["k_good"] = [int(np.sum(k[n] <= K_BAD)) for n in table.index]
    table["k_bad"] = [int(np.sum((k[n] > K_BAD) & (k[n] <= 1))) for n in table.index]
    table["k_very_bad"] = [int(np.sum(k[n] > 1)) for n in table.index]
    many = [n for n in table.index if np.sum(k[n] > K_BAD) > 0.01 * common.size]
    if many:
        warnings.warn(
            LooWarning(
                "PSIS-LOO unreliable: Pareto k > 0.7 for more than 1% of the intervals of "
                + ", ".join(f"{n} ({int(np.sum(k[n] > K_BAD))})" for n in many)
            ),
            stacklevel=2,
        )
    return table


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


def _model_from_spec(spec: Mapping):
    from .models.base import Model

    module, _, qualname = spec["class"].rpartition(".")
    if not module.startswith("cardiotone.models."):
        raise BadInput(f"model class {spec['class']!r} is not a cardiotone model")
    cls = getattr(import_module(module), qualname, None)
    if not (isinstance(cls, type) and issubclass(cls, Model)):
        raise BadInput(f"model class {spec['class']!r} not found in this cardiotone version")
    model = cls(**{k: v for k, v in spec["config"].items() if k != "name"})
    if list(model.param_names) != list(spec["param_names"]):
        raise BadInput(f"rebuilt {spec['class']} has parameters {model.param_names}, "
                       f"the file has {spec['param_names']}")  # fmt: skip
    return model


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


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Mapping):
        return dict(o)
    return str(o)


def _versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("cardiotone", *_DEPENDENCIES):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out
