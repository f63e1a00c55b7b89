"""Rounded beat times: does the exact likelihood of rounded beat times (``rounded``) give
calibrated posteriors where the per-interval bins (``censored``) do not?

- ``coverage``: REPLICATES series of N intervals simulated from ConstantRates at TRUTH with
  exact beat times (beat 0 uniform inside its sample), rounded to 1/128 s as sample-index
  annotations are; each fitted with ConstantRates(likelihood="rounded") and ("censored") by
  :func:`cardiotone.fit` (the analyses' cohort sampler settings). Coverage of the 94% HDI of
  every parameter (with its Clopper-Pearson 95% interval), HDI widths and the posterior median
  of T_sym against the shortest recorded RR.
- ``nsr001``: the same two fits on nsr001's first 1000 intervals and on the whole cleaned
  record: posterior medians and 94% HDIs of the thresholds, and where T_sym sits against
  min RR (the censored likelihood's symptom on the whole record: T_sym at min RR + d/2);
  and whether each fit sits at its likelihood's maximum (``search``: a local optimisation
  from every fit's median), so that a fit in a local mode is not read as the likelihood's
  answer.

Per-replicate fits are appended to ``fits.csv`` as they finish, so an interrupted run resumes
(not with --quick). Writes ``fits.csv``, ``coverage.csv/.md``, ``nsr001.csv/.md``,
``search.csv/.md``, ``coverage.png`` and ``summary.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    code_stamp,
    describe_fit,
    figure,
    parse,
    reusable_row,
    run_fit,
    save_figure,
    stamp_columns,
    write_json,
    write_table,
)

STEM = "15_rounded_coverage"
SEED = 20261216
REPLICATES = 50
N = 1000
RESOLUTION = 1 / 128
#: truth: rates of nsr001's window fits, thresholds inside the data (T_sym ends up ~1 ms
#: below the shortest simulated interval, T_int and T_vag in the bulk of the RR histogram)
TRUTH = {"lam_sym": 1.2, "lam_int": 1.6, "lam_vag": 0.6,
         "T_sym": 0.503, "T_int": 0.641, "T_vag": 0.797}  # fmt: skip
LIKELIHOODS = ("rounded", "censored")
RECORD = "nsr001"
BEATS = 1000
#: sampler of the 100 replicate fits: 2 ensembles of 16 walkers (>= 2 ndim), run to the
#: package's convergence criteria (50 tau, R-hat < 1.01, bulk ESS >= 400); half the cohort's
#: 32 walkers, which the 50-tau criterion, not the ESS, keeps running
STUDY_FIT = {"nwalkers": 16, "chains": 2, "max_steps": 6000}
#: nats by which a fit's own start may end below the best start's end before the fit is said
#: to sit in a local mode (a posterior spans a few nats: on average ndim / 2 below its mode)
LOCAL_GAP = 10.0


def simulate_rounded(n: int, rng: np.random.Generator):
    """N exact Case I intervals at TRUTH, beat 0 at a uniform offset inside sample 0, every
    beat time rounded to its sample: an RRSeries at 1/128 s."""
    from cardiotone.models import ConstantRates
    from cardiotone.records import RRSeries

    theta = np.array([TRUTH[p] for p in ConstantRates().param_names])
    exact = ConstantRates(likelihood="density").simulate(theta, n, rng=rng).rr
    t = rng.uniform(-0.5, 0.5) * RESOLUTION + np.concatenate([[0.0], np.cumsum(exact)])
    samples = np.round(t / RESOLUTION)
    rr = np.diff(samples) * RESOLUTION
    return RRSeries.from_rr(
        rr, fs=1 / RESOLUTION, resolution=RESOLUTION, t0=samples[0] * RESOLUTION
    )


def fit_row(likelihood: str, data, seed: int, mode) -> dict:
    """One fit's summary: per parameter the median and 94% HDI, convergence and wall time.
    ``mode``: "study" (:data:`STUDY_FIT`) or a key of the analyses' sampler settings."""
    import warnings

    from cardiotone.inference import fit as cardiotone_fit
    from cardiotone.models import ConstantRates

    model = ConstantRates(likelihood=likelihood)
    t0 = time.perf_counter()
    if mode == "study":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            fit = cardiotone_fit(model, data, rng=seed, progress=False, max_loglik_bytes=2**26,
                                 **STUDY_FIT)  # fmt: skip
    else:
        fit = run_fit(model, data, seed=seed, quick=mode, max_loglik_bytes=2**26)
    wall = time.perf_counter() - t0
    table = fit.summary()
    row = {
        "likelihood": likelihood,
        "converged": bool(fit.convergence.converged),
        "steps": int(fit.convergence.n_steps),
        "wall_s": wall,
        "min_rr": float(data.rr.min()),
    }
    for p in fit.model.param_names:
        row[f"{p}_median"] = float(table.loc[p, "median"])
        row[f"{p}_lo"] = float(table.loc[p, "hdi94_lb"])
        row[f"{p}_hi"] = float(table.loc[p, "hdi94_ub"])
    row["T_sym_above_min_rr"] = (row["T_sym_median"] - row["min_rr"]) / RESOLUTION
    return row


def replicate_fit(rep: int, lik: str, n: int, quick) -> dict:
    """Simulate replicate ``rep`` (its own seed) and fit it under ``lik``."""
    data = simulate_rounded(n, np.random.default_rng([SEED, rep]))
    return {"replicate": rep, **fit_row(lik, data, SEED + rep, quick or "study")}


def stored_rows(path: Path, quick) -> list[dict]:
    """The rows of a resumable table (``fits.csv``, ``nsr001_fits.csv``) that this code may
    reuse: none with ``quick``; else those made by code whose src/ files this script uses
    have not changed since (``_common.reusable_row``; the others are redone)."""
    if quick or not path.is_file():
        return []
    return [r for r in pd.read_csv(path).to_dict(orient="records") if reusable_row(r, __file__)]


def coverage_part(args, n_rep: int, n: int) -> pd.DataFrame:
    """Fit every replicate under both likelihoods (resuming from ``fits.csv``), in
    ``args.jobs`` worker processes."""
    from concurrent.futures import ProcessPoolExecutor

    path = args.out / "fits.csv"
    rows = stored_rows(path, args.quick)
    have = {(int(r["replicate"]), r["likelihood"]) for r in rows}
    todo = [(rep, lik) for rep in range(n_rep) for lik in LIKELIHOODS if (rep, lik) not in have]

    def record(row):
        rows.append({**row, **stamp_columns()})
        pd.DataFrame(rows).sort_values(["replicate", "likelihood"]).to_csv(path, index=False)
        print(f"replicate {row['replicate']} {row['likelihood']}: {row['wall_s']:.1f} s, "
              f"converged {row['converged']}", file=sys.stderr, flush=True)  # fmt: skip

    if args.jobs == 1:
        for rep, lik in todo:
            record(replicate_fit(rep, lik, n, args.quick))
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            futures = [pool.submit(replicate_fit, rep, lik, n, args.quick) for rep, lik in todo]
            for fut in futures:
                record(fut.result())
    return pd.DataFrame(rows).sort_values(["replicate", "likelihood"])


def coverage_table(fits: pd.DataFrame) -> pd.DataFrame:
    """Coverage of the 94% HDIs per likelihood and parameter, with Clopper-Pearson 95% CIs."""
    from scipy.stats import binomtest

    both = fits.groupby("replicate")["likelihood"].transform("nunique") == len(LIKELIHOODS)
    fits = fits[both]  # replicates fitted under every likelihood
    out = []
    for lik, g in fits.groupby("likelihood", sort=False):
        for p, truth in TRUTH.items():
            inside = (g[f"{p}_lo"] <= truth) & (truth <= g[f"{p}_hi"])
            k, n = int(inside.sum()), len(g)
            ci = binomtest(k, n).proportion_ci(0.95)
            out.append({
                "likelihood": lik, "parameter": p, "truth": truth, "fits": n,
                "covered": k, "coverage": k / n, "ci_lo": ci.low, "ci_hi": ci.high,
                "median_bias": float((g[f"{p}_median"] - truth).mean()),
                "hdi_width": float((g[f"{p}_hi"] - g[f"{p}_lo"]).mean()),
                "converged": int(g["converged"].sum()),
            })  # fmt: skip
    cols = ["likelihood", "parameter", "truth", "fits", "covered", "coverage", "ci_lo", "ci_hi",
            "median_bias", "hdi_width", "converged"]  # fmt: skip
    return pd.DataFrame(out, columns=cols)


def nsr001_parts(args) -> list[tuple[str, object]]:
    """(label, RRSeries) of the nsr001 part: the first BEATS intervals and the whole record."""
    import cardiotone

    rec = cardiotone.load_record(RECORD, download=False)
    if args.quick:
        return [("first 200 [QUICK]", rec.window(0, beats=200))]
    return [(f"first {BEATS}", rec.window(0, beats=BEATS)), ("whole record", rec)]


def nsr001_part(args) -> pd.DataFrame:
    """Both likelihoods on nsr001's first BEATS intervals and on the whole record."""
    path = args.out / "nsr001_fits.csv"
    rows = stored_rows(path, args.quick)
    have = {(r["data"], r["likelihood"]) for r in rows}
    for label, data in nsr001_parts(args):
        if args.window_only and label == "whole record":
            continue
        for lik in LIKELIHOODS:
            if (label, lik) in have:
                continue
            row = fit_row(lik, data, SEED, args.quick)
            rows.append({"data": label, "intervals": len(data), **row, **stamp_columns()})
            pd.DataFrame(rows).to_csv(path, index=False)
            print(f"{RECORD} {label} {lik}: {row['wall_s']:.1f} s", file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


def search_check(rec: pd.DataFrame, args) -> pd.DataFrame:
    """Does each nsr001 fit sit at its likelihood's maximum, or in a local mode?

    Per data part and likelihood, the sampler's target (the log posterior in its sampling
    parametrisation, default priors) is maximised by Nelder-Mead from the posterior median of
    every fit on those data; a median outside the likelihood's support (``censored`` ends
    T_sym at min RR + d/2, ``rounded`` at min RR + d) first has T_sym moved down by eighths
    of a sample until it is inside. A fit whose own start ends more than LOCAL_GAP nats below
    the best end is flagged ``local_mode``: its medians describe a local mode, not the
    likelihood's maximum.
    """
    from scipy.optimize import minimize

    from cardiotone import _mcmc
    from cardiotone.models import ConstantRates
    from cardiotone.priors import resolve

    names = ConstantRates().param_names
    options = {"maxfev": 300 * len(names), "xatol": 1e-6, "fatol": 1e-3, "adaptive": True}
    out = []
    for label, data in nsr001_parts(args):
        fits = rec[rec["data"] == label]
        for lik in fits["likelihood"]:
            model = ConstantRates(likelihood=lik)
            post = _mcmc.LogPosterior(model, data, resolve(model))
            for start in fits.itertuples():
                x = np.array([getattr(start, f"{p}_median") for p in names])
                for _ in range(16):
                    z = post.priors.to_unconstrained(x)
                    if np.isfinite(post(z[None])[0]):
                        break
                    x[names.index("T_sym")] -= RESOLUTION / 8
                res = minimize(lambda v, f=post: -f(v[None])[0], z, method="Nelder-Mead",
                               options=options)  # fmt: skip
                best = post.priors.from_unconstrained(res.x)[0]
                out.append({
                    "data": label, "likelihood": lik, "start": start.likelihood,
                    "log_post_start": float(post(z[None])[0]), "log_post_max": -float(res.fun),
                    **{f"{p}_max": float(v) for p, v in zip(names, best, strict=True)},
                })  # fmt: skip
    table = pd.DataFrame(out)
    if table.empty:
        return table
    table["gap_to_best"] = (
        table.groupby(["data", "likelihood"])["log_post_max"].transform("max")
        - table["log_post_max"]
    )
    table["local_mode"] = (table["start"] == table["likelihood"]) & (
        table["gap_to_best"] > LOCAL_GAP
    )
    return table


def plot_coverage(table: pd.DataFrame, out: Path) -> None:
    if table.empty:
        return
    fig, axes = figure(size=(7.0, 3.6))
    ax = axes[0, 0]
    params = list(TRUTH)
    x = np.arange(len(params))
    for j, (lik, g) in enumerate(table.groupby("likelihood", sort=False)):
        g = g.set_index("parameter").loc[params]
        ax.errorbar(x + (j - 0.5) * 0.25, g["coverage"], fmt="o", label=lik,
                    yerr=[g["coverage"] - g["ci_lo"], g["ci_hi"] - g["coverage"]])  # fmt: skip
    ax.axhline(0.94, color="k", lw=0.8, ls="--")
    ax.set_xticks(x, params)
    ax.set_ylabel("coverage of the 94% HDI")
    ax.set_ylim(-0.02, 1.02)
    ax.legend()
    ax.set_title("simulated rounded beat times (1/128 s), Clopper-Pearson 95% CIs", fontsize=9)
    save_figure(fig, out, "coverage")


def main(argv=None) -> int:
    def extra(p):
        p.add_argument("--jobs", type=int, default=1, help="worker processes for the replicates")
        p.add_argument(
            "--window-only",
            action="store_true",
            help="nsr001 part: the first 1000 intervals only, not the whole record",
        )
        p.add_argument("--parts", nargs="*", choices=("coverage", "nsr001"),
                       default=["coverage", "nsr001"],
                       help="what to run; the tables are written from the stored fits of "
                            "the others (none: only rewrite the tables)")  # fmt: skip

    args = parse(STEM, __doc__.splitlines()[0], argv, extra)
    code_stamp()  # the code this run is, read before any fit
    n_rep, n = (1, 150) if args.quick else (REPLICATES, N)
    t0 = time.perf_counter()
    if "coverage" in args.parts or args.quick:
        fits = coverage_part(args, n_rep, n)
    elif stored := stored_rows(args.out / "fits.csv", False):
        fits = pd.DataFrame(stored)
    else:  # the coverage part has not run (at this code) yet: only the nsr001 tables
        fits = pd.DataFrame(columns=["replicate", "likelihood", "converged", "wall_s"])
    t_cov = time.perf_counter() - t0
    if args.quick:
        fits.to_csv(args.out / "fits.csv", index=False)
    table = coverage_table(fits)
    settings = describe_fit(args.quick or "cohort")
    study = describe_fit(True) if args.quick else (
        "cardiotone.fit (emcee, " + ", ".join(f"{k}={v}" for k, v in STUDY_FIT.items())
        + "; stops at R-hat < 1.01, bulk ESS > 400, 50 tau)")  # fmt: skip
    write_table(
        table,
        args.out,
        "coverage",
        f"{fits.replicate.nunique()} series of {n} Case I intervals simulated with exact beat "
        f"times at the truth, rounded to {RESOLUTION:g} s; coverage of the 94% HDI per "
        f"likelihood (Clopper-Pearson 95% CI), mean bias of the posterior median, mean HDI "
        f"width; sampler {study}.",
    )
    plot_coverage(table, args.out)
    cols = ["data", "intervals", "likelihood", "min_rr", "T_sym_median", "T_sym_lo", "T_sym_hi",
            "T_sym_above_min_rr", "T_int_median", "T_int_lo", "T_int_hi", "T_vag_median",
            "T_vag_lo", "T_vag_hi", "lam_sym_median", "lam_int_median", "lam_vag_median",
            "converged", "wall_s"]  # fmt: skip
    t1 = time.perf_counter()
    rec_path = args.out / "nsr001_fits.csv"
    if "nsr001" in args.parts or args.quick:
        rec = nsr001_part(args)
    elif stored := stored_rows(rec_path, False):
        rec = pd.DataFrame(stored)
    else:
        rec = pd.DataFrame(columns=cols)
    t_rec = time.perf_counter() - t1
    write_table(
        rec[cols],
        args.out,
        "nsr001",
        f"{RECORD}: posterior medians and 94% HDIs (s) under both likelihoods; "
        "T_sym_above_min_rr = (median T_sym - min RR) / d in samples; sampler " + settings + ".",
    )
    search = search_check(rec, args)
    write_table(
        search,
        args.out,
        "search",
        f"{RECORD}: is each fit at its likelihood's maximum? The log posterior (the sampler's "
        "target, default priors) maximised by Nelder-Mead from each fit's posterior median on "
        "the same data (T_sym moved into the support where needed); gap_to_best = best end - "
        f"this end (nats); local_mode: the fit's own start ends > {LOCAL_GAP:g} nats below "
        "the best.",
    )
    local = search[search["local_mode"]] if not search.empty else search
    cov = {
        f"{r.likelihood}/{r.parameter}": {"coverage": r.coverage, "ci": [r.ci_lo, r.ci_hi]}
        for r in table.itertuples()
    }
    write_json(
        args.out / "summary.json",
        {
            "quick": args.quick,
            "replicates": n_rep,
            "n": n,
            "truth": TRUTH,
            "sampler": study,
            "sampler_nsr001": settings,
            "coverage": cov,
            "fits_converged": int(fits["converged"].sum()),
            "fits": len(fits),
            "fit_wall_s": {lik: float(g["wall_s"].sum()) for lik, g in fits.groupby("likelihood")},
            "coverage_wall_s": t_cov,
            "nsr001_wall_s": t_rec,
            "nsr001": rec[cols].to_dict(orient="records"),
            "nsr001_local_modes": [
                {"data": r.data, "likelihood": r.likelihood, "gap_nats": r.gap_to_best}
                for r in local.itertuples()
            ],
            "failed": [],
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
