"""Bias and spread of the fractal estimators on exact fractional Gaussian noise of known H.

Ground truth: unit-variance fGn drawn exactly by circulant embedding (Davies-Harte,
``cardiotone.fgn.fgn``) at N = 1000 and N = 10 000 and H in {0.3, 0.5, 0.7, 0.9}, 200
independent series per cell. Every series is measured by five estimators with the package's
default settings: R/S plain and R/S with the Anis-Lloyd-Peters correction (nolds' default
windows, ``logmid_n``), DFA order 1 over nolds' default scales (non-overlapping boxes), and the
heart-rate exponents alpha_1 (boxes 4-16) and alpha_2 (16-64). For fGn every one of them
estimates H, so bias = mean - H.

Writes ``estimators.csv/.md`` (one row per N x H x estimator: mean, bias, SD, RMSE, 2.5% and
97.5% quantiles over the seeds), ``bias.png`` and ``summary.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
from _common import figure, parse, save_figure, write_json, write_table

STEM = "07_fractal_estimators"
SEED = 20261214
LENGTHS = (1000, 10_000)
HURSTS = (0.3, 0.5, 0.7, 0.9)
SEEDS = 200
ESTIMATORS = ("rs_plain", "rs_corrected", "dfa", "dfa_alpha1", "dfa_alpha2")


def settings(n: int) -> dict[str, str]:
    """How each estimator is configured at length ``n`` (printed beside its numbers)."""
    from cardiotone.checks.fractal import default_scales, default_windows

    w, s = default_windows(n), default_scales(n)
    return {
        "rs_plain": f"R/S, {w.size} windows {w[0]}-{w[-1]}",
        "rs_corrected": f"R/S Anis-Lloyd-Peters, {w.size} windows {w[0]}-{w[-1]}",
        "dfa": f"DFA1, {s.size} scales {s[0]}-{s[-1]}, no overlap",
        "dfa_alpha1": "DFA1, scales 4-16",
        "dfa_alpha2": "DFA1, scales 16-64",
    }


def measure(x: np.ndarray) -> dict[str, np.ndarray]:
    """All five exponents of every row of ``x`` (vectorised over rows)."""
    from cardiotone.checks.fractal import dfa, dfa_alpha1, dfa_alpha2, hurst_rs

    return {
        "rs_plain": hurst_rs(x).H,
        "rs_corrected": hurst_rs(x, corrected=True).H,
        "dfa": dfa(x).alpha,
        "dfa_alpha1": dfa_alpha1(x).alpha,
        "dfa_alpha2": dfa_alpha2(x).alpha,
    }


def run(lengths, hursts, seeds: int) -> pd.DataFrame:
    """The bias table: one row per (N, H, estimator)."""
    from cardiotone.fgn import fgn

    streams = np.random.SeedSequence(SEED).spawn(len(lengths) * len(hursts))
    rows = []
    for i, n in enumerate(lengths):
        labels = settings(n)
        for j, h in enumerate(hursts):
            gen = np.random.default_rng(streams[i * len(hursts) + j])
            est = measure(fgn(n, h, size=seeds, rng=gen))
            for name in ESTIMATORS:
                v = est[name]
                q025, q975 = np.quantile(v, [0.025, 0.975])
                rows.append(
                    {
                        "N": n,
                        "H": h,
                        "estimator": name,
                        "mean": v.mean(),
                        "bias": v.mean() - h,
                        "sd": v.std(ddof=1),
                        "rmse": float(np.sqrt(np.mean((v - h) ** 2))),
                        "q025": q025,
                        "q975": q975,
                        "seeds": seeds,
                        "settings": labels[name],
                    }
                )
    return pd.DataFrame(rows)


def plot(table: pd.DataFrame, out: Path) -> None:
    lengths = sorted(table["N"].unique())
    fig, axes = figure(1, len(lengths), size=(5.0 * len(lengths), 4.0))
    for ax, n in zip(axes[0], lengths, strict=True):
        sub = table[table["N"] == n]
        for k, name in enumerate(ESTIMATORS):
            s = sub[sub["estimator"] == name]
            ax.errorbar(
                s["H"] + (k - 2) * 0.012,
                s["bias"],
                yerr=s["sd"],
                marker="o",
                capsize=3,
                label=name,
            )
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set(
            title=f"N = {n:,}: bias +- SD over {sub['seeds'].iloc[0]} seeds",
            xlabel="true H (exact fGn)",
            ylabel="estimate - H",
        )
        ax.legend(fontsize=7)
    save_figure(fig, out, "bias")


def main(argv=None) -> int:
    args = parse(STEM, __doc__.splitlines()[0], argv)
    lengths, hursts, seeds = ((1000,), (0.5, 0.9), 8) if args.quick else (LENGTHS, HURSTS, SEEDS)
    table = run(lengths, hursts, seeds)
    write_table(
        table,
        args.out,
        "estimators",
        f"Fractal estimators on exact fGn (Davies-Harte), {seeds} seeds per cell; "
        "bias = mean - H, sd over seeds, q025/q975 the 2.5%/97.5% quantiles.",
    )
    plot(table, args.out)
    worst = (
        table.assign(abs_bias=table["bias"].abs())
        .groupby(["N", "estimator"])["abs_bias"]
        .max()
        .reset_index()
    )
    write_json(
        args.out / "summary.json",
        {
            "seeds": seeds,
            "lengths": list(lengths),
            "hursts": list(hursts),
            "max_abs_bias": worst.to_dict(orient="records"),
            "rows": table.drop(columns="settings").to_dict(orient="records"),
        },
    )
    print(table.drop(columns="settings").to_string(index=False, float_format="%.4f"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
