"""Model adequacy on the cohort windows: which models pass time rescaling, with tones the data
identify? Constant, feedback, HistoryRates and IG-AR (and pointprocess as an outside reference).

Per record (the daytime window of 05: 1000 NN intervals from 2 h after the start, 1/128 s) and
model, with ``_common.FIT_SETTINGS["cohort"]``:

- time rescaling: the KS distance of the randomised PIT against its 95% band 1.36/sqrt(M) and the
  lag-1 autocorrelation of Phi^-1(u) against 1.96/sqrt(M), each as the median over 50
  posterior draws (``checks.goodness.goodness``; M = modelled intervals);
- PSIS-LOO pointwise elpd (compared between models on the intervals every model models);
- the parameters ``Fit.prior_edges()`` names and the identification label of every tone
  (``checks.identification``: posterior contraction, prior edges);
- posterior-predictive p-values (200 draws, simulated from the observed history) of SDNN,
  RMSSD, R/S Hurst, DFA alpha_1 and alpha_2 (``checks.ppc``); where a draw's simulated RR
  go <= 0 (a filter near its unit root under Gaussian jitter) the PPC is recorded as not
  computable (counted as not reproduced) and the fit's other checks stand.

HistoryRates' order is chosen by PSIS-LOO (on the intervals all the orders model) among the
orders of the jittered race fitted to a window (``history2_gauss``, ``history4_gauss`` and
``history8_gauss``, the default ``HistoryRates()``): the row ``history_loo`` of the tables.

External reference: pointprocess 0.1.1's ``compute_full_regression`` (IG, AR order 9, 60 s
local windows, delta 5 ms, right censoring, alpha 0.02) on the same window; its KS is computed
here with the standard statistic from its ``taus`` (u = 1 - exp(-tau)), not its reported
``ks_distance`` (which divides by sqrt(2)); refusals are recorded with their message.

Without any race fit, on every planned window: the shape of the least-squares AR(2)
residual (Gaussian against exponentially modified Gaussian,
``_window_screens.residual_shape``), the evidence for the jittered-threshold race
(``HistoryRates(thresholds="gaussian")``); and the history order the window needs
(least-squares AR(p) residual autocorrelation and AIC, ``_window_screens.order_screen``).

Which channel carries the beats: for every window where the default fit's two ensembles
disagree, ``ensembles.md`` gives the worst parameter's median in each ensemble and the
log-density gap between them (:func:`ensemble_disagreement`).

Per-record results are cached as ``records/<record>.json`` (each model written as it
completes), so an interrupted run resumes; records alternate healthy and CHF so that a partial
run covers both groups. The summary states how many windows each figure covers.
"""

from __future__ import annotations

import functools
import os
import re
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    bootstrap_ci,
    code_stamp,
    daytime_window,
    describe_fit,
    fit_settings,
    interleave,
    modelled_intervals,
    parse,
    read_json,
    rescaling,
    reusable,
    run_fit,
    write_json,
    write_table,
)
from _window_screens import write_screens

STEM = "10_model_adequacy"
SEED = 20261216
GROUP = {"nsr2db": "healthy", "chf2db": "CHF"}
QUICK_RECORDS = ("nsr001",)
QUICK_WINDOW = 200
PPC_STATS = ("sdnn", "rmssd", "hurst_rs", "dfa_alpha1", "dfa_alpha2")
TONES = ("lam_sym", "lam_int", "lam_vag", "sym", "parasym")


def make_models() -> dict:
    """The models of the study by column name (fresh objects: HistoryRates binds its center to
    each window's mean RR when fitted)."""
    from cardiotone.models import ConstantRates, FeedbackRates, HistoryRates, InverseGaussianAR

    return {
        "constant": ConstantRates(),
        "feedback": FeedbackRates(),
        "history1": HistoryRates(order=1, thresholds="fixed"),
        "history2": HistoryRates(order=2, thresholds="fixed"),
        "history4": HistoryRates(order=4, thresholds="fixed"),
        "history2_rf": HistoryRates(order=2, thresholds="fixed", rate_feedback=True),
        "history2_ig": HistoryRates(order=2, thresholds="inverse_gaussian"),
        "history1_gauss": HistoryRates(order=1, thresholds="gaussian"),
        "history2_gauss": HistoryRates(order=2, thresholds="gaussian"),
        "history4_gauss": HistoryRates(order=4, thresholds="gaussian"),
        "history8_gauss": HistoryRates(order=8, thresholds="gaussian"),
        "history8_gauss_rf": HistoryRates(order=8, thresholds="gaussian", rate_feedback=True),
        "igar2": InverseGaussianAR(order=2),
        "igar9": InverseGaussianAR(order=9),
    }


DEFAULT_MODELS = (
    "constant",
    "feedback",
    "history1",
    "history2",
    "history4",
    "history2_gauss",
    "history4_gauss",
    "history8_gauss",
    "igar9",
)


def window_of(rec, quick: bool):
    win, k = daytime_window(rec)
    return (win.window(0, beats=QUICK_WINDOW) if quick else win), k


def check_fit(fit, seed: int, quick: bool) -> dict:
    """Time rescaling, LOO, prior edges, identification and PPC figures of one fit."""
    from cardiotone.checks.goodness import autocorrelation
    from cardiotone.checks.identification import identification
    from cardiotone.checks.ppc import ppc_statistics

    u = fit.model.pit(np.median(fit.draws(), axis=0), fit.data, rng=seed)
    acf = autocorrelation(u, lags=range(1, 21))
    iv = modelled_intervals(fit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        loo = fit.loo(intervals=iv)
    ident = identification(fit, rng=seed)
    from cardiotone.errors import BadInput

    try:
        ppc = ppc_statistics(fit, PPC_STATS, draws=20 if quick else 200, rng=seed)
        ppc_error = None
    except BadInput as exc:  # a draw's simulated RR went <= 0: no PPC, the fit's checks stand
        nan = [np.nan] * len(PPC_STATS)
        ppc = pd.DataFrame({"p_value": nan, "observed": nan, "predictive_mean": nan}, PPC_STATS)
        ppc_error = str(exc)
    table = fit.summary()
    out = {
        "converged": bool(fit.convergence.converged),
        "failed": list(fit.convergence.failed),
        **rescaling(fit, draws=10 if quick else 50, seed=seed),
        "acf_lags_outside_at_median": int(np.sum(np.abs(acf.acf) > acf.band)),
        "elpd_loo": float(loo.elpd),
        "elpd_loo_se": float(loo.se),
        "interval": iv.tolist(),
        "elpd_i": np.asarray(loo.elpd_i).ravel().tolist(),
        "prior_edges": sorted(fit.prior_edges()),
        "labels": {k: str(v) for k, v in ident["label"].items()},
        "contraction": {k: float(v) for k, v in ident["contraction"].items()},
        "medians": {k: float(table.loc[k, "median"]) for k in table.index},
        "ppc_p": {s: float(ppc.loc[s, "p_value"]) for s in PPC_STATS},
        "ppc_observed": {s: float(ppc.loc[s, "observed"]) for s in PPC_STATS},
        "ppc_predicted": {s: float(ppc.loc[s, "predictive_mean"]) for s in PPC_STATS},
        "ppc_error": ppc_error,
    }
    return out


def pointprocess_reference(win) -> dict:
    """pointprocess's full regression on the window, with the standard KS of its taus; its
    progress bar (written by C++ to stdout) is silenced; a refusal is recorded."""
    import pointprocess as pp

    from cardiotone.checks.goodness import autocorrelation, ks_test

    events = np.concatenate([[win.times[0] - win.rr[0]], win.times])
    fd = sys.stdout.fileno()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            sys.stdout.flush()
            os.dup2(null.fileno(), fd)
            res = pp.compute_full_regression(
                events, 60.0, 0.005, 9, True, True, 0.02, pp.Distributions.InverseGaussian, 1000
            )
    except (ValueError, RuntimeError) as exc:
        return {"refused": str(exc).splitlines()[0][:200]}
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)
    taus = np.asarray(res.taus, dtype=float)
    u = 1.0 - np.exp(-taus[np.isfinite(taus)])
    ks, acf = ks_test(u), autocorrelation(u, lags=[1])
    return {
        "n": int(u.size),
        "ks": float(ks.distance),
        "ks_band": float(ks.band),
        "ks_inside": bool(ks.distance <= ks.band),
        "ks_reported": float(res.stats.ks_distance),
        "acf1": float(acf.acf[0]),
        "acf_band": float(acf.band),
        "acf_inside": bool(abs(acf.acf[0]) <= acf.band),
    }


@functools.cache
def result_keys() -> frozenset[str]:
    """The keys of a record's results that are models' (the study's and pointprocess)."""
    return frozenset(make_models()) | {"pointprocess"}


def fresh(results: dict) -> dict:
    """A record's results without the models made by code that has changed since (their
    src/ files, :func:`_common.reusable`): a resumed run recomputes them, and the summary
    leaves them out, so every figure it gives is this code's."""
    keys = result_keys()
    return {k: v for k, v in results.items() if k not in keys or reusable(v.get("code"), __file__)}


def record_job(job) -> dict:
    """Compute (or resume) one record's models; never raises (errors are recorded)."""
    name, folder, models, quick = job
    import cardiotone

    path = Path(folder) / f"{name}.json"
    key = {"quick": quick, "fit": fit_settings(quick), "seed": SEED}
    res = read_json(path) if path.is_file() else {}
    if res.get("settings") != key:
        res = {"settings": key}
    built = make_models()
    res = fresh(res)  # a stale model is recomputed
    rec = cardiotone.load_record(name, download=False)
    win, k = window_of(rec, quick)
    res.update(record=name, group=GROUP.get(rec.db, rec.db), start_index=k, n=len(win))
    seed = SEED + sum(map(ord, name)) * 7
    for m in models:
        if m in res:
            continue
        t0 = time.perf_counter()
        try:
            if m == "pointprocess":
                value = pointprocess_reference(win)
            else:
                fit = run_fit(built[m], win, seed=seed, quick=quick)
                value = check_fit(fit, seed, quick)
                value["config"] = fit.model.config()
        except Exception as exc:  # recorded, the run goes on with the next model
            value = {"error": f"{type(exc).__name__}: {exc}"}
        value["wall_s"] = time.perf_counter() - t0
        value["code"] = code_stamp()
        res[m] = value
        now = read_json(path) if path.is_file() else {}  # other runners may have added models
        if now.get("settings") == key:
            res = {**fresh(now), **res}
        write_json(path, res)
    return res


# ------------------------------------------------------------------------------ summary
def model_table(records: list[dict], models) -> pd.DataFrame:
    rows = []
    for m in models:
        res = [r[m] for r in records if m in r and "error" not in r[m]]
        if not res:
            continue
        if m == "pointprocess":
            ok = [r for r in res if "refused" not in r]
            rows.append(
                {
                    "model": m,
                    "windows": len(res),
                    "refused": len(res) - len(ok),
                    "ks_inside": np.mean([r["ks_inside"] for r in ok]) if ok else np.nan,
                    "acf1_inside": np.mean([r["acf_inside"] for r in ok]) if ok else np.nan,
                    "both_inside": (
                        np.mean([r["ks_inside"] and r["acf_inside"] for r in ok]) if ok else np.nan
                    ),
                    "ks_median": np.median([r["ks"] for r in ok]) if ok else np.nan,
                    "acf1_median": np.median([r["acf1"] for r in ok]) if ok else np.nan,
                }
            )
            continue
        tone_edges = [any(t in r["prior_edges"] for t in TONES) for r in res]
        ppc_ok = [
            all((r["ppc_p"][s] or 0.0) > 0.05 for s in ("dfa_alpha1", "rmssd", "sdnn")) for r in res
        ]
        rows.append(
            {
                "model": m,
                "windows": len(res),
                "converged": np.mean([r["converged"] for r in res]),
                "ks_inside": np.mean([r["ks_inside"] for r in res]),
                "acf1_inside": np.mean([r["acf_inside"] for r in res]),
                "both_inside": np.mean([r["ks_inside"] and r["acf_inside"] for r in res]),
                "ks_median": np.median([r["ks_median"] for r in res]),
                "acf1_median": np.median([r["acf1_median"] for r in res]),
                "tone_at_prior_edge": np.mean(tone_edges),
                "ppc_alpha1_rmssd_sdnn_ok": np.mean(ppc_ok),
                **{
                    f"ppc_{s}_ok": np.mean([(r["ppc_p"][s] or 0.0) > 0.05 for r in res])
                    for s in PPC_STATS
                },
                "ppc_not_computable": np.mean([bool(r.get("ppc_error")) for r in res]),
            }
        )
    return pd.DataFrame(rows)


def common_elpd(r: dict, models) -> dict:
    """Summed pointwise PSIS-LOO elpd of each fitted model of record ``r`` over the intervals
    every one of them models (history-dependent models condition on different numbers)."""
    have = [m for m in models if m in r and "error" not in r[m]]
    if not have:
        return {}
    common = sorted(set.intersection(*(set(r[m]["interval"]) for m in have)))
    return {
        m: float(np.asarray(r[m]["elpd_i"])[np.isin(r[m]["interval"], common)].sum()) for m in have
    }


def with_loo_order(records: list[dict]) -> list[dict]:
    """Each record with ``history_loo``: the jittered race (``history<p>_gauss``) at the order
    PSIS-LOO prefers among the orders fitted to that window (item 4 of the study: the order is
    chosen by LOO), with its choice; only on windows where the default order
    (``HistoryRates()``, history8_gauss) was fitted."""
    orders = [m for m in make_models() if m.startswith("history") and m.endswith("_gauss")]
    out = []
    for r in records:
        tot = common_elpd(r, orders)
        r = dict(r)
        if "history8_gauss" in tot:
            best = max(tot, key=tot.get)
            r["history_loo"] = {**r[best], "chosen": best}
        out.append(r)
    return out


def loo_winners(records: list[dict], models) -> tuple[pd.DataFrame, dict]:
    """Per record, the model with the highest elpd summed over the intervals every fitted model
    models; and, per record, HistoryRates' best order against IG-AR on those intervals."""
    fitted = [m for m in models if m != "pointprocess"]
    wins = {m: 0 for m in fitted}
    rows, hist_vs_igar = [], []
    for r in records:
        tot = common_elpd(r, fitted)
        have = list(tot)
        if len(have) < 2:
            continue
        best = max(tot, key=tot.get)
        wins[best] += 1
        chosen = r.get("history_loo", {}).get("chosen")
        rows.append(
            {
                "record": r["record"],
                "group": r["group"],
                "winner": best,
                "history_order_by_loo": chosen,
                **tot,
            }
        )
        hist = [m for m in have if m.startswith("history")]
        igar = [m for m in have if m.startswith("igar")]
        if hist and igar:
            h, g = max(hist, key=tot.get), max(igar, key=tot.get)
            hist_vs_igar.append(tot[h] > tot[g])
    summary = {"winners": wins, "history_ahead_of_igar": hist_vs_igar}
    return pd.DataFrame(rows), summary


DISAGREE = re.compile(
    r"ensembles disagree: R-hat between the \d+ ensembles ([\d.]+|nan|inf) for (\S+) "
    r"\(ensemble medians ([^)]*)\); median log density of ensemble \S+ is ([\d.]+) below"
)  # the message of cardiotone._mcmc._disagreement


def ensemble_disagreement(records: list[dict], model: str) -> pd.DataFrame:
    """Windows whose ``model`` fit failed the 'ensembles disagree' criterion, read from the
    fit's convergence messages: the worst parameter, the ensembles' medians of it, their
    ratio (larger over smaller, for a positive parameter) and the log-density gap."""
    rows = []
    for r in records:
        for msg in r.get(model, {}).get("failed", []):
            hit = DISAGREE.match(msg)
            if msg.startswith("ensembles disagree") and hit is None:
                raise ValueError(f"{r['record']}: unparsed convergence message {msg!r}")
            if hit is None:
                continue
            rhat, name, medians, gap = hit.groups()
            med = np.array([float(x) for x in medians.split(",")])
            positive = bool(np.all(med > 0))
            rows.append({
                "record": r["record"], "group": r["group"], "parameter": name,
                "rhat_between": float(rhat), "ensemble_medians": medians,
                "ratio": float(med.max() / med.min()) if positive else np.nan,
                "log_density_gap": float(gap),
            })  # fmt: skip
    return pd.DataFrame(rows, columns=["record", "group", "parameter", "rhat_between",
                                       "ensemble_medians", "ratio", "log_density_gap"])  # fmt: skip


def group_tones(records: list[dict], model: str) -> list[dict]:
    """Healthy vs CHF: bootstrap AUC (P(healthy > CHF)) of the model's tone medians."""
    out = []
    res = [r for r in records if model in r and "error" not in r[model]]
    if not res:
        return out
    keys = [
        k
        for k in ("P_vag", "lam_vag", "lam_sym", "P_sym", "b_vag_1", "mean_wait", "jitter")
        if k in res[0][model]["medians"]
    ]
    for k in keys:
        h = np.array([r[model]["medians"][k] for r in res if r["group"] == "healthy"])
        c = np.array([r[model]["medians"][k] for r in res if r["group"] == "CHF"])
        if h.size < 2 or c.size < 2:
            continue

        def auc(a, b):
            return float(np.mean(a[:, None] > b[None, :]) + 0.5 * np.mean(a[:, None] == b[None, :]))

        _, lo, hi = bootstrap_ci(auc, h, c, rng=1)
        labels = [r[model]["labels"].get(k, "-") for r in res]
        out.append(
            {
                "model": model,
                "quantity": k,
                "n_healthy": int(h.size),
                "n_chf": int(c.size),
                "median_healthy": float(np.median(h)),
                "median_chf": float(np.median(c)),
                "auc_healthy_gt_chf": auc(h, c),
                "auc_lo": lo,
                "auc_hi": hi,
                "share_identified": float(np.mean([x == "identified" for x in labels])),
            }
        )
    return out


def main(argv=None):
    def extra(p):
        p.add_argument("--jobs", type=int, default=1, help="worker processes")
        p.add_argument("--records", nargs="*", help="only these records")
        p.add_argument(
            "--models",
            nargs="*",
            default=[*DEFAULT_MODELS, "pointprocess"],
            choices=[*make_models(), "pointprocess"],
            help="models to fit (pointprocess: the external IG-AR reference)",
        )
        p.add_argument("--summary-only", action="store_true", help="summarise cached records")

    args = parse(STEM, __doc__.splitlines()[0], argv, extra)
    import cardiotone

    if args.records:
        names = list(args.records)
    elif args.quick:
        names = list(QUICK_RECORDS)
    else:
        names = interleave(cardiotone.list_records("nsr2db"), cardiotone.list_records("chf2db"))
    models = ["constant", "history1", "igar2"] if args.quick else list(args.models)
    folder = args.out / "records"
    folder.mkdir(exist_ok=True)
    code_stamp()  # the code this run is, read before any fit (the workers fork with it)
    jobs = [(n, str(folder), models, bool(args.quick)) for n in names]
    t0 = time.perf_counter()
    if not args.summary_only:
        if args.jobs > 1:
            import multiprocessing as mp

            with mp.get_context("fork").Pool(args.jobs) as pool:
                list(pool.imap_unordered(record_job, jobs))
        else:
            for j in jobs:
                record_job(j)
    records = [
        fresh(read_json(folder / f"{n}.json")) for n in names if (folder / f"{n}.json").is_file()
    ]
    records = [r for r in records if result_keys() & set(r)]  # windows with a model of this code
    failed = {
        r["record"]: {m: r[m]["error"] for m in models if m in r and "error" in r[m]}
        for r in records
        if any(m in r and "error" in r[m] for m in models)
    }
    records = with_loo_order(records)
    all_models = [m for m in [*make_models(), "pointprocess"] if any(m in r for r in records)]
    table = model_table(records, [*all_models, "history_loo"])
    write_table(
        table,
        args.out,
        "models",
        "Per model: windows fitted, share converged, share with the median KS distance inside "
        "its 95% band, with |lag-1 ACF of Phi^-1(u)| inside +-1.96/sqrt(M), both, medians, share "
        "with a tone at a prior edge, and shares with PPC p > 0.05 (200 draws) for each "
        f"statistic. Fits: {describe_fit(args.quick)}. pointprocess: full regression, IG, AR 9, "
        "60 s windows; KS from its taus by the standard statistic. history_loo: per window, "
        "the history<p>_gauss whose order PSIS-LOO prefers among those fitted to it, on the "
        "windows where the default order 8 was fitted (loo.md names the choice).",
    )
    winners, loo = loo_winners(records, all_models)
    write_table(
        winners,
        args.out,
        "loo",
        "Per record: summed PSIS-LOO elpd of each model over the intervals every fitted model "
        "models, the winner, and the order of the jittered race (history<p>_gauss) that "
        "LOO prefers among those fitted to the window (history_order_by_loo).",
    )
    tones = []
    for m in [*all_models, "history_loo"]:
        if m != "pointprocess":
            tones += group_tones(records, m)
    tones = pd.DataFrame(tones)
    write_table(
        tones,
        args.out,
        "tones",
        "Healthy vs CHF per model and tone: medians of the posterior medians, AUC = P(healthy > "
        "CHF) with a 95% bootstrap interval (2000 resamples), and the share of windows where "
        "the tone is identified (posterior contraction >= 0.99, no prior edge).",
    )
    screens = write_screens(names, args.out, SEED)
    disagree = ensemble_disagreement(records, "history8_gauss")
    write_table(
        disagree,
        args.out,
        "ensembles",
        "Per window where the default history8_gauss fit's ensembles disagree (the sampler's "
        "'ensembles disagree' criterion): the parameter with the largest between-ensemble "
        "R-hat, each ensemble's median of it, the ratio of the larger median to the smaller, "
        "and how far the lower ensemble's median log density is below the higher's. A ratio "
        "far from 1 on a rate or a threshold means the ensembles put another channel in charge "
        "of the beats at nearly the same density: which channel that is, is not identified.",
    )
    write_json(
        args.out / "summary.json",
        {
            "records": len(records),
            "records_planned": len(names),
            **screens,
            "ensembles_disagree": {
                "model": "history8_gauss",
                "fits": sum(
                    "history8_gauss" in r and "failed" in r["history8_gauss"] for r in records
                ),
                "disagree": len(disagree),
                "ratio_over_10": int((disagree.ratio > 10).sum()),
                "ratio_over_1_5": int((disagree.ratio > 1.5).sum()),
            },
            "models": table.to_dict(orient="records"),
            "loo_winners": loo["winners"],
            "history_order_by_loo": dict(
                sorted(
                    Counter(
                        r["history_loo"]["chosen"] for r in records if "history_loo" in r
                    ).items()
                )
            ),
            "history_ahead_of_igar": {
                "n": len(loo["history_ahead_of_igar"]),
                "ahead": int(np.sum(loo["history_ahead_of_igar"])),
            },
            "tones": tones.to_dict(orient="records"),
            "failed": failed,
            "wall_s": time.perf_counter() - t0,
            "settings": {"fit": fit_settings(args.quick), "seed": SEED, "quick": args.quick},
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
