"""The paper's six-case Hurst table: pooled / de-pooled generators x fixed / inverse-Gaussian /
Pareto threshold times, measured with many seeds instead of one run.

Both generators produce iid intervals with the same law [16] (the first of three independent
exponentials and its index are independent, so "merge, then label" equals "race"), so every
exponent should be the same for both generators up to estimator bias and seed noise. The paper
reports single numbers (.5799 / .4682 / .4492 / .4985 / .5609 / .4684) without its parameters
or estimator; here each case is run with many independent replicates at N = 1000 and
N = 24 400 and measured with three named estimators.

Parameters (the paper gives none): the rates and thresholds of the paper's own histogram example
(Appendix II) lambda = (5, 5.481, 2.159) /s, T = (.55, .63, .72) s; inverse-Gaussian thresholds
with mean T_i and shape kappa_i = T_i^3 / 0.03^2 (SD 30 ms); Pareto thresholds with scale T_i
and shape alpha = 10 (mean 1.11 T_i).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import (
    bootstrap_ci,
    figure,
    holm,
    parse,
    permutation_pvalue,
    save_figure,
    write_json,
    write_table,
)

STEM = "03_hurst_generators"
LAM = (5.0, 5.481, 2.159)
T = (0.55, 0.63, 0.72)
IG_SD = 0.03
PARETO_ALPHA = 10.0
SEED = 20261214
THRESHOLDS = ("fixed", "inverse_gaussian", "pareto")
GENERATORS = ("pooled", "depooled")
#: The paper's table (one number per case, estimator not stated).
PAPER = {
    ("pooled", "fixed"): 0.5799,
    ("depooled", "fixed"): 0.4682,
    ("pooled", "inverse_gaussian"): 0.4492,
    ("depooled", "inverse_gaussian"): 0.4985,
    ("pooled", "pareto"): 0.5609,
    ("depooled", "pareto"): 0.4684,
}
ESTIMATORS = ("rs_plain", "rs_corrected", "dfa")


def estimator_labels(n: int) -> dict[str, str]:
    """How each estimator is configured for series of length ``n`` (stated next to numbers)."""
    from cardiotone.checks.fractal import default_scales, default_windows

    w = default_windows(n)
    s = default_scales(n)
    return {
        "rs_plain": f"R/S (nolds-compatible, {w.size} windows {w[0]}-{w[-1]}), plain",
        "rs_corrected": f"R/S Anis-Lloyd-Peters corrected (same {w.size} windows {w[0]}-{w[-1]})",
        "dfa": f"DFA order 1, non-overlapping boxes, {s.size} scales {s[0]}-{s[-1]}",
    }


def shape_for(thresholds: str):
    """Shape parameters of the random threshold laws (None for fixed thresholds)."""
    if thresholds == "inverse_gaussian":
        return np.asarray(T) ** 3 / IG_SD**2
    if thresholds == "pareto":
        return np.full(3, PARETO_ALPHA)
    return None


def measure(rr: np.ndarray) -> dict[str, np.ndarray]:
    """The three exponents of every row of ``rr``."""
    from cardiotone.checks.fractal import dfa, hurst_rs

    return {
        "rs_plain": np.asarray(hurst_rs(rr).H),
        "rs_corrected": np.asarray(hurst_rs(rr, corrected=True).H),
        "dfa": np.asarray(dfa(rr).alpha),
    }


def simulate_case(generator: str, thresholds: str, n: int, reps: int, case: int) -> np.ndarray:
    """``reps`` independent series of ``n`` intervals (rows), seeded by (SEED, case, n)."""
    from cardiotone.simulate import simulate_constant

    rng = np.random.default_rng([SEED, case, n])
    lam = np.broadcast_to(np.asarray(LAM), (reps, 3))
    return simulate_constant(
        lam, T, n, thresholds=thresholds, shape=shape_for(thresholds), generator=generator, rng=rng
    )


def single_run_p(p: np.ndarray, d: np.ndarray, diff: float) -> float:
    """Fraction of (pooled run, de-pooled run) pairs whose exponents differ by at least
    ``|diff|``: how often one run of each generator shows a gap as large as the paper's."""
    return float(np.mean(np.abs(p[:, None] - d[None, :]) >= abs(diff)))


def main(argv=None):
    args = parse(STEM, __doc__.splitlines()[0], argv)
    lengths = (300, 1000) if args.quick else (1000, 24400)
    reps = 8 if args.quick else 200
    n_boot = 200 if args.quick else 2000
    n_perm = 500 if args.quick else 10000

    values: dict[tuple, np.ndarray] = {}
    rows = []
    for n in lengths:
        labels = estimator_labels(n)
        for ti, thr in enumerate(THRESHOLDS):
            for gi, gen in enumerate(GENERATORS):
                rr = simulate_case(gen, thr, n, reps, case=10 * ti + gi)
                for est, h in measure(rr).items():
                    values[(n, thr, gen, est)] = h
                    lo, hi = np.quantile(h, [0.025, 0.975])
                    paper = PAPER[(gen, thr)]
                    rows.append(
                        {
                            "N": n,
                            "thresholds": thr,
                            "generator": gen,
                            "estimator": est,
                            "replicates": h.size,
                            "mean": h.mean(),
                            "sd": h.std(ddof=1),
                            "q2.5": lo,
                            "q97.5": hi,
                            "paper": paper,
                            "paper_percentile": 100 * np.mean(h < paper),
                            "paper_in_95": bool(lo <= paper <= hi),
                            "settings": labels[est],
                        }
                    )
    table = pd.DataFrame(rows)
    setting = (
        f"lambda = {LAM} /s, T = {T} s; IG thresholds SD {IG_SD * 1e3:.0f} ms "
        f"(kappa_i = T_i^3/{IG_SD}^2); Pareto thresholds scale T_i, shape {PARETO_ALPHA:g}; "
        f"{reps} independent replicates per case, seeds SeedSequence([{SEED}, case, N])"
    )
    write_table(
        table,
        args.out,
        "six_cases",
        "Hurst/DFA exponents of the six generator cases: mean, SD and 2.5-97.5% range over "
        f"replicates, beside the paper's single value. {setting}.",
    )

    diffs = []
    for n in lengths:
        for thr in THRESHOLDS:
            for est in ESTIMATORS:
                p = values[(n, thr, "pooled", est)]
                d = values[(n, thr, "depooled", est)]
                est_d, lo, hi = bootstrap_ci(
                    lambda a, b: a.mean() - b.mean(), p, d, n_boot=n_boot, rng=SEED
                )
                diffs.append(
                    {
                        "N": n,
                        "thresholds": thr,
                        "estimator": est,
                        "mean_pooled": p.mean(),
                        "mean_depooled": d.mean(),
                        "diff": est_d,
                        "diff_lo95": lo,
                        "diff_hi95": hi,
                        "perm_p": permutation_pvalue(p, d, n_perm=n_perm, rng=SEED),
                        "paper_diff": PAPER[("pooled", thr)] - PAPER[("depooled", thr)],
                        "p_single_runs": single_run_p(
                            p, d, PAPER[("pooled", thr)] - PAPER[("depooled", thr)]
                        ),
                        "paper_diff_in_95": bool(
                            lo <= PAPER[("pooled", thr)] - PAPER[("depooled", thr)] <= hi
                        ),
                    }
                )
    dtab = pd.DataFrame(diffs)
    dtab["holm_p"] = holm(dtab["perm_p"].to_numpy())
    write_table(
        dtab,
        args.out,
        "pooled_vs_depooled",
        "Pooled minus de-pooled mean exponent: percentile-bootstrap 95% interval "
        f"({n_boot} resamples) and two-sided permutation p-value ({n_perm} permutations) of the "
        f"difference of means (holm_p: Holm-adjusted over the {len(diffs)} tests), beside the "
        "paper's difference; p_single_runs: fraction of (pooled, de-pooled) pairs of single runs "
        f"that differ by at least the paper's |difference|. {setting}.",
    )

    fig, axes = figure(len(lengths), len(THRESHOLDS), size=(11, 3.4 * len(lengths)))
    for i, n in enumerate(lengths):
        for j, thr in enumerate(THRESHOLDS):
            ax = axes[i][j]
            data, names = [], []
            for est in ESTIMATORS:
                for gen in GENERATORS:
                    data.append(values[(n, thr, gen, est)])
                    names.append(f"{est}\n{gen[:4]}")
            ax.boxplot(data, whis=(2.5, 97.5), showfliers=False)
            ax.set_xticks(range(1, len(names) + 1), names, fontsize=6)
            for k, gen in enumerate(GENERATORS):
                ax.axhline(
                    PAPER[(gen, thr)],
                    color=("C3", "C0")[k],
                    ls="--",
                    lw=1,
                    label=f"paper {gen} {PAPER[(gen, thr)]}",
                )
            ax.axhline(0.5, color="grey", lw=0.5)
            ax.set_title(f"{thr}, N = {n}", fontsize=9)
            ax.legend(fontsize=6)
    axes[0][0].set_ylabel("exponent (boxes: 2.5-97.5%)")
    save_figure(fig, args.out, "six_cases")

    write_json(
        args.out / "summary.json",
        {
            "settings": setting,
            "lengths": list(lengths),
            "replicates": reps,
            "estimators": {n: estimator_labels(n) for n in lengths},
            "cases": table.drop(columns="settings").to_dict(orient="records"),
            "differences": dtab.to_dict(orient="records"),
        },
    )
    return table, dtab


if __name__ == "__main__":
    main()
