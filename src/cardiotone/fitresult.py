"""The result of :func:`cardiotone.fit`: :class:`Fit` (the posterior DataTree with the model,
data, priors and :class:`Convergence`), the DataTree's layout (:data:`CHAIN_LAYOUT`),
:func:`load_fit` and the PSIS-LOO :func:`compare`. Split from :mod:`cardiotone.inference`,
which re-exports every public name."""

from __future__ import annotations

import json
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np

from . import _mcmc
from . import priors as _priors
from ._io import atomic_path
from .errors import BadInput, OutputExists
from .records import CleaningReport, RRSeries

__all__ = [
    "CHAIN_LAYOUT",
    "Convergence",
    "ConvergenceWarning",
    "Fit",
    "LooWarning",
    "compare",
    "load_fit",
]


HDI_PROB = 0.94
K_BAD = 0.7  # Pareto k above which PSIS-LOO of a point is unreliable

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
    mode searches, and these show whether they found the same mode. ``ensemble_log_mass`` is
    each ensemble's estimated posterior mass (log, relative to the largest) and ``set_aside``
    the ensembles left out of the posterior and of every other figure because they hold less
    than 1e-3 of the largest one's mass (a minor mode; ``cardiotone._mcmc.diagnose``).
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
    ensemble_log_mass: list[float] = field(default_factory=list)
    set_aside: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["failed"] = list(self.failed)
        d["set_aside"] = list(self.set_aside)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> Convergence:
        return cls(
            **{**d, "failed": tuple(d["failed"]), "set_aside": tuple(d.get("set_aside", ()))}
        )

    def __str__(self) -> str:
        status = "converged" if self.converged else "NOT converged: " + "; ".join(self.failed)
        return (
            f"{status}\n{self.chains} ensembles x {self.nwalkers} walkers x {self.n_steps} steps"
            f" (burn {self.burn}, thin {self.thin}); max tau {max(self.tau.values()):.1f}, "
            f"max R-hat {max(self.rhat.values()):.4f} (between ensembles "
            f"{max(self.ensemble_rhat.values()):.4f}), min bulk ESS "
            f"{min(self.ess_bulk.values()):.0f}; {self.wall_time_s:.1f} s "
            f"({self.ess_per_s:.0f} ESS/s)" + self.set_aside_note()
        )

    def set_aside_note(self) -> str:
        """'' or a sentence naming the ensembles set aside in a minor mode and their mass."""
        if not self.set_aside:
            return ""
        mass = ", ".join(f"{k}: e^{self.ensemble_log_mass[k]:.1f}" for k in self.set_aside)
        return (
            f"; ensemble(s) {', '.join(map(str, self.set_aside))} set aside in a minor mode "
            f"(estimated mass relative to the largest ensemble's {mass})"
        )


@dataclass(frozen=True, eq=False)
class Fit:
    """The result of :func:`fit`.

    Attributes
    ----------
    posterior : xarray.DataTree
        ArviZ DataTree in the layout :data:`CHAIN_LAYOUT` (chain = walker, draws in time
        order) with groups ``posterior`` (parameters and the model's derived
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


# ----------------------------------------------------------------------- DataTree
def _datatree(model, data, pri, z, lp, diag, max_loglik_bytes, provenance):
    import xarray as xr

    burn, thin = diag.burn, diag.thin
    kept = np.flatnonzero(diag.kept)  # ensembles in a minor mode are left out
    z, lp = z[kept], lp[kept]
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
        "ensemble": ("chain", np.repeat(kept, nwalkers)),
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


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Mapping):
        return dict(o)
    return str(o)
