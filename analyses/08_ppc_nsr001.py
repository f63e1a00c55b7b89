"""Posterior-predictive checks of the constant-rate model (Case I) on nsr001's first 1000
cleaned intervals: can an iid model reproduce the record's variability and correlations?

The constant model is fitted with ``cardiotone.fit`` (censored likelihood, default priors and
sampler settings); 200 posterior draws each give one simulated record of the same length,
rounded to the record's 1/128 s resolution. Every statistic of ``cardiotone.checks.ppc``
(mean, min, max, SDNN, RMSSD, pNN50, SD1, SD2, LF/HF, R/S Hurst plain and corrected, DFA,
alpha_1, alpha_2) is compared with its predictive distribution: predictive mean, 94% interval,
two-sided posterior-predictive p-value (mid-p; 0 = outside all 200 predictive values).

Writes ``ppc.csv/.md``, ``ppc.png`` (predictive histograms, observed value marked) and
``summary.json``.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import figure, parse, save_figure, write_json, write_table

STEM = "08_ppc_nsr001"
SEED = 20261214
RECORD = "nsr001"
BEATS = 1000
DRAWS = 200


def fit_constant(data, quick: bool):
    """The constant model's posterior for ``data`` (tiny sampler settings with ``quick``)."""
    from cardiotone.inference import fit
    from cardiotone.models import ConstantRates

    settings = {"nwalkers": 12, "chains": 2, "max_steps": 60} if quick else {}
    with warnings.catch_warnings():  # non-convergence is recorded in fit.convergence
        warnings.simplefilter("ignore", UserWarning)
        return fit(ConstantRates(), data, rng=SEED, progress=False, **settings), settings


def plot(table, predicted, out: Path) -> None:
    names = list(table.index)
    cols = 4
    rows = int(np.ceil(len(names) / cols))
    fig, axes = figure(rows, cols, size=(3.2 * cols, 2.4 * rows))
    for ax, name in zip(axes.ravel(), names, strict=False):
        ax.hist(predicted[name][np.isfinite(predicted[name])], bins=25, color="0.7")
        ax.axvline(table.loc[name, "observed"], color="r", lw=1.5)
        ax.set_title(f"{name} (p = {table.loc[name, 'p_value']:.2g})", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(names) :]:
        ax.axis("off")
    fig.suptitle("constant model, nsr001: predictive (grey) vs observed (red)", fontsize=10)
    save_figure(fig, out, "ppc")


def main(argv=None) -> int:
    import cardiotone
    from cardiotone.checks.ppc import (
        STATISTICS,
        posterior_predictive,
        ppc_statistics,
        statistic_values,
    )

    args = parse(STEM, __doc__.splitlines()[0], argv)
    beats, draws = (300, 20) if args.quick else (BEATS, DRAWS)
    data = cardiotone.load_record(RECORD, download=False).window(0, beats)
    fit, settings = fit_constant(data, args.quick)
    rr = posterior_predictive(fit, draws=draws, rng=SEED)
    stats = tuple(STATISTICS)
    table = ppc_statistics(fit, stats=stats)
    predicted = statistic_values(rr, stats)
    caption = (
        f"Posterior-predictive checks, constant model (censored), {RECORD} first {beats} "
        f"intervals, {rr.shape[0]} predictive records; {fit.convergence}. q03/q97: 94% "
        "interval; p_value two-sided mid-p (0 = outside every predictive value). Units: s "
        "(mean, min, max, sdnn, rmssd, sd1, sd2), % (pnn50), dimensionless otherwise."
    )
    write_table(table.reset_index(), args.out, "ppc", caption)
    plot(table, predicted, args.out)
    write_json(
        args.out / "summary.json",
        {
            "record": RECORD,
            "beats": beats,
            "draws": int(rr.shape[0]),
            "fit_settings": settings or "defaults",
            "convergence": str(fit.convergence),
            "converged": bool(fit.convergence.converged),
            "table": table.reset_index().to_dict(orient="records"),
            "extreme": [s for s in stats if table.loc[s, "p_value"] < 0.01],
        },
    )
    print(caption)
    print(table.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
