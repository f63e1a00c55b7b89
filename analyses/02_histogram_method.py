"""Appendix II's histogram method on every nsr2db and chf2db record, on simulated data with the
paper's own numbers, and against the Bayesian posterior medians.

The method (``cardiotone.analytic.histogram_estimate``): read T_1 < T_2 < T_3 off the maxima of
the RR histogram, then solve lambda_1 = h(T_1), lambda_1 e^{-Lam (T_2 - T_1)} + lambda_2 =
h(T_2), (f_1 + f_2) e^{-Lam T_3} + lambda_3 = h(T_3) with h the RR density. It is applied to
each record's whole (24 h) NN-interval series and to the daytime window (1000 NN intervals from
2 h after the start); "positive solution" means the three equations have a solution with every
lambda > 0 (with three histogram maxima found). Bayesian comparison: posterior medians of the
constant-rate model (censored likelihood, free T) fitted to the same window.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, is_dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    OUTPUT,
    WINDOW,
    code_stamp,
    daytime_window,
    describe_fit,
    figure,
    fit_settings,
    parse,
    posterior_medians,
    read_json,
    reusable,
    run_fit,
    save_figure,
    write_json,
    write_table,
)

STEM = "02_histogram_method"
#: run_all.py runs this script after 05_cohort, whose window fits it reuses.
RUN_AFTER = "05_cohort"
SEED = 20261214
PAPER_LAM = (5.0, 5.481, 2.159)
PAPER_T = (0.55, 0.63, 0.72)
PAPER_N = 24400
QUICK_RECORDS = ("nsr001", "chf201")
#: With --quick the window is the daytime window's first QUICK_WINDOW intervals (as in
#: 05_cohort's quick run, whose window fits this script reuses).
QUICK_WINDOW = 300
CHANNELS = ("sym", "int", "vag")
RES = 1 / 128  # s, the sampling step of nsr2db/chf2db annotations


def window_of(rec, quick: bool):
    """The record's daytime window (with ``quick``, only its first QUICK_WINDOW intervals)."""
    win, _ = daytime_window(rec)
    return win.window(0, beats=QUICK_WINDOW) if quick else win


def estimate(rr, **kw) -> dict:
    """histogram_estimate (of an RRSeries, or an array with ``resolution=``) as a flat dict:
    T_*, lam_*, positive, note."""
    from cardiotone.analytic import histogram_estimate

    try:
        est = histogram_estimate(rr, **kw)
    except Exception as exc:  # no three maxima, no solution: recorded, not fatal
        return {"positive": False, "note": f"{type(exc).__name__}: {exc}"}
    d = asdict(est) if is_dataclass(est) else dict(est)
    out = {"positive": bool(d.get("positive", np.all(np.asarray(d["lam"]) > 0)))}
    for i, c in enumerate(CHANNELS):
        out[f"T_{c}"] = float(np.asarray(d["T"])[i])
        out[f"lam_{c}"] = float(np.asarray(d["lam"])[i])
    out["note"] = str(d.get("note", d.get("message", "")))
    return out


def recovery(n: int, reps: int) -> tuple[pd.DataFrame, dict]:
    """The method on data simulated from the paper's own example (quantised at 1/128 s)."""
    from cardiotone.simulate import simulate_constant

    rr = simulate_constant(
        np.broadcast_to(PAPER_LAM, (reps, 3)),
        PAPER_T,
        n,
        resolution=RES,
        rng=np.random.default_rng([SEED, n]),
    )
    rows = []
    for k in range(reps):
        x = rr[k]
        rows.append({"replicate": k, "T_from": "histogram peaks", **estimate(x, resolution=RES)})
        rows.append({"replicate": k, "T_from": "true T", **estimate(x, T=PAPER_T, resolution=RES)})
    df = pd.DataFrame(rows)

    def med(sub, key):
        cols = [sub.get(f"{key}_{c}") for c in CHANNELS]
        return [float(np.nanmedian(v)) if v is not None and v.notna().any() else None for v in cols]

    peaks = df[df.T_from == "histogram peaks"]
    true = df[df.T_from == "true T"]
    return df, {
        "n": n,
        "replicates": reps,
        "median_lam": med(peaks, "lam"),
        "median_T": med(peaks, "T"),
        "median_lam_trueT": med(true, "lam"),
        "positive_peaks": float(peaks.positive.mean()),
        "positive_trueT": float(true.positive.mean()),
    }


def bayes_window(name: str, folder: Path, quick: bool, cohort: Path, *, fit: bool) -> dict | None:
    """Posterior medians of the constant model on the record's window: taken from 05_cohort's
    per-record result when it has the same window and sampler settings, else fitted here
    (cached per record in ``folder``). Either is used only when made by code whose src/ files
    its script uses have not changed since (``_common.reusable``)."""
    import cardiotone
    from cardiotone.models.constant import ConstantRates

    key = {"quick": quick, "fit": fit_settings(quick), "seed": SEED}
    if quick:
        key["window"] = QUICK_WINDOW
    shared = cohort / f"{name}.json"
    if shared.is_file():
        res = read_json(shared)
        window = res.get("window", {})
        if res.get("settings", {}).get("fit") == key["fit"] and reusable(
            window.get("code"), Path(__file__).with_name("05_cohort.py")
        ):
            return {**{k: v for k, v in window.items() if k != "code"}, "source": "05_cohort"}
    path = folder / f"{name}.json"
    if path.is_file():
        cached = read_json(path)
        if cached.get("settings") == key and reusable(cached.get("code"), __file__):
            return cached["medians"]
    if not fit:
        return None
    win = window_of(cardiotone.load_record(name, download=False), quick)
    fit = run_fit(ConstantRates(), win, seed=SEED, quick=quick)
    med = {**posterior_medians(fit), "source": STEM}
    write_json(path, {"settings": key, "medians": med, "code": code_stamp()})
    return med


def main(argv=None):
    def extra(p):
        p.add_argument(
            "--bayes",
            choices=("fit", "cached", "none"),
            default="fit",
            help="posterior comparison: reuse 05_cohort's window fits and fit the rest, only "
            "reuse, or skip",
        )
        p.add_argument(
            "--cohort",
            type=Path,
            default=OUTPUT / "05_cohort" / "records",
            help="05_cohort's per-record results to reuse",
        )

    args = parse(STEM, __doc__.splitlines()[0], argv, extra)
    code_stamp()  # the code this run is, read before any fit
    import cardiotone

    names = (
        list(QUICK_RECORDS)
        if args.quick
        else [*cardiotone.list_records("nsr2db"), *cardiotone.list_records("chf2db")]
    )
    n_window = QUICK_WINDOW if args.quick else WINDOW
    cache = args.out / "bayes"
    cache.mkdir(exist_ok=True)
    rows = []
    for name in names:
        rec = cardiotone.load_record(name, download=False)
        win = window_of(rec, args.quick)
        for part, data in (("24h", rec), ("window", win)):
            rows.append(
                {"record": name, "db": rec.db, "data": part, "n": len(data), **estimate(data)}
            )
        med = None
        if args.bayes != "none":
            med = bayes_window(name, cache, args.quick, args.cohort, fit=args.bayes == "fit")
        if med is not None:
            rows.append(
                {
                    "record": name,
                    "db": rec.db,
                    "data": "window, posterior median",
                    "n": len(win),
                    "positive": True,
                    "note": "",
                    **{k: med[k] for c in CHANNELS for k in (f"T_{c}", f"lam_{c}")},
                }
            )
    df = pd.DataFrame(rows)
    write_table(
        df,
        args.out,
        "records",
        "Histogram-method estimates (T in s read off the histogram maxima, lambda in 1/s from "
        "Appendix II's three equations) per record on the whole NN series (24h) and the daytime "
        f"window ({n_window} NN intervals from 2 h after start), with the constant model's "
        f"posterior medians on that window ({_bayes_label(args.quick)}).",
    )

    pos = (
        df[df.data != "window, posterior median"]
        .groupby(["db", "data"])["positive"]
        .agg(["sum", "count"])
        .reset_index()
    )
    pos["fraction"] = pos["sum"] / pos["count"]
    write_table(
        pos,
        args.out,
        "positive_solutions",
        "How often the three equations have a solution with all lambda > 0 (three "
        "histogram maxima found and the solution positive).",
    )

    comp = compare(df)
    if len(comp):
        write_table(
            comp,
            args.out,
            "vs_bayes",
            "Histogram method (window) against the posterior median on the same window: "
            "median over records of the ratio histogram/posterior and Spearman rank "
            "correlation across records, per parameter (T: records with three histogram "
            "maxima; lambda: records with a positive solution).",
        )

    rec_df, rec_sum = recovery(2000 if args.quick else PAPER_N, 3 if args.quick else 50)
    write_table(
        rec_df,
        args.out,
        "recovery_simulated",
        f"The method on data simulated with the paper's example lambda = {PAPER_LAM} /s, "
        f"T = {PAPER_T} s ({rec_sum['n']} beats, quantised to 1/128 s, "
        f"{rec_sum['replicates']} replicates), with T read off the histogram or given.",
    )
    plot(df, args.out)
    pos_text = "; ".join(
        f"{r.db} {r.data}: {int(r['sum'])}/{int(r['count'])}" for _, r in pos.iterrows()
    )
    summary = {
        "n_records": len(names),
        "data": f"24h = whole NN series; window = {n_window} NN intervals from 2 h after start",
        "positive_text": pos_text,
        "positive": pos.to_dict(orient="records"),
        "recovery": rec_sum,
    }
    if len(comp):
        summary["vs_bayes"] = (
            "Against the constant model's posterior medians on the window: "
            + (
                "; ".join(
                    f"{r.parameter} ratio {r.median_ratio:.2f}, rank correlation {r.spearman:.2f} "
                    f"({r.records} records)"
                    for r in comp.itertuples()
                )
            )
            + "."
        )
        summary["vs_bayes_table"] = comp.to_dict(orient="records")
    write_json(args.out / "summary.json", summary)
    return df


def _bayes_label(quick: bool) -> str:
    return "ConstantRates(censored), " + describe_fit(quick)


def compare(df: pd.DataFrame) -> pd.DataFrame:
    """Histogram method (window) against the posterior median on the same window, per
    parameter, over the records where the method gave that parameter (T: three maxima found;
    lambda: a positive solution)."""
    from scipy.stats import spearmanr

    h = df[df.data == "window"].set_index("record")
    b = df[df.data == "window, posterior median"].set_index("record")
    rows = []
    for c in CHANNELS:
        for key in (f"T_{c}", f"lam_{c}"):
            if key not in h or key not in b:
                continue
            x = h[key].astype(float).dropna()
            common = x.index.intersection(b.index)
            if len(common) == 0:
                continue
            x = x.loc[common]
            y = b.loc[common, key].astype(float)
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = float(np.nanmedian(x / y))
            rho = float(spearmanr(x, y).statistic) if len(common) > 2 else np.nan
            rows.append(
                {"parameter": key, "records": len(common), "median_ratio": ratio, "spearman": rho}
            )
    return pd.DataFrame(rows)


def plot(df, out):
    fig, axes = figure(1, 3, size=(10, 3.2))
    h = df[df.data == "window"].set_index("record")
    b = df[df.data == "window, posterior median"].set_index("record")
    common = h.index.intersection(b.index)
    for i, c in enumerate(CHANNELS):
        ax = axes[0][i]
        key = f"lam_{c}"
        if key in h and len(common):
            ok = h.loc[common, "positive"].astype(bool)
            ax.scatter(b.loc[common, key][ok], h.loc[common, key][ok], s=8, label="positive")
            lim = [0, max(1.0, float(np.nanmax(b.loc[common, key])) * 1.1)]
            ax.plot(lim, lim, "k:", lw=1)
        ax.set_xlabel(f"posterior median {key} (1/s)")
        ax.set_ylabel(f"histogram method {key} (1/s)")
    save_figure(fig, out, "histogram_vs_bayes")


if __name__ == "__main__":
    main()
