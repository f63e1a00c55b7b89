"""Simulation-based calibration of cardiotone.fit (Talts et al. 2018, arXiv:1804.06788).

ConstantRates with fixed thresholds and the censored likelihood: 100 parameter sets drawn from
the default priors (restricted to the model's support), 500 simulated intervals each, every
interval rounded to its 1/128 s bin (what the censored likelihood describes), a fit of each,
and the rank of every true parameter among 99 posterior draws spread over the fit's thinned
draws. Calibrated inference gives ranks uniform on 0..99; each parameter's rank histogram (10
bins) is tested by a chi-square test, Bonferroni-corrected over the 6 parameters.

Writes ``ranks.csv`` (truths and ranks per simulation), ``chi_square.csv/.md``,
``rank_histograms.png`` (with the 99% band of a uniform histogram) and ``summary.json``.
``--quick``: 2 simulations of 80 intervals with the shortest runs (a smoke run, no verdict).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
import scipy.stats
from _common import figure, parse, save_figure, write_json, write_table

STEM = "06_calibration"
SEED = 20261214
FULL = {"n_sims": 100, "n": 500, "draws": 99, "bins": 10, "nwalkers": 16, "chains": 2}
FULL["max_steps"] = 1500
QUICK = {"n_sims": 2, "n": 80, "draws": 9, "bins": 5, "nwalkers": 12, "chains": 2}
QUICK["max_steps"] = 50
# SBC needs every prior draw's data to be fittable: under the default rate priors (0.01-50 /s)
# a draw with all three rates near 0.01 /s gives RR of tens of seconds, which fit() refuses as
# "not in seconds". So truths and fits share rates restricted to 0.3-30 /s (mean RR at most
# ~3.5 s); thresholds keep their default prior.
RATE_PRIOR = (0.3, 30.0)


def priors():
    """The rate priors of this calibration (the same for drawing truths and for fitting)."""
    return {p: scipy.stats.loguniform(*RATE_PRIOR) for p in ("lam_sym", "lam_int", "lam_vag")}


ALPHA = 0.01  # family-wise level of the uniformity test


def _plot(res, out: Path) -> None:
    hist = res.histogram()
    expected = res.ranks.shape[0] / res.bins
    lo, hi = scipy.stats.binom.ppf([0.005, 0.995], res.ranks.shape[0], 1 / res.bins)
    fig, axes = figure(2, 3, size=(10.0, 5.5))
    for j, (ax, name) in enumerate(zip(axes.ravel(), res.names, strict=True)):
        ax.axhspan(lo, hi, color="0.85", label="99% band (uniform)")
        ax.bar(np.arange(res.bins), hist[j], width=0.9, color="tab:blue")
        ax.axhline(expected, color="k", lw=1)
        ax.set_title(name)
        ax.set_xlabel(f"rank bin (of {res.draws + 1} ranks)")
    axes[0, 0].legend(loc="lower left", fontsize=7)
    fig.suptitle(f"SBC of fit(): {res.ranks.shape[0]} prior draws, N = {res.settings['n']}")
    save_figure(fig, out, "rank_histograms")


def main(argv=None) -> int:
    args = parse(STEM, __doc__.splitlines()[0], argv)
    from cardiotone.checks.sbc import sbc
    from cardiotone.models import ConstantRates

    settings = QUICK if args.quick else FULL
    t0 = time.perf_counter()
    res = sbc(ConstantRates(), priors=priors(), rng=SEED, progress=not args.quick, **settings)
    wall = time.perf_counter() - t0
    frame = pd.DataFrame(res.truths, columns=[f"true_{n}" for n in res.names])
    for j, name in enumerate(res.names):
        frame[f"rank_{name}"] = res.ranks[:, j]
    frame["converged"] = res.converged
    frame.to_csv(args.out / "ranks.csv", index=False)
    table = res.table().reset_index()
    table["p_bonferroni"] = np.minimum(1.0, table["p_value"] * len(res.names))
    write_table(
        table,
        args.out,
        "chi_square",
        f"Chi-square tests of uniform SBC ranks ({res.ranks.shape[0]} simulations, "
        f"{res.bins} bins, {res.draws} posterior draws each; seed {SEED}).",
    )
    conv = res.subset(res.converged)
    if conv.ranks.shape[0] >= 2 * res.bins:
        table_c = conv.table().reset_index()
        write_table(
            table_c,
            args.out,
            "chi_square_converged",
            f"The same tests on the {conv.ranks.shape[0]} converged fits only.",
        )
    _plot(res, args.out)
    uniform = res.min_p() > ALPHA
    verdict = "cannot be decided" if args.quick else ("holds" if uniform else "does not hold")
    write_json(
        args.out / "summary.json",
        {
            "claim": "fit() is calibrated: SBC ranks are uniform (chi-square, Bonferroni)",
            "verdict": verdict,
            "min_p_bonferroni": res.min_p(),
            "p_values": dict(zip(table["parameter"], table["p_value"], strict=True)),
            "unconverged_fits": res.unconverged,
            "min_p_bonferroni_converged_only": (
                conv.min_p() if conv.ranks.shape[0] >= 2 * res.bins else None
            ),
            "settings": res.settings | {"seed": SEED, "rate_prior_loguniform": list(RATE_PRIOR)},
            "wall_time_s": wall,
        },
    )
    print(table.to_string(index=False))
    print(f"min Bonferroni p = {res.min_p():.3g}; {res.unconverged} fits unconverged; {wall:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
