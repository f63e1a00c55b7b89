"""The paper's baroreflex-feedback sweeps (Case III): Hurst exponents against the maximal firing
rates SYM and PARASYM, for two delay settings and the denervations, over many seeds.

The paper plots single runs of R/S Hurst exponents against SYM (at PARASYM = 1 and 30) and
PARASYM (at SYM = 1 and 30) for (TAUP, TAUS) = (2, 8) and (6, 6), and after cutting the vagus,
the sympathetic nerve or both. Here every point is the mean over SEEDS independent runs, with a
95% interval of that mean (mean +- 1.96 SE), for three named estimators: plain R/S and
Anis-Lloyd-Peters-corrected R/S (nolds-compatible default windows) and DFA (order 1,
non-overlapping boxes, default scales).

Settings the paper does not give (stated in every table): delays counted in beats
(``FeedbackRates(delay_unit="beats")``: rates of interval k from RR_{k-tau}); sigmoid
beta = 7 and RRref = 0.58125 s (the paper's); intrinsic rate lam_int and thresholds T from the
paper's own histogram example (Appendix II), lam_int = 5.481 /s, T = (.55, .63, .72) s, and as a
sensitivity check lam_int = 1 /s (the intrinsic channel then wins fewer beats); series of
N = 2000 intervals after a burn-in of 500 from constant intervals.
The paper's qualitative claims (MODELS.md, Case III) are checked in ``claims.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import figure, parse, save_figure, write_json, write_table

STEM = "04_feedback_sweeps"
SEED = 20261214
LAM_INTS = (5.481, 1.0)  # Appendix II value, and a weaker intrinsic tone (sensitivity)
T = (0.55, 0.63, 0.72)
GRID = (0.0, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0)
DELAYS = {"(tau_vag, tau_sym) = (2, 8)": (8, 2), "(tau_vag, tau_sym) = (6, 6)": (6, 6)}
ESTIMATORS = ("rs_plain", "rs_corrected", "dfa")
LABEL = {
    "rs_plain": "R/S plain",
    "rs_corrected": "R/S corrected (Anis-Lloyd-Peters)",
    "dfa": "DFA alpha (order 1)",
}


def sweeps(grid):
    """(delay label, sweep name, swept parameter, held parameter, held value) of every curve."""
    out = []
    for dl in DELAYS:
        out += [
            (dl, "vs SYM at PARASYM = 1", "sym", "parasym", 1.0),
            (dl, "vs SYM at PARASYM = 30", "sym", "parasym", 30.0),
            (dl, "vs PARASYM at SYM = 1", "parasym", "sym", 1.0),
            (dl, "vs PARASYM at SYM = 30", "parasym", "sym", 30.0),
        ]
    first = next(iter(DELAYS))
    out += [
        (first, "vagus denervated (PARASYM = 0), vs SYM", "sym", "parasym", 0.0),
        (first, "sympathetic denervated (SYM = 0), vs PARASYM", "parasym", "sym", 0.0),
    ]
    return out


def theta_rows(swept, held, held_value, grid, seeds, lam_int) -> np.ndarray:
    """(len(grid) * seeds, 6) rows sym, lam_int, parasym, T_sym, T_int, T_vag."""
    x = np.repeat(np.asarray(grid, dtype=float), seeds)
    p = {swept: x, held: np.full(x.size, held_value)}
    return np.column_stack(
        [p["sym"], np.full(x.size, lam_int), p["parasym"], *(np.full(x.size, t) for t in T)]
    )


def measure(rr: np.ndarray) -> dict[str, np.ndarray]:
    from cardiotone.checks.fractal import dfa, hurst_rs

    return {
        "rs_plain": np.asarray(hurst_rs(rr).H),
        "rs_corrected": np.asarray(hurst_rs(rr, corrected=True).H),
        "dfa": np.asarray(dfa(rr).alpha),
    }


def simulate(delays, theta, n, burn, case):
    from cardiotone.models import FeedbackRates

    m = FeedbackRates(likelihood="density", fixed={"tau_sym": delays[0], "tau_vag": delays[1]})
    rng = np.random.default_rng([SEED, *case])
    return m.simulate_array(theta, n + burn, rng=rng)[:, burn:]


def summarise(values: np.ndarray, seeds: int):
    v = values.reshape(-1, seeds)
    mean = v.mean(1)
    se = v.std(1, ddof=1) / np.sqrt(seeds)
    return mean, mean - 1.96 * se, mean + 1.96 * se, v.std(1, ddof=1)


def claims(table: pd.DataFrame, both_cut: dict, est: str) -> pd.DataFrame:
    """The paper's qualitative claims, each with the numbers that decide it (estimator est)."""
    t = table[table.estimator == est]
    d28, d66 = list(DELAYS)

    def curve(dl, sweep):
        c = t[(t.delays == dl) & (t.sweep == sweep)].sort_values("x")
        return c

    def ends(c):
        lo, hi = c.iloc[0], c.iloc[-1]
        return lo, hi, hi["mean"] - lo["mean"]

    rows = []

    def add(claim, c, verdict, detail):
        rows.append({"claim": claim, "estimator": LABEL[est], "holds": verdict, "numbers": detail})

    def fmt(r):
        return f"{r['mean']:.3f} [{r['lo95']:.3f}, {r['hi95']:.3f}]"

    c = curve(d28, "vs PARASYM at SYM = 1")
    lo, hi, diff = ends(c)
    add(
        "H rises from ~0.5 toward 1 with PARASYM at SYM = 1 (delays 2, 8)",
        c,
        bool(diff > 0.1 and hi["mean"] > 0.75),
        f"PARASYM {lo.x:g}: {fmt(lo)}; PARASYM {hi.x:g}: {fmt(hi)}; max {c['mean'].max():.3f}",
    )
    c = curve(d28, "vs SYM at PARASYM = 30")
    lo, hi, diff = ends(c)
    add(
        "H falls to ~0.5 as SYM grows at PARASYM = 30 (delays 2, 8)",
        c,
        bool(diff < -0.05 and abs(hi["mean"] - 0.5) < 0.07),
        f"SYM {lo.x:g}: {fmt(lo)}; SYM {hi.x:g}: {fmt(hi)}",
    )
    c = curve(d28, "vs SYM at PARASYM = 1")
    add(
        "H hovers ~0.5 with SYM at PARASYM = 1 (delays 2, 8)",
        c,
        bool(np.all(np.abs(c["mean"] - 0.5) < 0.07)),
        f"range of means {c['mean'].min():.3f}-{c['mean'].max():.3f}",
    )
    c = curve(d28, "vs PARASYM at SYM = 30")
    add(
        "H stays near 0.5 even for high PARASYM at SYM = 30 (delays 2, 8)",
        c,
        bool(np.all(np.abs(c["mean"] - 0.5) < 0.07)),
        f"range of means {c['mean'].min():.3f}-{c['mean'].max():.3f}",
    )
    c = curve(d28, "vagus denervated (PARASYM = 0), vs SYM")
    add(
        "H stays ~0.5 with the vagus denervated",
        c,
        bool(np.all(np.abs(c["mean"] - 0.5) < 0.07)),
        f"range of means {c['mean'].min():.3f}-{c['mean'].max():.3f}",
    )
    c = curve(d28, "sympathetic denervated (SYM = 0), vs PARASYM")
    lo, hi, diff = ends(c)
    add(
        "H rises (0.5 to ~1) with PARASYM with the sympathetic nerve denervated",
        c,
        bool(diff > 0.1),
        f"PARASYM {lo.x:g}: {fmt(lo)}; PARASYM {hi.x:g}: {fmt(hi)}; max {c['mean'].max():.3f}",
    )
    b = both_cut[est]
    add(
        "both nerves cut gives ~0.5 (paper 0.4996)",
        None,
        bool(abs(b["mean"] - 0.5) < 0.03),
        f"{b['mean']:.4f} [{b['lo95']:.4f}, {b['hi95']:.4f}]",
    )
    spans = {}
    for dl in (d28, d66):
        spans[dl] = [
            float(curve(dl, s)["mean"].max() - curve(dl, s)["mean"].min())
            for s in ("vs PARASYM at SYM = 1", "vs SYM at PARASYM = 30")
        ]
    add(
        "trends weaker with tau_S = tau_V = 6",
        None,
        bool(np.all(np.array(spans[d66]) < np.array(spans[d28]))),
        f"span of mean H (vs PARASYM at SYM=1, vs SYM at PARASYM=30): (2, 8) "
        f"{spans[d28][0]:.3f}, {spans[d28][1]:.3f}; (6, 6) {spans[d66][0]:.3f}, "
        f"{spans[d66][1]:.3f}",
    )
    return pd.DataFrame(rows)


#: Estimators a verdict counts: plain R/S is biased upward by about 0.1 at N = 1000
#: (07_fractal_estimators), so a "~0.5" read on it says nothing; its rows stay in the tables.
COUNTED = ("rs_corrected", "dfa")


def verdicts(ct: pd.DataFrame) -> list[dict]:
    """One verdict per claim, from the rows it shows (corrected R/S and DFA, both lam_int
    settings; plain R/S is left out of both the count and the numbers): "holds" if it holds
    for every one of them, "does not hold" if for none, else "cannot be decided" (it depends
    on the estimator or the setting)."""
    out = []
    counted = {LABEL[e] for e in COUNTED}
    for claim, g in ct.groupby("claim", sort=False):
        g = g[g["estimator"].isin(counted)]
        h = g["holds"].astype(bool)
        verdict = "holds" if h.all() else "does not hold" if not h.any() else "cannot be decided"
        parts = [
            f"{r.estimator}, lam_int {r.lam_int:g}: {'yes' if r.holds else 'no'} ({r.numbers})"
            for r in g.itertuples()
        ]
        held = (
            f"holds in {int(h.sum())} of {h.size} (estimator x setting; plain R/S, biased by "
            "about +0.1 at N = 1000, not counted)"
        )
        out.append({"claim": claim, "verdict": verdict, "numbers": held + "; " + "; ".join(parts)})
    return out


def plot(table, curves, both, seeds, out, tag):
    """One 2x2 figure per delay setting and one of the denervations."""
    for dl in DELAYS:
        fig, axes = figure(2, 2, size=(10, 7))
        names = [c[1] for c in curves if c[0] == dl][:4]
        for ax, name in zip(axes.ravel(), names, strict=True):
            for est in ESTIMATORS:
                c = table[(table.delays == dl) & (table.sweep == name) & (table.estimator == est)]
                ax.errorbar(
                    c.x,
                    c["mean"],
                    yerr=[c["mean"] - c.lo95, c.hi95 - c["mean"]],
                    marker="o",
                    ms=3,
                    capsize=2,
                    label=LABEL[est],
                )
            ax.axhline(0.5, color="grey", lw=0.5)
            ax.set_title(name, fontsize=9)
            ax.set_xlabel(name.split()[1] + " (1/s)")
            ax.set_ylabel("exponent")
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f"{dl}, {tag}, mean of {seeds} seeds with 95% intervals", fontsize=10)
        save_figure(fig, out, f"sweeps_{tag}_" + "_".join(map(str, DELAYS[dl])))
    fig, axes = figure(1, 2, size=(10, 3.8))
    den = [c[1] for c in curves if "denervated" in c[1]]
    for ax, name in zip(axes.ravel(), den, strict=True):
        for est in ESTIMATORS:
            c = table[(table.sweep == name) & (table.estimator == est)]
            ax.errorbar(
                c.x,
                c["mean"],
                yerr=[c["mean"] - c.lo95, c.hi95 - c["mean"]],
                marker="o",
                ms=3,
                capsize=2,
                label=LABEL[est],
            )
            ax.axhline(both[est]["mean"], ls=":", lw=1, color="k")
        ax.axhline(0.5, color="grey", lw=0.5)
        ax.set_title(name + f", {tag} (dotted: both cut)", fontsize=9)
        ax.set_ylabel("exponent")
    axes[0][0].legend(fontsize=7)
    save_figure(fig, out, f"denervation_{tag}")


def main(argv=None):
    args = parse(STEM, __doc__.splitlines()[0], argv)
    n, burn, seeds = (400, 100, 4) if args.quick else (2000, 500, 20)
    grid = GRID[::3] if args.quick else GRID
    setting = (
        f"delays in beats; beta = 7, RRref = 0.58125 s; lam_int in {LAM_INTS} /s, T = {T} s; "
        f"N = {n} intervals after a burn-in of {burn}; {seeds} seeds per point, 95% interval "
        "of the mean = mean +- 1.96 SE"
    )
    rows, both_rows, claim_tables = [], [], []
    curves = sweeps(grid)
    for li, lam_int in enumerate(LAM_INTS):
        for case, (dl, name, swept, held, value) in enumerate(curves):
            theta = theta_rows(swept, held, value, grid, seeds, lam_int)
            rr = simulate(DELAYS[dl], theta, n, burn, (li, case))
            mean_rr = rr.mean(1).reshape(-1, seeds).mean(1)
            for est, h in measure(rr).items():
                mean, lo, hi, sd = summarise(h, seeds)
                for k, x in enumerate(grid):
                    rows.append(
                        {
                            "lam_int": lam_int,
                            "delays": dl,
                            "sweep": name,
                            "swept": swept,
                            "held": held,
                            "held_value": value,
                            "x": x,
                            "estimator": est,
                            "mean": mean[k],
                            "lo95": lo[k],
                            "hi95": hi[k],
                            "sd": sd[k],
                            "seeds": seeds,
                            "mean_rr": mean_rr[k],
                        }
                    )
        theta0 = theta_rows("sym", "parasym", 0.0, (0.0,), seeds, lam_int)
        rr0 = simulate(next(iter(DELAYS.values())), theta0, n, burn, (li, len(curves)))
        both = {}
        for est, h in measure(rr0).items():
            mean, lo, hi, sd = summarise(h, seeds)
            both[est] = {"mean": mean[0], "lo95": lo[0], "hi95": hi[0], "sd": sd[0]}
            both_rows.append({"lam_int": lam_int, "estimator": LABEL[est], **both[est]})
        sub = pd.DataFrame(rows)
        sub = sub[sub.lam_int == lam_int]
        for est in ESTIMATORS:
            ct = claims(sub, both, est)
            ct.insert(0, "lam_int", lam_int)
            claim_tables.append(ct)
        plot(sub, curves, both, seeds, args.out, f"lam_int{lam_int:g}")
    table = pd.DataFrame(rows)
    write_table(
        table, args.out, "sweeps", f"Hurst/DFA exponents along the paper's sweeps. {setting}."
    )
    write_table(
        pd.DataFrame(both_rows),
        args.out,
        "both_cut",
        f"SYM = PARASYM = 0 (both nerves cut). {setting}.",
    )
    ct = pd.concat(claim_tables, ignore_index=True)
    write_table(
        ct,
        args.out,
        "claims",
        "The paper's qualitative claims (MODELS.md, Case III) against the sweeps; "
        "'~0.5' means within 0.07 of 0.5 (0.03 for both cut), 'rises' an increase > 0.1 "
        f"of the mean. {setting}.",
    )
    write_json(
        args.out / "summary.json",
        {
            "settings": setting,
            "both_cut": both_rows,
            "claims": verdicts(ct),
            "claims_by_setting": ct.to_dict(orient="records"),
        },
    )
    print((args.out / "claims.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
