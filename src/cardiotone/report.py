"""Posterior reports: one self-contained ``report.html``, ``report.json`` and ``figures/*.png``.

:func:`report_content` computes every number of the report once (as plain, JSON-ready data)
and the figures (as PNG bytes); :func:`render_html` turns them into a single HTML file with the
images embedded as base64 PNG and no external script or style sheet, readable offline;
:func:`write_report` writes the three outputs atomically. Every number in the report carries a
note naming the estimator and settings that produced it.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from . import _mcmc
from ._io import atomic_write
from ._report_pressure import pressure_section
from ._validate import as_rng
from .checks.identification import identification_section
from .units import display_unit

__all__ = ["Report", "atomic_write", "ppc_verdict", "render_html", "report_content", "write_report"]

HDI_PROB = 0.94
#: Statistics of the posterior-predictive checks (names of cardiotone.checks.ppc.STATISTICS).
PPC_STATS = ("mean", "sdnn", "rmssd", "hurst_rs", "dfa_alpha1", "dfa_alpha2")
CHANNELS = ("sym", "int", "vag")


@dataclass(frozen=True)
class Report:
    """Where a report was written and what it says.

    Attributes
    ----------
    html, json : Path
        ``report.html`` and ``report.json``.
    figures : tuple of Path
        ``figures/*.png``.
    content : Mapping
        The numbers of the report (the parsed ``report.json``).
    """

    html: Path
    json: Path
    figures: tuple[Path, ...]
    content: Mapping


# ------------------------------------------------------------------------------------ numbers


def _num(x) -> float | None:
    """A JSON-safe float (None for NaN/inf)."""
    return float(x) if math.isfinite(float(x)) else None


def _theta_draws(fit, m: int, rng) -> np.ndarray:
    """``m`` posterior draws of the model parameters (chosen with ``rng``), shape (m, ndim)."""
    theta = fit.draws()
    idx = as_rng(rng).choice(theta.shape[0], size=min(m, theta.shape[0]), replace=False)
    return theta[np.sort(idx)]


# ------------------------------------------------------------------------------------- sections


def _record_section(data) -> dict[str, Any]:
    summ = data.summary().to_dict()
    return {
        "db": data.db,
        "record": data.record,
        "window": dict(data.meta.get("window", {})) or None,
        "resolution_s": data.resolution,
        "fs_hz": data.fs,
        "sha256": data.sha256,
        "summary": {k: _num(v) for k, v in summ.items()},
        "cleaning": data.cleaning.to_dict() if data.cleaning is not None else None,
        "note": "SDNN with ddof=1; RMSSD over contiguous pairs only (gaps left by cleaning "
        "excluded); mean HR = 60 / mean RR.",
    }


def _hrv_section(data) -> dict[str, Any]:
    from .checks import fractal, hrv

    rr = data.rr
    rows = {}
    rows["sdnn_ms"] = (1e3 * float(hrv.sdnn(rr)), "SD of RR, ddof=1")
    rows["rmssd_ms"] = (
        1e3 * float(hrv.rmssd(data.successive_differences(), differences=True)),
        "RMS of successive differences over contiguous pairs",
    )
    rows["pnn50_percent"] = (
        float(hrv.pnn50(data.successive_differences(), differences=True)),
        "% of |successive differences| > 50 ms, contiguous pairs",
    )
    poincare = hrv.sd1_sd2(rr)
    rows["sd1_ms"] = (1e3 * float(poincare.sd1), "Poincare SD1 (ddof=1)")
    rows["sd2_ms"] = (1e3 * float(poincare.sd2), "Poincare SD2 (ddof=1)")
    rows["lf_hf"] = (
        float(hrv.lf_hf(rr, times=data.times).ratio),
        "Lomb-Scargle at the beat times, linear detrend; LF 0.04-0.15 Hz / HF 0.15-0.4 Hz",
    )
    rows["hurst_rs"] = (float(fractal.hurst_rs(rr)), "R/S Hurst, default windows, no correction")
    rows["hurst_rs_corrected"] = (
        float(fractal.hurst_rs(rr, corrected=True)),
        "R/S Hurst with the Anis-Lloyd-Peters correction",
    )
    rows["dfa_alpha1"] = (float(fractal.dfa_alpha1(rr)), "DFA order 1, boxes 4-16 beats")
    rows["dfa_alpha2"] = (float(fractal.dfa_alpha2(rr)), "DFA order 1, boxes 16-64 beats")
    return {k: {"value": _num(v), "estimator": e} for k, (v, e) in rows.items()}


def _model_section(fit) -> dict[str, Any]:
    prov = fit.provenance
    return {
        "name": fit.model.name,
        "description": fit.model.describe() if hasattr(fit.model, "describe") else None,
        "config": fit.model.config(),
        "param_names": list(fit.model.param_names),
        "likelihood": prov["likelihood"]["likelihood"],
        "likelihood_reason": prov["likelihood"]["reason"],
        "priors": fit.priors.describe(),
        "sampler": prov["sampler"],
    }


def _convergence_section(fit) -> dict[str, Any]:
    conv = fit.convergence
    table = {
        p: {
            "r_hat": _num(conv.rhat[p]),
            "ess_bulk": _num(conv.ess_bulk[p]),
            "ess_tail": _num(conv.ess_tail[p]),
            "tau": _num(conv.tau[p]),
        }
        for p in fit.model.param_names
    }
    acceptance = _num(np.mean(fit.posterior["sample_stats"]["acceptance"].values))
    length = (
        f"{conv.chains} independent ensembles x {conv.nwalkers} walkers x {conv.n_steps} steps "
        f"(burn-in {conv.burn}, thinned by {conv.thin}; {conv.n_draws} draws kept per ensemble)"
    )
    if conv.converged:
        verdict = (
            f"Converged. Every criterion is met: chain length > 50 tau, R-hat < 1.01 "
            f"(largest {max(conv.rhat.values()):.4f}) and bulk ESS >= 400 (smallest "
            f"{min(conv.ess_bulk.values()):.0f}). The independent chains agree, and the "
            "posterior numbers below are reliable to their Monte Carlo error."
        )
    else:
        verdict = (
            "NOT converged: " + "; ".join(conv.failed) + ". The chains do not yet agree well "
            "enough; treat the numbers below as provisional and refit with a larger "
            "--max-steps."
        )
    return {
        "table": table,
        "converged": bool(conv.converged),
        "failed": list(conv.failed),
        "verdict": verdict,
        "sampling": length,
        "acceptance": acceptance,
        "wall_time_s": _num(conv.wall_time_s),
        "ess_per_s": _num(conv.ess_per_s),
        "ensembles": _ensembles(fit),
        "note": "R-hat: rank-normalised split R-hat, one chain per walker with the draws in "
        "time order (so a drift fails it); between-ensemble R-hat: the same with one chain per "
        "independent ensemble, each started from its own mode search; ESS: "
        "bulk and tail effective sample sizes (arviz-stats, Vehtari et al. 2021); tau: "
        "integrated autocorrelation time in steps (emcee); acceptance: mean fraction of steps "
        "a walker moved, over the kept draws.",
    }


def _ensembles(fit) -> dict[str, Any]:
    """Where each ensemble sits (median per parameter, median log density, mass), which were
    set aside, the between-ensemble R-hat; ``agree`` False when they disagree (not averaged)."""
    conv = fit.convergence
    disagree = [f for f in conv.failed if f.startswith(("ensembles disagree", _mcmc.TOO_FEW))]
    return {
        "agree": not disagree,
        "verdict": (disagree[0] if disagree else (
            f"The {conv.chains - len(conv.set_aside)} ensembles kept, started from independent "
            f"mode searches, agree (between-ensemble R-hat at most "
            f"{max(conv.ensemble_rhat.values()):.4f})")) + conv.set_aside_note() + ".",
        "set_aside": list(conv.set_aside),
        "log_mass": [_num(v) for v in conv.ensemble_log_mass],
        "rhat": {p: _num(conv.ensemble_rhat[p]) for p in fit.model.param_names},
        "medians": {p: [_num(v) for v in conv.ensemble_medians[p]] for p in fit.model.param_names},
        "median_log_density": [_num(v) for v in conv.ensemble_lp],
    }  # fmt: skip


def _posterior_section(fit, truth: Mapping[str, float] | None) -> dict[str, Any]:
    table = fit.summary()
    rows = {}
    for name in table.index:
        unit, f = display_unit(name)
        r = table.loc[name]
        row = {"unit": unit}
        row.update({k: _num(r[k] * f) for k in ("median", "hdi94_lb", "hdi94_ub", "mean")})
        row["sd"] = _num(r["sd"] * f)
        if truth is not None and name in truth:
            row["truth"] = _num(truth[name] * f)
            row["truth_in_hdi"] = bool(r["hdi94_lb"] <= truth[name] <= r["hdi94_ub"])
        rows[name] = row
    post = fit.posterior["posterior"]
    n = post.sizes["chain"] * post.sizes["draw"]
    checked = [k for k, r in rows.items() if "truth_in_hdi" in r]
    missed = [k for k in checked if not rows[k]["truth_in_hdi"]]
    recovery = None
    if checked:
        recovery = (
            f"Truth against posterior: {len(checked) - len(missed)} of {len(checked)} true "
            f"values lie inside their {HDI_PROB:.0%} HDI"
            + (f"; outside: {', '.join(missed)}." if missed else ".")
        )
    edges = fit.prior_edges()
    at_edge = None
    if edges:
        at_edge = (
            "Against the edge of the prior: "
            + "; ".join(
                f"{k} ({e['share']:.0%} of the draws in the {e['edge']} 0.5% of its prior "
                f"{e['prior']})"
                for k, e in edges.items()
            )
            + ". There the prior, not the data, bounds the posterior: read these medians and "
            "HDIs as one-sided limits, or refit with a wider prior (cardiotone.fit(priors=...))."
        )
    return {
        "rows": rows,
        "recovery": recovery,
        "prior_edges": edges,
        "at_edge": at_edge,
        "note": f"posterior median, {HDI_PROB:.0%} highest-density interval (HDI), mean and sd "
        f"over {n} draws after burn-in and thinning (Fit.summary, arviz-stats); rates (tones) "
        "in spikes/s, thresholds and mean RR in ms"
        + (", P_i = lambda_i / Lambda [21]" if "P_sym" in rows else "")
        + (", mean HR = 60 / <RR> [30] in beats/min" if "mean_hr" in rows else "")
        + ".",
    }


def _origin(fit, m: int, rng) -> dict[str, Any] | None:
    """Posterior-mean per-beat origin probabilities (N, 3), averaged over ``m`` draws in chunks
    (bounded memory on 24 h records); None for models without them."""
    if not hasattr(fit.model, "origin_probabilities"):
        return None
    theta = _theta_draws(fit, m, rng)
    total = np.zeros((len(fit.data), 3))
    count = np.zeros((len(fit.data), 1))
    for chunk in np.array_split(theta, max(1, theta.shape[0] // 16)):
        w = fit.model.origin_probabilities(chunk, fit.data)
        total += np.nansum(w, axis=0)
        count += np.sum(np.isfinite(w[..., :1]), axis=0)
    with np.errstate(invalid="ignore"):
        probs = total / count
    share = np.nanmean(probs, axis=0)
    return {
        "probs": probs,
        "mean_share": {c: _num(share[j]) for j, c in enumerate(CHANNELS)},
        "note": f"w_ik = lambda_i exp(-Lambda (RR_k - T_i)) H(RR_k - T_i) / p(RR_k) (MODELS.md, "
        f"after [21]) averaged over the {theta.shape[0]} posterior draws where p(RR_k) > 0 "
        "(a beat is blank where RR_k < T_sym in every draw, possible under the censored "
        "likelihood); mean_share is its average over beats (compare with P_i).",
    }


def ppc_verdict(table) -> tuple[str, bool]:
    """The posterior-predictive verdict of a :func:`~cardiotone.checks.ppc.ppc_statistics`
    table and whether it is good: a statistic with p < 0.05 is not reproduced, one that is
    not computable is named as such (never counted as reproduced), and "ok" needs at least
    one computable statistic and none failing."""
    stats = list(table.index)
    blank = [s for s in stats if not table.loc[s, "computable"]]
    bad = [s for s in stats if s not in blank and table.loc[s, "p_value"] < 0.05]
    good = [s for s in stats if s not in bad and s not in blank]
    if bad:
        verdict = (
            f"The record's {', '.join(bad)} lie outside what the fitted model produces "
            f"(posterior-predictive p < 0.05): the model does not reproduce these features"
            + (f"; it does reproduce {', '.join(good)}." if good else ".")
        )
    elif good:
        verdict = (
            f"{'Every' if not blank else 'Each computable'} checked statistic of the record "
            "is typical of the fitted model (p >= 0.05)."
        )
    else:
        verdict = "No checked statistic could be computed, so nothing is shown either way."
    if blank:
        verdict += (
            f" Not computable (no finite value on the record or on any predictive record): "
            f"{', '.join(blank)}."
        )
    return verdict, not bad and bool(good)


def _ppc(fit, m: int, rng) -> dict[str, Any]:
    """Posterior-predictive records (one per draw, of the observed length) and the statistics
    of :data:`PPC_STATS` on them (:mod:`cardiotone.checks.ppc`)."""
    from .checks.ppc import posterior_predictive, ppc_statistics, statistic_values

    series = posterior_predictive(fit, draws=m, rng=rng)
    table = ppc_statistics(fit, PPC_STATS)
    cols = ("observed", "predictive_mean", "q03", "q97", "p_value")
    rows = {s: {c: _num(table.loc[s, c]) for c in cols} for s in PPC_STATS}
    verdict, ok = ppc_verdict(table)
    return {
        "series": series,
        "predicted": statistic_values(series, PPC_STATS),
        "observed": {s: float(table.loc[s, "observed"]) for s in PPC_STATS},
        "table": {
            "rows": rows,
            "verdict": verdict,
            "ok": ok,
            "note": f"{series.shape[0]} records of {series.shape[1]} intervals simulated from "
            "as many posterior draws (rounded to the record's resolution); q03/q97: "
            "equal-tailed 94% predictive interval; p-value: two-sided posterior-predictive, "
            "2 min(P(T_rep > T_obs), P(T_rep < T_obs)) (0: outside every simulated value). "
            "Estimators: SDNN ddof=1; RMSSD of consecutive differences; hurst_rs: R/S with "
            "nolds' default windows, no correction; dfa_alpha1/2: DFA order 1, boxes 4-16 and "
            "16-64 beats.",
        },
    }


def _goodness(fit, m: int, rng) -> dict[str, Any]:
    """Time-rescaling KS distances over ``m`` posterior draws, the KS plot and ACF of the
    rescaled intervals at one random posterior draw, and the verdict: posterior-predictive
    p-values of the KS distance and of the ACF over lags 1-20
    (:func:`cardiotone.checks.goodness.predictive_goodness`)."""
    from .checks.goodness import (
        ALPHA,
        FALSE_ALARM,
        autocorrelation,
        goodness,
        ks_test,
        predictive_goodness,
        rescaled,
    )
    from .models import ConstantRates

    over = goodness(fit, draws=m, rng=rng)
    u = rescaled(fit.model, _theta_draws(fit, 1, rng)[0], fit.data, rng=rng)
    ks = ks_test(u)
    acf = autocorrelation(u, lags=range(1, min(21, u.size)))
    pred = predictive_goodness(fit, draws=m, lags=acf.lags, rng=rng)
    summ = over.summary()
    rows = {
        "posterior-predictive p, KS distance": pred.p_ks,
        f"posterior-predictive p, ACF of Phi^-1(u) at lags 1-{acf.lags[-1]}": pred.p_acf,
        "KS distance, median over draws": summ["ks_median"],
        "KS distance, 3% quantile": summ["ks_lo94"],
        "KS distance, 97% quantile": summ["ks_hi94"],
        "95% KS band 1.36/sqrt(N)": summ["band"],
        "fraction of draws inside the band": summ["fraction_inside"],
        "lag-1 ACF of Phi^-1(u), median over draws": summ["acf1_median"],
        "95% ACF band 1.96/sqrt(N)": summ["acf_band"],
        "KS p-value at one draw": ks.pvalue,
        "fraction of lags 1-20 outside the ACF band, one draw": acf.fraction_outside,
    }
    ks_ok, acf_ok = pred.p_ks >= ALPHA, pred.p_acf >= ALPHA
    iid = isinstance(fit.model, ConstantRates)  # Case I: iid intervals [16]
    verdict = (
        f"Distribution: the rescaled intervals {'are' if ks_ok else 'are NOT'} as close to "
        f"Uniform(0, 1) as in records simulated from the fit (posterior-predictive p of the KS "
        f"distance {pred.p_ks:.2f}). Serial dependence: the autocorrelation of Phi^-1(u) over "
        f"lags 1-{acf.lags[-1]} is {'within' if acf_ok else 'beyond'} what such records show "
        f"(p {pred.p_acf:.2f}), so the model "
        + ("leaves no beat-to-beat dependence unexplained." if acf_ok else "leaves beat-to-beat "
           "correlation unexplained"
           + (" (its intervals are iid, so it cannot produce any)." if iid else "."))
        + f" Rule: consistent unless a p-value is below {ALPHA}; {FALSE_ALARM}"
    )  # fmt: skip
    return {
        "u": u,
        "distances": over.distance,
        "lags": acf.lags,
        "acf": acf.acf,
        "acf_band": acf.band,
        "table": {
            "rows": {k: _num(v) for k, v in rows.items()},
            "verdict": verdict,
            "ok": bool(pred.consistent),
            "n": summ["n"],
            "note": f"time rescaling (Brown et al. 2002): u_k = F(RR_k | history), randomised "
            "PIT for quantized RR (only approximately uniform on rounded beat times); KS "
            f"against Uniform(0, 1) for {over.distance.size} posterior draws; autocorrelation "
            "of Phi^-1(u_k) at lags 1-20; p-values: each draw's record and a record simulated "
            "from that draw, compared (Gelman, Meng and Stern 1996).",
        },
    }


def _reproducibility(fit, command: str | None) -> dict[str, Any]:
    prov = fit.provenance
    return {
        "command": command,
        "seed": prov["sampler"].get("seed_entropy"),
        "data_sha256": fit.data.sha256,
        "versions": prov["versions"],
        "provenance": {k: v for k, v in prov.items() if k != "priors_json"},
    }


def _title(fit) -> str:
    data = fit.data
    name = f"{data.db}/{data.record}" if data.record else "unnamed RR series"
    return f"cardiotone posterior report: {fit.model.name} on {name} (N = {len(data)})"


def _jsonable(x):
    """``x`` with numpy scalars/arrays turned into plain Python and NaN/inf into None."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return _num(x)
    return x


# -------------------------------------------------------------------------------------- figures


def _histogram_edges(rr: np.ndarray, resolution: float | None, bins: int = 60) -> np.ndarray:
    """Bin edges over the data; for quantized data they sit half-way between measurable values
    and every bin holds the same number of them."""
    lo, hi = float(rr.min()), float(rr.max())
    if resolution:
        step = resolution * max(1, round((hi - lo) / (bins * resolution)))
        n = int(np.ceil((hi - lo) / step + 1e-9)) + 1
        return lo - 0.5 * resolution + step * np.arange(n + 1)
    return np.linspace(lo, hi, bins + 1)


def _rr_band(edges, predictive) -> np.ndarray:
    """Quantiles (3%, 50%, 97%) over predictive series of their histogram density per bin."""
    width = np.diff(edges)
    dens = np.stack([np.histogram(x, bins=edges)[0] / (x.size * width) for x in predictive])
    return np.quantile(dens, [0.03, 0.5, 0.97], axis=0)


def _per_ensemble(var) -> np.ndarray:
    """A posterior variable (chain = walker, draw = step) as (ensemble, step * walker): one
    trace per independent ensemble, its walkers interleaved step by step (time order)."""
    ens = var["ensemble"].values
    k = np.unique(ens)
    x = np.asarray(var.values)  # (C * W, n)
    return np.stack([x[ens == e].T.ravel() for e in k])


def _figures(fit, probs, ppc, good, pressure, truth, rng) -> dict[str, Any]:
    """All report figures as matplotlib Figures, keyed by file stem."""
    from . import plotting

    data = fit.data
    names = list(fit.model.param_names)
    post = fit.posterior["posterior"]
    draws = {p: _per_ensemble(post[p]) for p in names}
    edges = _histogram_edges(data.rr, data.resolution)
    figs = {
        "rr_histogram": plotting.rr_histogram(
            data.rr,
            edges,
            _rr_band(edges, ppc["series"]),
            band_label=f"94% band over {len(ppc['series'])} posterior-predictive records",
        ),
        "trace": plotting.trace_plot(draws, truth=truth),
        "rank": plotting.rank_plot(draws),
        "pair": plotting.pair_plot(draws, truth=truth, rng=rng),
    }
    if probs is not None:
        figs["origin"] = plotting.origin_plot(data.times, data.rr, probs)
    if pressure is not None:
        figs["pressure"] = plotting.pressure_plot(**pressure)
    figs["ks"] = plotting.ks_plot(good["u"], distances=good["distances"])
    figs["acf"] = plotting.acf_plot(good["lags"], good["acf"], good["acf_band"])
    figs["ppc"] = plotting.ppc_plot(ppc["predicted"], ppc["observed"])
    return figs


# ------------------------------------------------------------------------- the public functions


def report_content(
    fit,
    *,
    truth: Mapping[str, float] | None = None,
    command: str | None = None,
    ppc_draws: int = 200,
    rng=None,
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Compute the numbers and figures of a posterior report.

    Parameters
    ----------
    fit : Fit
        A fit from :func:`cardiotone.fit` or :func:`cardiotone.load_fit`.
    truth : mapping, optional
        Known parameter values (simulated data): shown beside the posterior and in the figures.
    command : str, optional
        The command line that produced the fit, for the reproducibility block.
    ppc_draws : int
        Posterior draws used for the posterior-predictive checks, the goodness of fit and the
        origin probabilities.
    rng : None, int or Generator
        Seeds the choice of draws, the predictive simulations and the randomised PIT.

    Returns
    -------
    content : dict
        JSON-ready numbers (what ``report.json`` holds).
    figures : dict of str to bytes
        PNG images by file stem.
    """
    from . import plotting

    rng = as_rng(rng)
    data = fit.data
    content: dict[str, Any] = {
        "title": _title(fit),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "record": _record_section(data),
        "hrv": _hrv_section(data),
        "model": _model_section(fit),
        "convergence": _convergence_section(fit),
        "posterior": _posterior_section(fit, truth),
    }
    ppc = _ppc(fit, ppc_draws, rng)
    content["ppc"] = ppc["table"]
    good = _goodness(fit, ppc_draws, rng)
    content["goodness"] = good["table"]
    content["identification"] = identification_section(fit, good["table"]["ok"], rng=rng)
    origin = _origin(fit, ppc_draws, rng)
    probs = None
    if origin is not None:
        probs = origin.pop("probs")
        content["origin"] = origin
    pressure = None
    if hasattr(fit.model, "tones"):  # driven by the recorded pressure
        content["pressure"], pressure = pressure_section(fit, _theta_draws(fit, ppc_draws, rng))
    content["reproducibility"] = _reproducibility(fit, command)
    figs = _figures(fit, probs, ppc, good, pressure, truth, rng)
    return content, {name: plotting.png_bytes(fig) for name, fig in figs.items()}


def render_html(content: Mapping[str, Any], figures: Mapping[str, bytes]) -> str:
    """The report as one self-contained HTML page: figures embedded as base64 PNG, inline
    style, no script, nothing fetched from outside."""
    from ._report_html import page

    return page(content, {k: base64.b64encode(v).decode("ascii") for k, v in figures.items()})


def write_report(
    fit,
    out_dir,
    *,
    truth: Mapping[str, float] | None = None,
    command: str | None = None,
    ppc_draws: int = 200,
    rng=None,
) -> Report:
    """Compute a report (:func:`report_content`, same options) and write ``report.html``,
    ``report.json`` and ``figures/*.png`` into ``out_dir``, each file atomically."""
    out = Path(out_dir)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    content, images = report_content(
        fit, truth=truth, command=command, ppc_draws=ppc_draws, rng=rng
    )
    paths = tuple(atomic_write(out / "figures" / f"{k}.png", v) for k, v in images.items())
    json_path = atomic_write(out / "report.json", json.dumps(_jsonable(content), indent=1))
    html_path = atomic_write(out / "report.html", render_html(content, images))
    return Report(html=html_path, json=json_path, figures=paths, content=content)
