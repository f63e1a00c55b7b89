"""Baroreflex feedback (Case III) against constant rates (Case I) on nsr001: the delay grid on
the first 1000 intervals, and the whole 24 h record.

- ``grid``: FeedbackRates (delays in beats, censored likelihood, sigmoids at the paper's
  beta = 7 and RRref = 0.58125 s, free SYM, lam_int, PARASYM and T) for every (tau_sym,
  tau_vag) in TAU_SYM x TAU_VAG, and ConstantRates, each fitted with the analyses' cohort
  sampler settings; all are compared by PSIS-LOO (``cardiotone.compare``) on the intervals
  every model models (from the largest delay on, none cut by a cleaning gap): elpd, difference
  to the best with its SE, and ArviZ's stacking weights. The delays are integers, so the
  posterior over them is discrete and the likelihood is not differentiable in them; fitting each
  delay pair separately and weighting the fits by LOO stacking is exact for every pair on the
  grid, costs one fit per pair and never needs a discrete move that emcee's stretch move cannot
  make.
- ``24h``: FeedbackRates with (tau_sym, tau_vag) = (8, 2) and ConstantRates on the whole
  cleaned record: posterior summaries, the distribution over 100 posterior draws of the
  time-rescaling KS distance (against the 95% band 1.36/sqrt(N)) and of the lag-1
  autocorrelation of Phi^-1(u) (``cardiotone.checks.goodness``), and the LOO comparison.

Fits are cached as NetCDF (``Fit.save``) in ``~/.cache/cardiotone/analyses/09_feedback_nsr001``
so an interrupted run resumes (not with --quick), each beside the code state that made it: a
fit made by older code is redone when a src/ file this script uses has changed since. Writes
``grid.csv/.md``, ``grid.png``, ``posterior_24h.csv/.md``, ``goodness.csv/.md``,
``compare_24h.csv/.md``, ``goodness.png`` and ``summary.json``.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    code_stamp,
    describe_fit,
    figure,
    parse,
    read_json,
    reusable,
    run_fit,
    save_figure,
    write_json,
    write_table,
)

STEM = "09_feedback_nsr001"
SEED = 20261214
RECORD = "nsr001"
BEATS = 1000
TAU_SYM = (2, 4, 6, 8)
TAU_VAG = (1, 2, 4, 6)
PAPER_TAUS = (8, 2)  # (tau_sym, tau_vag) of the paper's main runs
GOODNESS_DRAWS = 100
#: 24 h feedback fits keep at most this much pointwise log likelihood (for LOO).
LOGLIK_BYTES_24H = 2**29


def cached_fit(name: str, model, data, *, cache: Path, seed: int, quick, loglik_bytes=2**30):
    """The fit of ``model`` to ``data`` from ``cache/<name>.nc``, or fitted and stored there
    (not with ``quick``); returns (fit, seconds spent fitting, 0 when cached). A cached fit is
    reused only when ``cache/<name>.code.json`` says it was made by code whose src/ files this
    script uses are unchanged since (``_common.reusable``)."""
    from cardiotone.errors import BadInput
    from cardiotone.inference import load_fit

    path = cache / f"{name}.nc"
    stamp = path.with_suffix(".code.json")
    if path.is_file() and not quick and stamp.is_file() and reusable(read_json(stamp), __file__):
        try:
            fit = load_fit(path)
            if fit.data.sha256 == data.sha256:
                return fit, 0.0
        except BadInput:
            pass  # unreadable (e.g. a half-written file from an older run): refit
    t0 = time.perf_counter()
    fit = run_fit(model, data, seed=seed, quick=quick, max_loglik_bytes=loglik_bytes)
    seconds = time.perf_counter() - t0
    if not quick:
        fit.save(path, overwrite=True)
        write_json(stamp, code_stamp())
    return fit, seconds


def compare_table(fits: dict) -> pd.DataFrame:
    """``cardiotone.compare`` of ``fits`` as a plain table indexed by model name."""
    from cardiotone.inference import compare

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        table = compare(fits)
    keep = ["rank", "elpd", "p", "elpd_diff", "weight", "se", "dse", "n_intervals"]
    keep += [c for c in ("k_good", "k_bad", "k_very_bad") if c in table]
    return table[keep].rename_axis("model").reset_index()


def grid_part(data, args, cache: Path, taus) -> pd.DataFrame:
    """Fit the delay grid and the constant model to ``data``; their LOO comparison."""
    from cardiotone.models import ConstantRates, FeedbackRates

    fits, seconds, medians = {}, {}, {}
    fits["constant"], seconds["constant"] = cached_fit(
        "grid_constant", ConstantRates(), data, cache=cache, seed=SEED, quick=args.quick
    )
    for i, (ts, tv) in enumerate(taus):
        name = f"tau_sym={ts},tau_vag={tv}"
        model = FeedbackRates(fixed={"tau_sym": ts, "tau_vag": tv})
        fits[name], seconds[name] = cached_fit(
            f"grid_{ts}_{tv}", model, data, cache=cache, seed=SEED + 1 + i, quick=args.quick
        )
    table = compare_table(fits)
    for name, f in fits.items():
        s = f.summary()
        medians[name] = {p: float(s.loc[p, "median"]) for p in f.model.param_names}
        medians[name]["converged"] = bool(f.convergence.converged)
        medians[name]["rhat_max"] = float(s.loc[list(f.model.param_names), "r_hat"].max())
    extra = pd.DataFrame([{"model": n, **medians[n], "fit_s": seconds[n]} for n in fits]).set_index(
        "model"
    )
    return table.join(extra, on="model")


def plot_grid(table: pd.DataFrame, taus_sym, taus_vag, out: Path) -> None:
    """elpd difference to the best model over the (tau_sym, tau_vag) grid."""
    fig, axes = figure(1, 2, size=(9, 3.6))
    ax = axes[0][0]
    m = np.full((len(taus_vag), len(taus_sym)), np.nan)
    by = table.set_index("model")
    for i, tv in enumerate(taus_vag):
        for j, ts in enumerate(taus_sym):
            name = f"tau_sym={ts},tau_vag={tv}"
            if name in by.index:
                m[i, j] = -by.loc[name, "elpd_diff"]
    im = ax.imshow(m, origin="lower", cmap="viridis_r", aspect="auto")
    ax.set_xticks(range(len(taus_sym)), taus_sym)
    ax.set_yticks(range(len(taus_vag)), taus_vag)
    ax.set_xlabel("tau_sym (beats)")
    ax.set_ylabel("tau_vag (beats)")
    ax.set_title("elpd below the best (LOO)", fontsize=9)
    fig.colorbar(im, ax=ax)
    ax = axes[0][1]
    order = table.sort_values("elpd")
    ax.errorbar(order["elpd"], range(len(order)), xerr=order["se"], fmt="o", ms=3)
    ax.set_yticks(range(len(order)), order["model"], fontsize=6)
    ax.set_xlabel("elpd_loo (censored, common intervals)")
    ax.set_title("PSIS-LOO per model", fontsize=9)
    save_figure(fig, out, "grid")


def day_part(data, args, cache: Path):
    """The (8, 2) feedback fit and the constant fit of the whole record, their goodness of
    fit and LOO comparison."""
    from cardiotone.checks.goodness import goodness
    from cardiotone.models import ConstantRates, FeedbackRates

    ts, tv = PAPER_TAUS
    fits, seconds, good = {}, {}, {}
    models = {
        "constant": ConstantRates(),
        f"feedback (tau_sym={ts},tau_vag={tv})": FeedbackRates(
            fixed={"tau_sym": ts, "tau_vag": tv}
        ),
    }
    for i, (name, model) in enumerate(models.items()):
        fits[name], seconds[name] = cached_fit(
            f"day_{'constant' if i == 0 else 'feedback'}",
            model,
            data,
            cache=cache,
            seed=SEED + 100 + i,
            quick=args.quick,
            loglik_bytes=LOGLIK_BYTES_24H,
        )
        draws = 10 if args.quick else GOODNESS_DRAWS
        good[name] = goodness(fits[name], draws=draws, rng=SEED + 200 + i)
    post = []
    for name, f in fits.items():
        s = f.summary()
        for p in s.index:
            post.append({"model": name, "quantity": p, **s.loc[p].to_dict()})
    gtab = pd.DataFrame(
        [{"model": n, **g.summary(), "draws": g.distance.size} for n, g in good.items()]
    )
    return fits, seconds, pd.DataFrame(post), gtab, compare_table(fits), good


def plot_goodness(good: dict, out: Path) -> None:
    fig, axes = figure(1, 2, size=(9, 3.2))
    for k, (name, g) in enumerate(good.items()):
        axes[0][0].hist(g.distance, bins=20, alpha=0.6, color=f"C{k}", label=name)
        axes[0][1].hist(g.acf1, bins=20, alpha=0.6, color=f"C{k}", label=name)
    g = next(iter(good.values()))
    axes[0][0].axvline(g.band, color="k", ls="--", lw=1, label="95% band")
    axes[0][1].axvline(g.acf_band, color="k", ls="--", lw=1, label="95% band")
    axes[0][0].set_xlabel("KS distance of u (per posterior draw)")
    axes[0][1].set_xlabel("lag-1 autocorrelation of Phi^-1(u)")
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"{RECORD}, whole record: time-rescaling goodness of fit", fontsize=10)
    save_figure(fig, out, "goodness")


def main(argv=None) -> int:
    import cardiotone

    args = parse(STEM, __doc__.splitlines()[0], argv)
    code_stamp()  # the code this run is, read before any fit
    cache = Path.home() / ".cache" / "cardiotone" / "analyses" / STEM
    if not args.quick:
        cache.mkdir(parents=True, exist_ok=True)
    rec = cardiotone.load_record(RECORD, download=False)
    if args.quick:
        taus_sym, taus_vag = (8,), (2,)
        window, day = rec.window(0, beats=300), rec.window(0, beats=600)
    else:
        taus_sym, taus_vag = TAU_SYM, TAU_VAG
        window, day = rec.window(0, beats=BEATS), rec
    taus = [(ts, tv) for ts in taus_sym for tv in taus_vag]
    settings = describe_fit(args.quick or "cohort")

    grid = grid_part(window, args, cache, taus)
    best = grid.iloc[0]
    write_table(
        grid,
        args.out,
        "grid",
        f"{RECORD}, first {len(window)} intervals: constant model and FeedbackRates per "
        f"(tau_sym, tau_vag) in beats, PSIS-LOO by cardiotone.compare on the "
        f"{int(best['n_intervals'])} intervals all model (censored, 1/128 s); weight = ArviZ "
        f"stacking; parameter columns are posterior medians; sampler {settings}.",
    )
    plot_grid(grid, taus_sym, taus_vag, args.out)

    fits, seconds, post, gtab, ctab, good = day_part(day, args, cache)
    label = "whole record" if not args.quick else f"first {len(day)} intervals [QUICK]"
    write_table(
        post,
        args.out,
        "posterior_24h",
        f"{RECORD}, {label} ({len(day)} intervals): posterior summaries (median, 94% HDI, "
        f"ESS, R-hat) of the constant and the (8, 2) feedback model; sampler {settings}.",
    )
    write_table(
        gtab,
        args.out,
        "goodness",
        f"{RECORD}, {label}: time-rescaling KS distance over posterior draws (median and 94% "
        "interval; band 1.36/sqrt(N)), fraction of draws inside the band, median lag-1 "
        "autocorrelation of Phi^-1(u) (band 1.96/sqrt(N)); randomised PIT for the censored "
        "likelihood (cardiotone.checks.goodness).",
    )
    write_table(
        ctab,
        args.out,
        "compare_24h",
        f"{RECORD}, {label}: PSIS-LOO comparison (cardiotone.compare) on the common intervals.",
    )
    plot_goodness(good, args.out)
    feedback_name = next(n for n in fits if n != "constant")
    fb_row = ctab.set_index("model").loc[feedback_name]
    c_row = ctab.set_index("model").loc["constant"]
    write_json(
        args.out / "summary.json",
        {
            "record": RECORD,
            "quick": args.quick,
            "sampler": settings,
            "grid": {
                "intervals": int(best["n_intervals"]),
                "best": best["model"],
                "best_weight": float(best["weight"]),
                "table": grid.to_dict(orient="records"),
            },
            "day": {
                "intervals": len(day),
                "fit_s": seconds,
                "convergence": {n: str(f.convergence) for n, f in fits.items()},
                "converged": {n: bool(f.convergence.converged) for n, f in fits.items()},
                "goodness": gtab.to_dict(orient="records"),
                "loo_winner": ctab.iloc[0]["model"],
                "elpd_feedback_minus_constant": float(fb_row["elpd"] - c_row["elpd"]),
                "dse": float(ctab["dse"].max()),
            },
        },
    )
    print(grid[["model", "elpd", "elpd_diff", "dse", "weight"]].to_string())
    print(ctab.to_string())
    print(gtab.to_string())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
