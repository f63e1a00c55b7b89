"""Posterior-predictive checks: simulated records from posterior draws and their statistics.

For each of ``draws`` posterior draws theta_s one RR series is simulated from the model
(:meth:`Model.simulate`), as long as the observed record; history-dependent models (Case III)
continue from the observed record (``history=fit.data``), iid models ignore it. A statistic T
(mean, SDNN, RMSSD, Hurst exponents, ...) of the observed record is then compared with its
posterior-predictive distribution T(y_rep): predictive mean, 94% interval and the
posterior-predictive p-value (Gelman, Meng and Stern, Statistica Sinica 6 (1996) 733-807).

The checks read the paper's central claim -- that heart-rate fractal exponents are produced by
the autonomic model -- the other way round: a model whose predictive Hurst exponents exclude
the record's does not reproduce its correlations, whatever its fit to the RR histogram.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd

from .._validate import as_rng
from ..errors import BadInput
from . import fractal, hrv
from .goodness import _posterior_draws

__all__ = [
    "PPC_STATISTICS",
    "STATISTICS",
    "p_values",
    "posterior_predictive",
    "ppc_statistics",
    "statistic_values",
]

#: The statistics every RR array (rows = series) can be summarised by, by name.
STATISTICS: Mapping[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": lambda x: x.mean(axis=-1),
    "min": lambda x: x.min(axis=-1),
    "max": lambda x: x.max(axis=-1),
    "sdnn": hrv.sdnn,
    "rmssd": hrv.rmssd,
    "pnn50": hrv.pnn50,
    "sd1": lambda x: hrv.sd1_sd2(x).sd1,
    "sd2": lambda x: hrv.sd1_sd2(x).sd2,
    "lf_hf": lambda x: hrv.lf_hf(x).ratio,
    "hurst_rs": lambda x: fractal.hurst_rs(x).H,
    "hurst_rs_corrected": lambda x: fractal.hurst_rs(x, corrected=True).H,
    "dfa": lambda x: fractal.dfa(x).alpha,
    "dfa_alpha1": lambda x: fractal.dfa_alpha1(x).alpha,
    "dfa_alpha2": lambda x: fractal.dfa_alpha2(x).alpha,
}
#: The default statistics of :func:`ppc_statistics`.
PPC_STATISTICS = ("mean", "sdnn", "rmssd", "hurst_rs", "dfa_alpha1", "dfa_alpha2")

_GROUP = "posterior_predictive"
_PROB = 0.94


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise BadInput(f"{name}={value!r} must be a positive integer")
    return int(value)


def statistic_values(x, stats=PPC_STATISTICS) -> dict[str, np.ndarray]:
    """Each named statistic of every row of ``x`` (all rows at once).

    Parameters
    ----------
    x : array_like, shape (N,) or (rows, N)
        RR intervals (s), one series per row. Every statistic treats a row as a contiguous
        sequence (gaps left by cleaning are not bridged).
    stats : sequence of str
        Names from :data:`STATISTICS`.

    Returns
    -------
    dict
        name -> array of shape (rows,) (a scalar for 1-D ``x``).
    """
    unknown = [s for s in stats if s not in STATISTICS]
    if unknown:
        raise BadInput(f"unknown statistic(s) {unknown}; choose from {sorted(STATISTICS)}")
    a = np.asarray(x, dtype=float)
    return {s: STATISTICS[s](a) for s in stats}


def _observed_dim(fit) -> str:
    tree = fit.posterior
    if "observed_data" in tree.children and "rr" in tree["observed_data"].data_vars:
        return tree["observed_data"]["rr"].dims[-1]
    return "interval"


def posterior_predictive(fit, *, draws: int = 200, n: int | None = None, rng=None) -> np.ndarray:
    """Simulate one RR series per posterior draw and store them in the fit.

    Parameters
    ----------
    fit : Fit
        A fitted model (``fit.model``, ``fit.data``, ``fit.posterior``: an ArviZ DataTree with a
        ``posterior`` group holding every parameter of ``fit.model``).
    draws : int
        Number of posterior draws, chosen at random without replacement (all of them if the
        posterior has fewer).
    n : int, optional
        Length of each series; default the observed length.
    rng : None, int or numpy.random.Generator
        Chooses the draws and drives the simulations.

    Returns
    -------
    ndarray, shape (draws, n)
        The simulated RR intervals (s), also stored as variable ``rr`` (dims chain = 1, draw,
        and the observed data's interval dimension) of the group ``posterior_predictive`` of
        ``fit.posterior``, replacing any earlier one. Series are rounded to the record's
        resolution when the model's ``simulate`` accepts ``resolution`` (annotated beat times
        are sample indices), so that statistics of quantised data are compared like with like.
        Each series continues the observed record; for a model driven by a recorded signal (one
        with a ``replicate`` method, the pressure-driven feedback) it replicates the record's
        first ``n`` intervals on that signal instead.

    Raises
    ------
    BadInput
        ``n`` is larger than the record for a model driven by a recorded signal.
    """
    import xarray as xr

    draws = _positive_int(draws, "draws")
    data = fit.data
    n = len(data) if n is None else _positive_int(n, "n")
    gen = as_rng(rng)
    theta = _posterior_draws(fit, draws, gen)
    options = {}
    if (
        data.resolution is not None
        and "resolution" in inspect.signature(fit.model.simulate).parameters
    ):
        options["resolution"] = data.resolution
    replicate = getattr(fit.model, "replicate", None)
    if replicate is not None:  # driven by a recorded signal, which ends with the record
        if n > len(data):
            raise BadInput(f"n={n}: {fit.model.name} replicates at most the {len(data)} intervals")
        sims = replicate(theta, data.window(0, beats=n), rng=gen, **options)
    else:
        sims = fit.model.simulate(theta, n, rng=gen, history=data, **options)
    if not isinstance(sims, (list, tuple)):
        sims = [sims]
    rr = np.stack([np.asarray(getattr(s, "rr", s), dtype=float) for s in sims])
    dim = _observed_dim(fit)
    ds = xr.Dataset(
        {"rr": (("chain", "draw", dim), rr[np.newaxis])},
        coords={"chain": [0], "draw": np.arange(rr.shape[0]), dim: np.arange(n)},
        attrs={
            "model": fit.model.name,
            "draws": rr.shape[0],
            "n": n,
            "history": (
                "replicate of the observed record on its recorded drive"
                if replicate is not None
                else "observed record"
                if fit.model.n_conditioning
                else "none (iid model)"
            ),
            "resolution": options.get("resolution", "none"),
            "created_by": "cardiotone.checks.ppc.posterior_predictive",
        },
    )
    fit.posterior[_GROUP] = xr.DataTree(ds)
    return rr


def _p_greater(predicted: np.ndarray, observed: float) -> float:
    """P(T_rep > T_obs) + P(T_rep = T_obs)/2 over the finite predictive values (mid-p)."""
    return float(np.mean(predicted > observed) + 0.5 * np.mean(predicted == observed))


def p_values(predicted, observed: float) -> tuple[float, float]:
    """(p_greater, two-sided p) of ``observed`` among the finite ``predicted`` values; both
    NaN ("not computable") when there is no finite predictive value or ``observed`` is not
    finite (a NaN must not become p = 1 through ``min(1.0, nan)``)."""
    v = np.asarray(predicted, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size or not np.isfinite(observed):
        return float("nan"), float("nan")
    pg = _p_greater(v, float(observed))
    return pg, min(1.0, 2.0 * min(pg, 1.0 - pg))


def ppc_statistics(
    fit, stats=PPC_STATISTICS, *, draws: int | None = None, rng=None
) -> pd.DataFrame:
    """Observed statistics against their posterior-predictive distributions.

    Uses the ``posterior_predictive`` group of ``fit.posterior``; when there is none it is
    made first by :func:`posterior_predictive` (``draws``, default 200, and ``rng``). A stored
    group is used only when it matches: series as long as the observed record and, when
    ``draws`` is given, that many of them; otherwise the call is refused, since comparing
    e.g. 50-interval replicates with a 1000-interval record would judge the record by the
    wrong distribution.

    Parameters
    ----------
    fit : Fit
    stats : sequence of str
        Names from :data:`STATISTICS`; default mean, SDNN, RMSSD, R/S Hurst (plain), DFA
        alpha_1 and alpha_2.
    draws : int, optional
        Predictive series to use (made when there is no stored group, checked against it
        when there is).
    rng : None, int or numpy.random.Generator
        Drives :func:`posterior_predictive` when the group is made here.

    Returns
    -------
    pandas.DataFrame
        One row per statistic (index ``statistic``): ``observed``; ``predictive_mean``,
        ``predictive_sd``, ``q03`` and ``q97`` (the equal-tailed 94% interval) over the
        predictive series; ``p_greater`` = P(T_rep > T_obs) + P(T_rep = T_obs)/2;
        ``p_value`` = two-sided, 2 min(p_greater, 1 - p_greater) (0 means the observed value
        lies outside every predictive value: p < 1/draws); ``draws`` = number of predictive
        series with a finite value; ``computable`` = False when the statistic has no finite
        predictive value or no finite observed value, and then ``p_value`` is NaN (the
        statistic is not computable on these data, which is no evidence either way).

    Raises
    ------
    BadInput
        A stored ``posterior_predictive`` group whose series length differs from the record
        or, with ``draws`` given, whose number of series differs from ``draws``.
    """
    stats = tuple(stats)
    if draws is not None:
        draws = _positive_int(draws, "draws")
    if _GROUP not in fit.posterior.children:
        posterior_predictive(fit, draws=200 if draws is None else draws, rng=rng)
    pred = np.asarray(fit.posterior[_GROUP]["rr"].values, dtype=float)
    pred = pred.reshape(-1, pred.shape[-1])
    n_obs = len(fit.data)
    if pred.shape[1] != n_obs or (draws is not None and pred.shape[0] != draws):
        raise BadInput(
            f"the stored posterior_predictive group holds {pred.shape[0]} series of "
            f"{pred.shape[1]} intervals, but the record has {n_obs} intervals"
            + ("" if draws is None else f" and draws={draws} were asked for")
            + "; make a matching one with posterior_predictive(fit, draws=...) first"
        )
    predicted = statistic_values(pred, stats)
    observed = statistic_values(fit.data.rr, stats)
    rows = []
    for s in stats:
        v = np.asarray(predicted[s], dtype=float)
        v = v[np.isfinite(v)]
        obs = float(observed[s])
        pg, p = p_values(v, obs)
        computable = bool(np.isfinite(p))
        lo, hi = np.quantile(v, [(1 - _PROB) / 2, (1 + _PROB) / 2]) if v.size else (np.nan,) * 2
        rows.append(
            {
                "statistic": s,
                "observed": obs,
                "predictive_mean": float(v.mean()) if v.size else float("nan"),
                "predictive_sd": float(v.std(ddof=1)) if v.size > 1 else float("nan"),
                "q03": float(lo),
                "q97": float(hi),
                "p_greater": pg,
                "p_value": p,
                "draws": int(v.size),
                "computable": computable,
            }
        )
    return pd.DataFrame(rows).set_index("statistic")
