"""Healthy (nsr2db, 54 records) against heart failure (chf2db, 29 records): posterior tones of
the constant and feedback models, fractal exponents, effect sizes, LOO model choice and AUCs.

Per record (NN-cleaned, 1/128 s resolution), in five separately cached parts:

- ``fractal``: DFA alpha_1 (order 1, boxes 4-16 beats), alpha_2 (16-64 beats), R/S Hurst (plain
  and Anis-Lloyd-Peters corrected, nolds-compatible default windows), mean RR and SDNN, on the
  daytime window and on the whole record. Daytime window: 1000 NN intervals from the first
  interval starting >= 2 h after the recording start (the headers hold no clock time, so the
  window is placed by elapsed time, past the first hours after the recorder is fitted);
- ``window``: constant-rate fit of the window (censored likelihood, free T, default priors);
- ``feedback``: feedback fit of the window (delays in beats, (tau_sym, tau_vag) = (8, 2),
  sigmoids fixed at the paper's values) and its PSIS-LOO comparison with the constant fit;
- ``24h``: constant-rate fit of the whole record;
- ``24h_feedback``: feedback fit of the whole record (as for the window; no LOO: the pointwise
  log likelihood of ~100 000 intervals is kept for only a few draws, see
  ``09_feedback_nsr001`` for nsr001's 24 h LOO).

Sampler budget: ``_common.FIT_SETTINGS["cohort"]`` (fixed, smaller than the package default;
each record's R-hat and convergence flag are reported). Per-record results are cached as
``records/<record>.json`` in the output folder (written as each part completes), so an
interrupted run resumes where it stopped; ``--jobs`` worker processes share the records,
alternating healthy and CHF records so that a partial run covers both groups.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    DAYTIME_OFFSET_S,
    WINDOW,
    bootstrap_ci,
    code_stamp,
    daytime_window,
    describe_fit,
    figure,
    fit_settings,
    interleave,
    modelled_intervals,
    parse,
    posterior_medians,
    read_json,
    reusable,
    run_fit,
    save_figure,
    write_json,
    write_table,
)

STEM = "05_cohort"
SEED = 20261214
QUICK_RECORDS = ("nsr001", "nsr002", "chf201", "chf202")
#: With --quick only these get the feedback and 24 h fits (the smoke run must stay short).
#: nsr001's quick window has cleaning gaps, so the smoke run covers the feedback LOO over the
#: intervals a gap leaves unmodelled.
QUICK_ALL_PARTS = ("nsr001",)
#: With --quick the window is the daytime window's first QUICK_WINDOW intervals and the "24 h"
#: data the record's first QUICK_DAY intervals (fit and PSIS-LOO times grow with the length).
QUICK_WINDOW = 300
QUICK_DAY = 1000
GROUP = {"nsr2db": "healthy", "chf2db": "CHF"}
#: Quantities compared between groups: (column, label, direction expected by the paper's
#: premise: +1 higher in health, -1 higher in heart failure, 0 no stated direction).
QUANTITIES = (
    ("lam_sym", "lambda_sym (1/s), constant model", -1),
    ("lam_int", "lambda_int (1/s), constant model", 0),
    ("lam_vag", "lambda_vag (1/s), constant model", +1),
    ("P_vag", "P_vag = lambda_vag/Lam [21], constant model", +1),
    ("sym_vag_ratio", "lambda_sym/lambda_vag, constant model", -1),
    ("fb_sym", "SYM (1/s), feedback model", -1),
    ("fb_parasym", "PARASYM (1/s), feedback model", +1),
    ("dfa_alpha1", "DFA alpha_1 (order 1, boxes 4-16)", +1),
    ("dfa_alpha2", "DFA alpha_2 (order 1, boxes 16-64)", +1),
    ("hurst_rs", "R/S Hurst, plain (default windows)", +1),
    ("hurst_rs_corrected", "R/S Hurst, Anis-Lloyd-Peters corrected", +1),
    ("mean_rr", "mean RR (s)", 0),
)


def settings_key(quick: bool) -> dict:
    return {
        "quick": quick,
        "window": QUICK_WINDOW if quick else WINDOW,
        "daytime_offset_s": DAYTIME_OFFSET_S,
        "fit": fit_settings(quick),
        "seed": SEED,
    }


# ------------------------------------------------------------------------------ one record
def window_of(rec, quick: bool):
    """The daytime window and the index of its first interval (with ``quick``, only the
    window's first QUICK_WINDOW intervals)."""
    win, k = daytime_window(rec)
    return (win.window(0, beats=QUICK_WINDOW) if quick else win), k


def day_of(rec, quick: bool):
    """The whole record (with ``quick``, its first QUICK_DAY intervals)."""
    return rec.window(0, beats=QUICK_DAY) if quick else rec


def fractal(rr: np.ndarray) -> dict:
    from cardiotone.checks.fractal import dfa_alpha1, dfa_alpha2, hurst_rs

    return {
        "dfa_alpha1": float(dfa_alpha1(rr)),
        "dfa_alpha2": float(dfa_alpha2(rr)),
        "hurst_rs": float(hurst_rs(rr)),
        "hurst_rs_corrected": float(hurst_rs(rr, corrected=True)),
        "mean_rr": float(np.mean(rr)),
        "sdnn": float(np.std(rr, ddof=1)),
    }


def fractal_part(rec, seed: int, quick: bool, cache: Path) -> dict:
    """Fractal exponents (and mean RR, SDNN) of the daytime window and of the whole record."""
    win, k = window_of(rec, quick)
    day = day_of(rec, quick)
    return {
        "start_index": k,
        "start_s": float(win.times[0] - win.rr[0]),
        "n": len(win),
        "gaps": int(np.sum(~np.asarray(win.contiguous)[1:])),
        "window": fractal(win.rr),
        "24h": {"n": len(day), **fractal(day.rr)},
    }


def window_part(rec, seed: int, quick: bool, cache: Path) -> dict:
    """The constant-rate fit of the daytime window; the fit's pointwise PSIS-LOO terms go to
    ``cache`` for the later comparison with the feedback fit."""
    from cardiotone.models.constant import ConstantRates

    win, _ = window_of(rec, quick)
    t0 = time.perf_counter()
    fc = run_fit(ConstantRates(), win, seed=seed, quick=quick)
    out = {"constant_fit_s": time.perf_counter() - t0}
    out.update(posterior_medians(fc))
    iv, elpd = pointwise_loo(fc)
    np.savez(cache / f"{rec.record}_constant_loo.npz", interval=iv, elpd=elpd)
    return out


def pointwise_loo(fit) -> tuple[np.ndarray, np.ndarray]:
    """(interval indices, PSIS-LOO elpd_i) over the intervals the fit's model models."""
    iv = modelled_intervals(fit)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return iv, np.asarray(fit.loo(intervals=iv).elpd_i).ravel()


def feedback_part(rec, seed: int, quick: bool, cache: Path) -> dict:
    """The feedback fit of the daytime window and its PSIS-LOO comparison with the constant
    fit on the intervals both model: the winner, the elpd difference (loser - winner) and
    its SE, sqrt(n) x SD of the pointwise differences."""
    from cardiotone.models.feedback import FeedbackRates

    win, _ = window_of(rec, quick)
    t0 = time.perf_counter()
    ff = run_fit(FeedbackRates(), win, seed=seed + 1, quick=quick)
    out = {"fb_fit_s": time.perf_counter() - t0}
    out.update(posterior_medians(ff, prefix="fb_"))
    iv_f, e_f = pointwise_loo(ff)
    stored = np.load(cache / f"{rec.record}_constant_loo.npz")
    common, i_c, i_f = np.intersect1d(stored["interval"], iv_f, return_indices=True)
    pw = {"constant": stored["elpd"][i_c], "feedback": e_f[i_f]}
    (a, pa), (_, pb) = sorted(pw.items(), key=lambda kv: -kv[1].sum())
    d = pb - pa
    out.update(
        loo_winner=a,
        loo_elpd_diff=float(d.sum()),
        loo_dse=float(np.sqrt(d.size) * d.std(ddof=1)),
        loo_intervals=int(common.size),
    )
    return out


def day_part(rec, seed: int, quick: bool, cache: Path) -> dict:
    """The constant-rate fit of the whole record (its first QUICK_DAY intervals with --quick)."""
    from cardiotone.models.constant import ConstantRates

    data = day_of(rec, quick)
    t0 = time.perf_counter()
    fc = run_fit(ConstantRates(), data, seed=seed + 2, quick=quick, max_loglik_bytes=2**24)
    out = {"n": len(data), "constant_fit_s": time.perf_counter() - t0}
    out.update(posterior_medians(fc, loo=False))
    return out


def day_feedback_part(rec, seed: int, quick: bool, cache: Path) -> dict:
    """The feedback fit of the whole record (its first QUICK_DAY intervals with --quick)."""
    from cardiotone.models.feedback import FeedbackRates

    data = day_of(rec, quick)
    t0 = time.perf_counter()
    ff = run_fit(FeedbackRates(), data, seed=seed + 3, quick=quick, max_loglik_bytes=2**24)
    out = {"fb_fit_s": time.perf_counter() - t0}
    out.update(posterior_medians(ff, prefix="fb_", loo=False))
    return out


#: The parts of a record's result, in the order they are computed (each cached on its own).
PARTS = {
    "fractal": fractal_part,
    "window": window_part,
    "feedback": feedback_part,
    "24h": day_part,
    "24h_feedback": day_feedback_part,
}


def claim(lock: Path) -> bool:
    """Take ``lock`` (a file holding the owner's pid) unless a live process holds it, so that
    concurrent runs of this script never compute the same part of a record twice."""
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        try:
            os.kill(int(lock.read_text() or 0), 0)
            return False  # the owner is alive
        except (ProcessLookupError, ValueError):
            lock.unlink(missing_ok=True)  # stale: its owner died
            return claim(lock)
        except PermissionError:
            return False
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    return True


def without_stale(res: dict) -> dict:
    """A record's results without the parts made by code that has changed since (their src/
    files, :func:`_common.reusable`), and without the feedback part where the window fit it
    is compared with (by its pointwise LOO terms) is stale: a resumed run recomputes them,
    and the summary leaves them out, so every figure it gives is this code's."""
    stale = {p for p in PARTS if p in res and not reusable(res[p].get("code"), __file__)}
    if "window" in stale:
        stale.add("feedback")
    return {k: v for k, v in res.items() if k not in stale}


def record_job(job) -> dict:
    """Compute (or resume) one record's results; never raises."""
    name, folder, key, parts, cache = job
    cache = Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    import cardiotone

    path = Path(folder) / f"{name}.json"
    res = read_json(path) if path.is_file() else {}
    if res.get("settings") != key:
        res = {"settings": key}
    res = without_stale(res)  # parts made by code whose change could alter them: recomputed
    loo = cache / f"{name}_constant_loo.npz"
    if "window" in res and "feedback" not in res and "feedback" in parts and not loo.is_file():
        del res["window"]  # its pointwise LOO terms (a cache, not committed) are gone: redone
    failed_before = res.pop("error", None) is not None  # an earlier run's failure: retried
    try:
        rec = cardiotone.load_record(name, download=False)
        res.update(record=name, db=rec.db, group=GROUP.get(rec.db, rec.db))
        res.update(age=rec.meta.get("age"), sex=rec.meta.get("sex"), n_total=len(rec))
        seed = SEED + sum(map(ord, name)) * 7
        for part in parts:
            if part in res or (part == "feedback" and "window" not in res):
                continue
            lock = cache / f"{name}.{part}.lock"  # beside the cache, not the committed output
            if not claim(lock):
                continue  # another runner is computing this part
            try:
                t0 = time.perf_counter()
                value = PARTS[part](rec, seed, key["quick"], cache)
                value["wall_s"] = time.perf_counter() - t0
                value["code"] = code_stamp()
                # merge into the file as it is now: other runners may have added parts
                now = read_json(path) if path.is_file() else {}
                now = without_stale(now) if now.get("settings") == key else {}
                now.pop("error", None)
                res = {**res, **now, part: value}
                write_json(path, res)
            finally:
                lock.unlink(missing_ok=True)
        if failed_before:
            write_json(path, res)
    except Exception as exc:  # one record's failure is recorded, the cohort continues
        res["error"] = f"{type(exc).__name__}: {exc}"
        write_json(path, res)
    return res


# ------------------------------------------------------------------------------ statistics
def cliffs_delta(x, y) -> float:
    """P(X > Y) - P(X < Y) for independent draws from samples x and y."""
    x = np.asarray(x)[:, None]
    y = np.asarray(y)[None, :]
    return float(np.mean(np.sign(x - y)))


def hedges_g(x, y) -> float:
    nx, ny = len(x), len(y)
    sp = np.sqrt(((nx - 1) * np.var(x, ddof=1) + (ny - 1) * np.var(y, ddof=1)) / (nx + ny - 2))
    j = 1 - 3 / (4 * (nx + ny) - 9)
    return float(j * (np.mean(x) - np.mean(y)) / sp)


def group_effects(df: pd.DataFrame, window: str, n_boot: int) -> list[dict]:
    from scipy.stats import mannwhitneyu

    rows = []
    for col, label, expected in QUANTITIES:
        if col not in df:
            continue
        sub = df[["group", col]].replace([np.inf, -np.inf], np.nan).dropna()
        h = sub.loc[sub.group == "healthy", col].to_numpy(float)
        c = sub.loc[sub.group == "CHF", col].to_numpy(float)
        if len(h) < 2 or len(c) < 2:
            continue
        d, dlo, dhi = bootstrap_ci(cliffs_delta, h, c, n_boot=n_boot, rng=SEED)
        g, glo, ghi = bootstrap_ci(hedges_g, h, c, n_boot=n_boot, rng=SEED)
        p = float(mannwhitneyu(h, c).pvalue)
        sep = "higher in healthy" if dlo > 0 else "higher in CHF" if dhi < 0 else "no separation"
        rows.append(
            {
                "window": window,
                "quantity": col,
                "label": label,
                "n_healthy": len(h),
                "n_chf": len(c),
                "median_healthy": float(np.median(h)),
                "median_chf": float(np.median(c)),
                "cliff": d,
                "cliff_lo": dlo,
                "cliff_hi": dhi,
                "hedges_g": g,
                "g_lo": glo,
                "g_hi": ghi,
                "auc": (1 + d) / 2,
                "auc_lo": (1 + dlo) / 2,
                "auc_hi": (1 + dhi) / 2,
                "mannwhitney_p": p,
                "separation": sep,
                "paper_direction": {1: "higher in healthy", -1: "higher in CHF", 0: "-"}[expected],
            }
        )
    return rows


def verdict(effects: list[dict]) -> tuple[str, str]:
    """Combine the window results for the paper's premises into one verdict and sentence."""
    by = {(r["window"], r["quantity"]): r for r in effects}
    checks = []
    for q in ("P_vag", "lam_vag", "sym_vag_ratio", "dfa_alpha1", "hurst_rs"):
        r = by.get(("window", q))
        if r is None:
            continue
        agree = r["separation"] == r["paper_direction"]
        opposite = r["separation"] not in ("no separation", r["paper_direction"])
        checks.append((q, agree, opposite, r["separation"]))
    if not checks:
        return "cannot be decided", "no window results"
    text = "; ".join(f"{q}: {s}" for q, _, _, s in checks)
    if all(a for _, a, _, _ in checks):
        v = "holds"
    elif any(o for _, _, o, _ in checks):
        v = "does not hold"
    else:
        v = "cannot be decided"
    return v, (
        "Expected by the paper's premise: more vagal tone, less sympathovagal ratio and higher "
        f"exponents in health. Found (window, bootstrap 95% CI of Cliff's delta): {text}."
    )


def plot(df_by_window: dict[str, pd.DataFrame], out: Path):
    """One panel per quantity: healthy and CHF records (dots, median bar) for each window."""
    cols = [q for q, _, _ in QUANTITIES if any(q in d for d in df_by_window.values())]
    ncol = 4
    nrow = -(-len(cols) // ncol)
    fig, axes = figure(nrow, ncol, size=(10, 2.6 * nrow))
    rng = np.random.default_rng(SEED)
    for j, col in enumerate(cols):
        ax = axes[j // ncol][j % ncol]
        ticks, names = [], []
        for i, (wname, df) in enumerate(df_by_window.items()):
            for k, grp in enumerate(("healthy", "CHF")):
                x = 2 * i + k
                ticks.append(x)
                names.append(f"{'NSR' if k == 0 else 'CHF'}\n{wname}")
                if col not in df:
                    continue
                v = df.loc[df.group == grp, col].replace([np.inf, -np.inf], np.nan).dropna()
                ax.scatter(x + rng.uniform(-0.15, 0.15, len(v)), v, s=5, color=f"C{k}")
                if len(v):
                    ax.hlines(np.median(v), x - 0.3, x + 0.3, color="k")
        ax.set_xticks(ticks, names, fontsize=6)
        ax.set_title(col, fontsize=8)
        if col == "sym_vag_ratio":
            ax.set_yscale("log")
    for j in range(len(cols), nrow * ncol):
        axes[j // ncol][j % ncol].set_axis_off()
    save_figure(fig, out, "groups")


#: Rate medians above this fraction of the default prior's upper bound are counted as at it.
NEAR_BOUND = 0.9


def prior_bound_counts(df_by_window: dict[str, pd.DataFrame]) -> dict:
    """Per window and rate column, the records (per group) whose posterior median lies above
    NEAR_BOUND x the upper bound of the rate's default prior: there the prior, not the data,
    sets the median (cf. ``Fit.prior_edges``)."""
    from cardiotone.priors import default_prior

    out = {}
    for wname, df in df_by_window.items():
        for col in ("lam_sym", "lam_int", "lam_vag", "fb_sym", "fb_lam_int", "fb_parasym"):
            if col not in df:
                continue
            hi = float(default_prior(col.removeprefix("fb_")).support()[1])
            near = df[df[col] > NEAR_BOUND * hi]
            out[f"{wname}/{col}"] = {
                "bound": hi,
                "records": int(df[col].notna().sum()),
                **{g: int((near.group == g).sum()) for g in ("healthy", "CHF")},
            }
    return out


def main(argv=None):
    def extra(p):
        p.add_argument("--jobs", type=int, default=2, help="worker processes")
        p.add_argument("--records", nargs="*", help="only these records")
        p.add_argument(
            "--parts",
            nargs="*",
            default=list(PARTS),
            choices=list(PARTS),
            help="fractal (window and 24 h), window (constant fit), feedback (fit + LOO), "
            "24h (constant fit), 24h_feedback (feedback fit)",
        )
        p.add_argument("--no-summary", action="store_true", help="only compute the records")
        p.add_argument(
            "--summary-only", action="store_true", help="only summarise the cached records"
        )
        p.add_argument(
            "--cache",
            type=Path,
            default=None,
            help="folder of pointwise LOO terms (default ~/.cache/cardiotone/analyses/05_cohort,"
            " or <out>/_cache with --quick)",
        )

    args = parse(STEM, __doc__.splitlines()[0], argv, extra)
    import cardiotone

    if args.records:
        names = list(args.records)
    elif args.quick:
        names = list(QUICK_RECORDS)
    else:
        names = interleave(cardiotone.list_records("nsr2db"), cardiotone.list_records("chf2db"))
    key = settings_key(args.quick)
    cache = args.cache or (
        args.out / "_cache"
        if args.quick
        else Path.home() / ".cache" / "cardiotone" / "analyses" / STEM
    )
    folder = args.out / "records"
    folder.mkdir(exist_ok=True)

    def parts_of(name):
        if args.quick and name not in QUICK_ALL_PARTS:
            return tuple(p for p in args.parts if p in ("fractal", "window"))
        return tuple(args.parts)

    code_stamp()  # the code this run is, read before any fit (the workers fork with it)
    jobs = [(n, str(folder), key, parts_of(n), str(cache)) for n in names]
    t0 = time.perf_counter()
    if args.summary_only:
        pass
    elif args.jobs > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(args.jobs) as pool:
            for _ in pool.imap_unordered(record_job, jobs):
                pass
    else:
        for j in jobs:
            record_job(j)
    wall = time.perf_counter() - t0
    # re-read: concurrent runs of this script may have added parts to the same records
    results = [read_json(folder / f"{n}.json") for n in names if (folder / f"{n}.json").is_file()]
    results = [without_stale(r) for r in results if r.get("settings") == key]  # not leftovers
    if not args.no_summary:
        summarise(results, args, wall)


def summarise(results, args, wall):
    n_boot = 200 if args.quick else 2000
    n_window = QUICK_WINDOW if args.quick else WINDOW
    rows_by_window, effects = {}, []
    for part in ("window", "24h"):
        rows = []
        for r in results:
            if "fractal" not in r:
                continue
            row = {"record": r["record"], "group": r["group"], **r["fractal"][part]}
            row.update({k: v for k, v in r.get(part, {}).items() if k != "code"})
            fb = r.get("feedback" if part == "window" else "24h_feedback", {})
            # wall_s: the constant fit's
            row.update({k: v for k, v in fb.items() if k not in ("wall_s", "code")})
            rows.append(row)
        if not rows:  # no table from an earlier run's (other code's) results is left behind
            for ext in (".csv", ".md"):
                (args.out / f"records_{part}{ext}").unlink(missing_ok=True)
            continue
        df = pd.DataFrame(rows).sort_values("record")
        rows_by_window[part] = df
        keep = ["record", "group"] + [q for q, _, _ in QUANTITIES if q in df]
        keep += [c for c in ("loo_winner", "loo_elpd_diff", "loo_dse", "wall_s") if c in df]
        if part == "window":
            what = f"{n_window} NN intervals from 2 h after start"
        else:
            what = f"first {QUICK_DAY} intervals" if args.quick else "whole record"
        write_table(
            df[keep],
            args.out,
            f"records_{part}",
            f"Per-record posterior medians and fractal exponents ({part}: {what}).",
        )
        effects += group_effects(df, part, n_boot)
    etab = pd.DataFrame(effects)
    for stale in ("group_effects.csv", "group_effects.md", "groups.png"):
        (args.out / stale).unlink(missing_ok=True)  # rewritten below where there are effects
    if len(etab):
        write_table(
            etab.drop(columns=["label"]),
            args.out,
            "group_effects",
            "Healthy (nsr2db) vs CHF (chf2db): group medians, Cliff's delta (P(healthy > CHF) - "
            f"P(healthy < CHF)) and Hedges g with percentile-bootstrap 95% intervals ({n_boot} "
            "resamples), AUC = (1 + delta)/2 (probability a healthy record exceeds a CHF one) and "
            "the Mann-Whitney p-value. Quantities: "
            + "; ".join(f"{q} = {lab}" for q, lab, _ in QUANTITIES),
        )
        plot(rows_by_window, args.out)
    loo = {}
    w = rows_by_window.get("window")
    if w is not None and "loo_winner" in w:
        vc = w["loo_winner"].value_counts().to_dict()
        clear = w[np.abs(w["loo_elpd_diff"]) > 2 * w["loo_dse"]]
        loo = {
            "winner_counts": vc,
            "clear_winner_counts": clear["loo_winner"].value_counts().to_dict(),
            "by_group": w.groupby("group")["loo_winner"]
            .value_counts()
            .unstack()
            .fillna(0)
            .to_dict(),
        }
        lt = w.groupby("group")["loo_winner"].value_counts().rename("records").reset_index()
        write_table(
            lt,
            args.out,
            "loo_winners",
            "Which model wins by PSIS-LOO on the window, per group (constant vs feedback, "
            "beats delays (8, 2)); a clear win means |elpd difference| > 2 SE: "
            + str(loo["clear_winner_counts"]),
        )
    failed = [r["record"] + ": " + r["error"] for r in results if r.get("error")]
    convergence = {}
    for part, prefix in (("window", ""), ("feedback", "fb_"), ("24h", ""), ("24h_feedback", "fb_")):
        fits = [r[part] for r in results if part in r and f"{prefix}rhat_max" in r[part]]
        if fits:
            rh = np.array([f[f"{prefix}rhat_max"] for f in fits])
            convergence[part] = {
                "fits": len(fits),
                "converged": int(sum(bool(f[f"{prefix}converged"]) for f in fits)),
                "rhat_max_median": float(np.median(rh)),
                "rhat_over_1.1": int(np.sum(rh > 1.1)),
            }
    near_bound = prior_bound_counts(rows_by_window)
    v, vtext = verdict(effects)
    times = {
        part: float(sum(r[part].get("wall_s", 0) for r in results if part in r)) for part in PARTS
    }
    done = {part: sum(part in r for r in results) for part in PARTS}
    write_json(
        args.out / "summary.json",
        {
            "n_nsr": sum(r.get("group") == "healthy" for r in results),
            "n_chf": sum(r.get("group") == "CHF" for r in results),
            "settings": (
                f"window = {n_window} NN intervals from 2 h after start; constant fits censored, "
                "free T; feedback fits beats delays (8, 2); sampler "
                + describe_fit(args.quick or "cohort")
                + (
                    f" [QUICK: tiny fits, 4 records, 24 h = first {QUICK_DAY}]"
                    if args.quick
                    else ""
                )
            ),
            "effects": [r for r in effects if r["window"] == "window"] or effects,
            "all_effects": effects,
            "loo": loo,
            "failed": failed,
            "convergence": convergence,
            "near_prior_bound": near_bound,
            "verdict": v,
            "verdict_text": vtext,
            "wall_s_this_run": wall,
            "records_done": done,
            "cpu_s_per_part_total": times,
        },
    )


if __name__ == "__main__":
    main()
