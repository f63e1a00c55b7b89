"""Simulation-based calibration of :func:`cardiotone.fit` (Talts, Betancourt, Simpson, Vehtari
and Gelman 2018, arXiv:1804.06788).

Repeat: draw theta from the prior (restricted to the model's support), simulate a data set of
``n`` intervals from the model at theta, fit it, and record the rank of each true parameter
among ``draws`` posterior draws. If the sampler and the likelihood are right, every rank is
uniform on 0..draws; :class:`SBCResult` tests this with a chi-square test on the rank
histogram of each parameter.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.stats

from .._validate import as_rng, finite_array
from ..errors import BadInput
from ..records import RRSeries

__all__ = ["SBCResult", "sbc"]


@dataclass(frozen=True)
class SBCResult:
    """Ranks of the true parameters among the posterior draws, one row per simulation.

    Attributes
    ----------
    names : tuple of str
        Parameter names (columns of ``ranks`` and ``truths``).
    ranks : ndarray of int, shape (n_sims, ndim)
        Number of posterior draws below the truth, in 0..``draws``.
    truths : ndarray, shape (n_sims, ndim)
    draws : int
        Posterior draws each rank is taken among.
    bins : int
        Histogram bins for the chi-square test (they divide draws + 1).
    converged : ndarray of bool, shape (n_sims,)
        Whether each fit met every convergence criterion before ``max_steps``.
    settings : dict
        The settings of the run (n, model, sampler options, seed).
    posterior : ndarray, shape (n_sims, draws, ndim), optional
        The posterior draws each rank was taken among (None when not kept), so that the
        ranks can be recomputed, e.g. with :meth:`with_posterior` for a deliberately
        miscalibrated posterior that the test must reject.
    """

    names: tuple[str, ...]
    ranks: np.ndarray
    truths: np.ndarray
    draws: int
    bins: int
    converged: np.ndarray
    settings: dict
    posterior: np.ndarray | None = None

    def with_posterior(self, posterior) -> SBCResult:
        """The same simulations ranked among other posterior draws (n_sims, draws, ndim)."""
        posterior = np.asarray(posterior, dtype=float)
        if posterior.shape != (*self.truths.shape[:1], self.draws, self.truths.shape[1]):
            raise BadInput(
                f"posterior must have shape (n_sims, draws, ndim) = "
                f"{(self.truths.shape[0], self.draws, self.truths.shape[1])}, got "
                f"{posterior.shape}"
            )
        ranks = np.sum(posterior < self.truths[:, None, :], axis=1)
        return SBCResult(
            self.names, ranks, self.truths, self.draws, self.bins, self.converged,
            self.settings, posterior,
        )  # fmt: skip

    @property
    def unconverged(self) -> int:
        """Fits that stopped at ``max_steps`` before meeting every convergence criterion."""
        return int(np.sum(~self.converged))

    def subset(self, mask) -> SBCResult:
        """The simulations where ``mask`` is True (e.g. ``result.converged``)."""
        mask = np.asarray(mask, dtype=bool)
        post = None if self.posterior is None else self.posterior[mask]
        return SBCResult(
            self.names, self.ranks[mask], self.truths[mask], self.draws, self.bins,
            self.converged[mask], self.settings, post,
        )  # fmt: skip

    def histogram(self) -> np.ndarray:
        """Rank counts, shape (ndim, bins); each bin holds (draws + 1) / bins rank values."""
        width = (self.draws + 1) // self.bins
        return np.stack(
            [np.bincount(r // width, minlength=self.bins) for r in self.ranks.T], axis=0
        )

    def table(self):
        """pandas DataFrame per parameter: chi-square statistic, degrees of freedom and
        p-value of uniformity of the rank histogram, and the mean rank over ``draws``
        (0.5 expected)."""
        import pandas as pd

        hist = self.histogram()
        rows = []
        for j, name in enumerate(self.names):
            stat, p = scipy.stats.chisquare(hist[j])
            rows.append(
                {
                    "parameter": name,
                    "chi2": float(stat),
                    "dof": self.bins - 1,
                    "p_value": float(p),
                    "mean_rank": float(self.ranks[:, j].mean() / self.draws),
                }
            )
        return pd.DataFrame(rows).set_index("parameter")

    def min_p(self) -> float:
        """The smallest per-parameter p-value, Bonferroni-corrected (times ndim, capped at 1)."""
        return float(min(1.0, self.table()["p_value"].min() * len(self.names)))


def sbc(
    model,
    *,
    n_sims: int = 100,
    n: int = 500,
    draws: int = 99,
    bins: int = 10,
    priors=None,
    resolution: float | None = 1 / 128,
    nwalkers: int | None = None,
    chains: int = 2,
    max_steps: int = 2000,
    history=None,
    rng=None,
    progress: bool = False,
    checkpoint=None,
) -> SBCResult:
    """Run simulation-based calibration of ``fit(model, ...)``.

    Parameters
    ----------
    model : cardiotone.models.Model
    n_sims : int
        Prior draws (simulated data sets).
    n : int
        Intervals per simulated data set.
    draws : int
        Posterior draws each rank is taken among, spread evenly over the fit's thinned draws
        (so they are close to independent); ``draws + 1`` must be divisible by ``bins``.
    bins : int
        Bins of the rank histogram.
    priors : mapping, optional
        Prior overrides, used both to draw the truths and to fit.
    resolution : float or None
        Each simulated interval is rounded to a multiple of ``resolution`` (1/128 s as
        nsr2db), i.e. censored to its bin, which is what the censored likelihood describes;
        None keeps exact intervals (for the density likelihood). (Rounding beat times
        instead would make each interval's error triangular on (-resolution, resolution).)
    nwalkers, chains, max_steps : int
        Sampler settings of every fit; short runs are allowed (a fit stopping at
        ``max_steps`` is flagged in ``converged`` instead of warning).
    history : array_like of RR (s), optional
        Fixed intervals that every simulated data set starts with and every simulation
        continues from. Required for models with history (``model.n_conditioning > 0``, e.g.
        FeedbackRates), and at least that long: their likelihood conditions on the first
        intervals, and only intervals that do not depend on theta make that conditional
        likelihood the whole likelihood (otherwise the ranks need not be uniform even for an
        exact sampler). Not rounded to ``resolution``.
    rng : None, int or Generator
    progress : bool
        A progress bar over the simulations.
    checkpoint : path, optional
        A file (npz) rewritten atomically after every simulation with the draws kept so far.
        A run given an existing checkpoint resumes after its last simulation, and ends with
        the result an uninterrupted run gives (the truths and seeds come from ``rng`` before
        the first fit). A checkpoint of other settings, truths or seeds is refused.

    Returns
    -------
    SBCResult
    """
    from .. import priors as _priors
    from ..inference import ConvergenceWarning, fit

    if (draws + 1) % bins:
        raise BadInput(f"draws + 1 = {draws + 1} must be divisible by bins = {bins}")
    if n_sims < 1:
        raise BadInput(f"n_sims={n_sims!r} must be >= 1")
    n0 = model.n_conditioning
    if history is not None:
        history = finite_array(history, "history", ndim=1, positive=True)
    if n0 and (history is None or history.size < n0):
        raise BadInput(
            f"{type(model).__name__} conditions on its first {n0} intervals: pass history= "
            f"(at least {n0} fixed RR in seconds) so that they carry no information about theta"
        )
    gen = as_rng(rng)
    pri = _priors.resolve(model, priors)
    truths = _priors.draw_in_support(model, pri, None, n_sims, gen)
    seeds = gen.integers(0, 2**63, size=(n_sims, 2))
    kept = np.empty((n_sims, draws, model.ndim))
    converged = np.zeros(n_sims, dtype=bool)
    settings = {
        "model": model.config(),
        "n_sims": n_sims,
        "n": n,
        "draws": draws,
        "resolution": resolution,
        "nwalkers": nwalkers,
        "chains": chains,
        "max_steps": max_steps,
        "history": None if history is None else history.tolist(),
        "priors": pri.describe(),
    }
    key = _fingerprint(settings, truths, seeds)
    done = 0 if checkpoint is None else _resume(checkpoint, key, kept, converged)
    from tqdm.auto import tqdm

    for i in tqdm(range(done, n_sims), disable=not progress, desc="SBC", unit="fit"):
        rr = model.simulate(truths[i], n, rng=int(seeds[i, 0]), history=history).rr
        if resolution is not None:
            rr = np.maximum(np.round(rr / resolution), 1) * resolution
        if history is not None:
            rr = np.concatenate([history, rr])
        data = RRSeries.from_rr(rr, resolution=resolution)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            result = fit(
                model,
                data,
                priors=priors,
                nwalkers=nwalkers,
                chains=chains,
                max_steps=max_steps,
                rng=int(seeds[i, 1]),
                progress=False,
                max_loglik_bytes=8 * len(data) * chains,
            )
        converged[i] = result.convergence.converged
        post = result.draws()
        kept[i] = post[np.linspace(0, post.shape[0] - 1, draws).round().astype(int)]
        if checkpoint is not None:
            _save(checkpoint, key, kept[: i + 1], converged[: i + 1])
    return SBCResult(
        names=tuple(model.param_names),
        ranks=np.sum(kept < truths[:, None, :], axis=1),
        truths=truths,
        draws=draws,
        bins=bins,
        converged=converged,
        settings=settings,
        posterior=kept,
    )


def _fingerprint(settings: dict, truths: np.ndarray, seeds: np.ndarray) -> str:
    """What a checkpoint must match: the settings, the truths and the fits' seeds."""
    import hashlib
    import json

    h = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    h.update(np.ascontiguousarray(truths).tobytes())
    h.update(np.ascontiguousarray(seeds).tobytes())
    return h.hexdigest()


def _save(path, key: str, kept: np.ndarray, converged: np.ndarray) -> None:
    from .._io import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, key=np.array(key), kept=kept, converged=converged)


def _resume(path, key: str, kept: np.ndarray, converged: np.ndarray) -> int:
    """Fill ``kept``/``converged`` from an existing checkpoint; the simulations it holds."""
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        return 0
    try:
        with np.load(path) as z:
            stored, k, c = str(z["key"]), z["kept"], z["converged"]
    except (OSError, ValueError, KeyError) as exc:
        msg = f"SBC checkpoint {path} is unreadable ({exc}); delete it to start over"
        raise BadInput(msg) from None
    if stored != key or k.shape[1:] != kept.shape[1:] or k.shape[0] > kept.shape[0]:
        raise BadInput(
            f"SBC checkpoint {path} was written with other settings, truths or seeds; "
            "delete it or give another checkpoint path"
        )
    kept[: k.shape[0]], converged[: k.shape[0]] = k, c
    return int(k.shape[0])
