"""The four models on nsr001, in its cohort window and over the whole 24 h record: ConstantRates,
FeedbackRates, the default race with history HistoryRates() and InverseGaussianAR(9).

- ``window``: analysis 10's fits of nsr001's daytime window (1000 NN intervals from 2 h after
  the start), with its figures: posterior median KS distance and lag-1 ACF of Phi^-1(u) over 50
  draws against their bands, PSIS-LOO elpd, PPC p-values (200 draws), convergence. They are
  reused from 10's cache when made by the current code (``_common.reusable``), else fitted here
  the same way (``record_job`` of analysis 10, same seeds and settings).
- ``24h``: every model on the whole cleaned record (about 106 000 intervals). A converged
  emcee run of the default race on it is beyond the budget of an analysis (its kernel costs
  about 0.3 us per interval and row, so ~1e6 posterior evaluations take ~10 CPU-h), so this
  part is a maximum a posteriori (MAP) fit under the default priors, not a posterior. The
  race's likelihood is multimodal, so the search starts from several points: the window's
  posterior medians (for HistoryRates the thresholds moved by sum(a) times the change of
  center, which gives the same shifted thresholds) and the posterior modes
  (``_mcmc.find_mode``) of START_WINDOWS windows of 1000 intervals spread over the record,
  and for the models of WHOLE_SEARCH the mode search over the whole record itself. A
  Nelder-Mead screening from each (SCREEN_EVALS evaluations per parameter); from the POLISHED
  best ends BFGS on central differences, then Nelder-Mead restarts until one gains less than
  RESTART_TOL nats (at most MAX_RESTARTS; the last gain is recorded as the search's
  convergence check); the best end is the MAP. All in the priors' unconstrained coordinates.
  For ConstantRates and FeedbackRates analysis 09 has the 24 h posteriors; the MAP's log
  posterior can be compared with theirs. At the MAP: log-likelihood on the intervals every
  model models, AIC and BIC, the KS distance of the randomised PIT against 1.36/sqrt(M), the
  ACF of Phi^-1(u) at lags 1-20 against 1.96/sqrt(M), and plug-in predictive p-values
  (two-sided mid-p) of SDNN, RMSSD, R/S Hurst, DFA alpha_1 and alpha_2 over ``REPLICATES``
  records simulated at the MAP (each continuing the observed record, rounded to 1/128 s).
  Plug-in p-values ignore the parameters' uncertainty, which over 106 000 intervals is small
  beside the predictive spread.

The MAP fits are cached in ``map24h/<model>.json`` with the code that made them, so a run
resumes. Writes ``window.csv/.md``, ``map24h.csv/.md``, ``tones.csv/.md``, ``acf24h.png`` and
``summary.json``.
"""

from __future__ import annotations

import inspect
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    OUTPUT,
    code_stamp,
    figure,
    parse,
    read_json,
    reusable,
    save_figure,
    write_json,
    write_table,
)

STEM = "16_four_models_nsr001"
#: run_all.py runs this script after 10_model_adequacy, whose window fits and code it uses.
RUN_AFTER = "10_model_adequacy"
SEED = 20261222
RECORD = "nsr001"
MODELS = ("constant", "feedback", "history8_gauss", "igar9")
LABEL = {
    "constant": "ConstantRates()",
    "feedback": "FeedbackRates() (delays 8, 2 beats)",
    "history8_gauss": "HistoryRates() (order 8, Gaussian thresholds)",
    "igar9": "InverseGaussianAR(9)",
}
PPC_STATS = ("sdnn", "rmssd", "hurst_rs", "dfa_alpha1", "dfa_alpha2")
REPLICATES = 20
TONES = ("lam_sym", "lam_int", "lam_vag", "P_vag", "jitter", "a_sum")
START_WINDOWS = 4  # windows over the record whose posterior modes start the 24 h search
#: Models whose whole-record mode search (differential evolution over ~25 000 posterior
#: evaluations) is affordable: a grouped (constant) or 3 ms per-row (feedback) likelihood;
#: the race with history and IG-AR cost 34 and 15 ms per row on 106 000 intervals (4 and 2 h).
WHOLE_SEARCH = ("constant", "feedback")
SCREEN_EVALS = 50  # Nelder-Mead evaluations per parameter from every start
POLISHED = 2  # best screened ends that BFGS and the restarts polish
RESTART_TOL = 1.0  # nats: Nelder-Mead restarts until the last one gains less
MAX_RESTARTS = 20
QUICK_BEATS = 3000  # quick: the "whole record" is the first 3000 intervals


def adequacy():
    """Analysis 10 as a module (its models, window fits and checks)."""
    from run_all import load

    return load(Path(__file__).resolve().parent / "10_model_adequacy.py")


def window_results(a10, out: Path, quick: bool) -> dict:
    """Analysis 10's results for the window, seeded from its cache (fresh entries only)."""
    folder = out / "window"
    folder.mkdir(exist_ok=True)
    cached = OUTPUT / a10.STEM / "records" / f"{RECORD}.json"
    mine = folder / f"{RECORD}.json"
    if not quick and cached.is_file():
        theirs = a10.fresh(read_json(cached))
        now = a10.fresh(read_json(mine)) if mine.is_file() else {}
        if theirs.get("settings") == now.get("settings", theirs.get("settings")):
            write_json(mine, {**theirs, **now})
    models = ["constant", "history1", "igar2"] if quick else list(MODELS)
    return a10.record_job((RECORD, str(folder), models, quick)), models


def start_point(model, medians: dict, window_center) -> np.ndarray:
    """The window's posterior medians in ``model``'s order; thresholds moved to its center."""
    theta = np.array([medians[n] for n in model.param_names], dtype=float)
    if window_center is not None and "a_1" in model.param_names:
        a_sum = sum(medians[f"a_{j}"] for j in range(1, model.order + 1))
        for n in ("T_sym", "T_int", "T_vag"):
            theta[model.param_names.index(n)] += a_sum * (model.center - window_center)
    return theta


def window_starts(model, pri, rec, quick: bool) -> list[tuple[str, np.ndarray]]:
    """Posterior modes (``_mcmc.find_mode``: differential evolution from prior draws) of
    START_WINDOWS windows of 1000 intervals spread over the record: starts for the 24 h search
    from the regimes of the day (the race's likelihood is multimodal: one local search from a
    single start ended 956 nats below analysis 09's 24 h posterior for ConstantRates)."""
    from cardiotone._mcmc import LogPosterior, find_mode

    n, count = (300, 1) if quick else (1000, START_WINDOWS)
    out = []
    for i, k in enumerate(np.linspace(0, len(rec) - n, count).astype(int)):
        win = rec.window(int(k), beats=n)
        post = LogPosterior(model, win, pri)
        z = find_mode(post, np.random.default_rng([SEED, i]), restarts=1 if quick else 3)[0][0]
        hours = (win.times[0] - win.rr[0] - (rec.times[0] - rec.rr[0])) / 3600
        out.append((f"mode of the window at {hours:.1f} h", pri.from_unconstrained(z[None])[0][0]))
    return out


def whole_mode(model, pri, data, quick: bool) -> np.ndarray:
    """The posterior mode of the whole record by ``_mcmc.find_mode`` (as ``cardiotone.fit``
    starts its walkers), for the models of WHOLE_SEARCH."""
    from cardiotone._mcmc import LogPosterior, find_mode

    post = LogPosterior(model, data, pri)
    z = find_mode(post, np.random.default_rng([SEED, 99]), restarts=1 if quick else 3)[0][0]
    return pri.from_unconstrained(z[None])[0][0]


def map_fit(model, data, starts, quick: bool) -> dict:
    """The MAP over ``data`` from ``starts`` ((label, theta) pairs): a screening Nelder-Mead
    from each, then from the POLISHED best ends BFGS on central differences and Nelder-Mead
    restarts until one gains less than RESTART_TOL nats, in unconstrained coordinates."""
    from scipy.optimize import minimize

    from cardiotone._mcmc import LogPosterior
    from cardiotone.priors import resolve

    pri = resolve(model, None)
    post = LogPosterior(model, data, pri)
    evals = [0]

    def energy(z):
        evals[0] += 1
        v = post(z[None])[0]
        return -v if np.isfinite(v) else 1e300

    ts = [j for j, n in enumerate(model.param_names) if n in ("T_sym", "T_int", "T_vag")]
    nm = {"xatol": 1e-5, "fatol": 1e-4, "adaptive": True}
    nd = model.ndim
    screened = []
    for label, theta0 in starts:
        for f in np.linspace(1.0, 0.5, 51) if ts else (1.0,):  # the record's shortest RR can
            theta = theta0.copy()  # be shorter than a window's: thresholds into the support
            theta[ts] *= f
            z0 = pri.to_unconstrained(theta[None])[0]
            e0 = energy(z0)
            if e0 < 1e300:
                break
        if not e0 < 1e300:
            screened.append({"start": label, "log_posterior_start": None})
            continue
        r = minimize(energy, z0, method="Nelder-Mead",
                     options={**nm, "maxfev": (20 if quick else SCREEN_EVALS) * nd})  # fmt: skip
        screened.append({"start": label, "log_posterior_start": -e0,
                         "log_posterior_screened": -r.fun, "z": r.x})  # fmt: skip
    ok = sorted((s for s in screened if "z" in s), key=lambda s: -s["log_posterior_screened"])
    if not ok:
        raise ValueError(f"{model.name}: no start is inside the support on the whole record")
    ends = []
    for s in ok[:POLISHED]:
        bfgs = minimize(energy, s["z"], method="BFGS", jac="3-point",
                        options={"maxiter": 10 if quick else 500})  # fmt: skip
        screened_fun = -s["log_posterior_screened"]
        z, fun = (bfgs.x, bfgs.fun) if bfgs.fun < screened_fun else (s["z"], screened_fun)
        gain, rounds = np.inf, 0
        while gain > RESTART_TOL and rounds < (1 if quick else MAX_RESTARTS):
            again = minimize(energy, z, method="Nelder-Mead",
                             options={**nm, "maxfev": (10 if quick else 100) * nd})  # fmt: skip
            gain, rounds = max(fun - again.fun, 0.0), rounds + 1
            z, fun = (again.x, again.fun) if again.fun < fun else (z, fun)
        s.update(log_posterior=-fun, bfgs=-bfgs.fun, restarts=rounds, restart_gain=gain)
        ends.append((fun, z, s))
    fun, z, won = min(ends, key=lambda e: e[0])
    theta = pri.from_unconstrained(np.asarray(z)[None])[0][0]
    return {
        "theta": dict(zip(model.param_names, map(float, theta), strict=True)),
        "log_posterior": float(-fun),
        "start": won["start"],
        "restart_gain": float(won["restart_gain"]),
        "starts": [{k: v for k, v in s.items() if k != "z"} for s in screened],
        "evaluations": int(evals[0]),
    }


def checks_at(model, data, theta: np.ndarray, common: np.ndarray) -> dict:
    """Log-likelihood on ``common`` intervals, time rescaling and plug-in PPC at ``theta``."""
    from cardiotone.checks.goodness import autocorrelation, ks_test
    from cardiotone.checks.ppc import p_values, statistic_values
    from cardiotone.errors import BadInput

    c = model.n_conditioning
    ll = model.log_likelihood(theta[None], data, pointwise=True)[0]
    index = np.arange(c, len(data))
    u = np.asarray(model.pit(theta[None], data, rng=SEED))[0]
    ks, acf = ks_test(u), autocorrelation(u, lags=range(1, 21))
    options = {}
    if "resolution" in inspect.signature(model.simulate).parameters:
        options["resolution"] = data.resolution
    thetas = np.repeat(theta[None], REPLICATES, axis=0)
    try:
        sims = model.simulate(thetas, len(data), rng=SEED, history=data, **options)
        sims = sims if isinstance(sims, (list, tuple)) else [sims]
        rr = np.stack([np.asarray(getattr(s, "rr", s), dtype=float) for s in sims])
        predicted, ppc_error = statistic_values(rr, PPC_STATS), None
    except BadInput as exc:  # simulated RR <= 0 at the MAP: the PPC is not computable
        predicted = {s: np.array([np.nan]) for s in PPC_STATS}
        ppc_error = str(exc)
    observed = statistic_values(data.rr, PPC_STATS)
    out = {
        "loglik_common": float(ll[np.isin(index, common)].sum()),
        "n_modelled": int(u.size),
        "ks": ks.distance,
        "ks_band": ks.band,
        "acf1": float(acf.acf[0]),
        "acf_band": acf.band,
        "acf": acf.acf.tolist(),
        "acf_lags_outside": int(np.sum(np.abs(acf.acf) > acf.band)),
        "ppc_error": ppc_error,
    }
    for s in PPC_STATS:
        obs = float(np.ravel(observed[s])[0])
        out[f"{s}_observed"] = obs
        out[f"{s}_predicted"] = float(np.mean(predicted[s]))
        out[f"{s}_p"] = p_values(predicted[s], obs)[1]
    return out


def common_intervals(models: dict, data) -> np.ndarray:
    """Indices of the intervals every model models."""
    sets = [
        np.arange(m.n_conditioning, len(data))[m.modelled(data)] for m in models.values()
    ]  # fmt: skip
    out = sets[0]
    for s in sets[1:]:
        out = np.intersect1d(out, s)
    return out


def whole_record(a10, window: dict, models: list, out: Path, quick: bool) -> dict:
    """The MAP fits and their checks over the whole record (cached per model)."""
    import cardiotone
    from cardiotone.priors import resolve

    rec = cardiotone.load_record(RECORD, download=False)
    data = rec.window(0, beats=QUICK_BEATS) if quick else rec
    built = {m: a10.make_models()[m].bind(data) for m in models}
    common = common_intervals(built, data)
    folder = out / "map24h"
    folder.mkdir(exist_ok=True)
    results = {}
    for name, model in built.items():
        path = folder / f"{name}.json"
        if path.is_file() and not quick:
            res = read_json(path)
            if reusable(res.get("code"), __file__) and res.get("data") == data.sha256:
                results[name] = res
                continue
        t0 = time.perf_counter()
        win = window[name]
        theta0 = start_point(model, win["medians"], win.get("config", {}).get("center"))
        pri = resolve(model, None)
        starts = [("median of the window at 2 h (analysis 10)", theta0)]
        starts += window_starts(model, pri, data, quick)
        if name in WHOLE_SEARCH:
            starts.append(("mode of the whole record", whole_mode(model, pri, data, quick)))
        res = map_fit(model, data, starts, quick)
        theta = np.array([res["theta"][n] for n in model.param_names])
        res.update(checks_at(model, data, theta, common))
        res.update(k=int(model.ndim), n_common=int(common.size), data=data.sha256,
                   derived={k: float(np.ravel(v)[0]) for k, v in model.derived(theta).items()},
                   seconds=time.perf_counter() - t0, code=code_stamp())  # fmt: skip
        write_json(path, res)
        results[name] = res
    return results


def plot_acf(results: dict, out: Path) -> None:
    """ACF of Phi^-1(u) at the MAP, lags 1-20: every model, and the two with history on the
    scale of the white-noise band."""
    fig, axes = figure(1, 2, size=(10.0, 3.6))
    band = next(iter(results.values()))["acf_band"]
    history = [m for m in results if m not in ("constant", "feedback")]
    color = {name: f"C{i}" for i, name in enumerate(results)}  # the same in both panels
    for ax, names in zip(axes.ravel(), (list(results), history), strict=True):
        for name in names:
            ax.plot(np.arange(1, 21), results[name]["acf"], marker="o", ms=3, label=name,
                    color=color[name])  # fmt: skip
        ax.axhspan(-band, band, color="0.85", label="95% band")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("lag (intervals)")
        ax.legend(fontsize=7)
    axes.ravel()[0].set_ylabel("ACF of Phi^-1(u) at the MAP")
    fig.suptitle(f"{RECORD}, whole record: autocorrelation of the rescaled intervals", fontsize=9)
    save_figure(fig, out, "acf24h")


def main(argv=None) -> int:
    args = parse(STEM, __doc__.splitlines()[0], argv)
    code_stamp()
    a10 = adequacy()
    window, models = window_results(a10, args.out, args.quick)
    ok = [m for m in models if "error" not in window.get(m, {"error": "missing"})]
    failed = {m: window[m]["error"] for m in models if m not in ok}
    rows = []
    for m in ok:
        w = window[m]
        rows.append({"model": LABEL.get(m, m), "converged": w["converged"],
                     "ks_median": w["ks_median"], "ks_band": w["ks_band"],
                     "acf1_median": w["acf1_median"], "acf_band": w["acf_band"],
                     "elpd_loo": w["elpd_loo"],
                     **{f"{s}_p": w["ppc_p"][s] for s in PPC_STATS}})  # fmt: skip
    write_table(
        pd.DataFrame(rows),
        args.out,
        "window",
        f"{RECORD}, window of 1000 intervals from 2 h (analysis 10's fits, its seeds and "
        "sampler settings): posterior-median KS distance over 50 draws against its 95% band, "
        "median lag-1 ACF of Phi^-1(u) against 1.96/sqrt(M), PSIS-LOO elpd (each model's own "
        "modelled intervals; analysis 10 compares them on the common ones), PPC two-sided "
        "p-values over 200 posterior-predictive records.",
    )
    results = whole_record(a10, window, ok, args.out, args.quick)
    table = pd.DataFrame(
        [
            {
                "model": LABEL.get(m, m),
                "k": r["k"],
                "loglik": r["loglik_common"],
                "aic": 2 * r["k"] - 2 * r["loglik_common"],
                "bic": r["k"] * np.log(r["n_common"]) - 2 * r["loglik_common"],
                "ks": r["ks"],
                "ks_band": r["ks_band"],
                "acf1": r["acf1"],
                "acf_band": r["acf_band"],
                "acf_lags_outside": r["acf_lags_outside"],
                **{f"{s}_p": r[f"{s}_p"] for s in PPC_STATS},
                "evaluations": r["evaluations"],
                "restart_gain": r["restart_gain"],
                "start": r["start"],
                "seconds": r["seconds"],
            }
            for m, r in results.items()
        ]
    )
    n_common = next(iter(results.values()))["n_common"]
    write_table(
        table,
        args.out,
        "map24h",
        f"{RECORD}, whole cleaned record ({n_common} intervals that every model models): MAP "
        f"under the default priors (a multi-start local search: the window's posterior medians"
        f" and the modes of {START_WINDOWS} windows over the record, Nelder-Mead screening, "
        f"BFGS and Nelder-Mead restarts on the best; not a posterior; restart_gain: what the "
        f"last Nelder-Mead restart still gained, nats; start: where the MAP's search began). "
        f"loglik on the common intervals; AIC = 2k - 2 loglik, BIC = k log M - 2 loglik; KS "
        f"distance of the randomised PIT at the MAP against 1.36/sqrt(M); lag-1 ACF of "
        f"Phi^-1(u) against 1.96/sqrt(M) and the number of lags 1-20 outside it; plug-in "
        f"predictive two-sided mid-p over {REPLICATES} records simulated at the MAP.",
    )
    tones = [
        {"model": LABEL.get(m, m), "part": part, "tone": t, "value": src[t]}
        for m in results
        for part, src in (
            ("window median", window[m]["medians"]),
            ("24 h MAP", {**results[m]["theta"], **results[m]["derived"]}),
        )
        for t in TONES
        if t in src
    ]
    write_table(
        pd.DataFrame(tones),
        args.out,
        "tones",
        "Tones (1/s), P_vag, threshold jitter (s) and the filter sum a_sum, in the window "
        "(posterior medians) and over 24 h (MAP). Analysis 10 says which of them the window's "
        "posterior identifies.",
    )
    plot_acf(results, args.out)
    both = {m: r["ks"] <= r["ks_band"] and abs(r["acf1"]) <= r["acf_band"]
            for m, r in results.items()}  # fmt: skip
    write_json(
        args.out / "summary.json",
        {
            "record": RECORD,
            "window": {m: window[m] for m in ok},
            "map24h": results,
            "inside_both_24h": both,
            "best_bic_24h": min(
                results, key=lambda m: table.set_index("model").loc[LABEL.get(m, m), "bic"]
            ),
            "failed": failed,
        },
    )
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
