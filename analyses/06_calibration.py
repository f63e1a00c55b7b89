"""Simulation-based calibration of cardiotone.fit (Talts et al. 2018, arXiv:1804.06788), for
the constant-rate and the baroreflex-feedback model.

Per model: 100 parameter sets drawn from the priors (restricted to the model's support), 500
simulated intervals each, a fit of each, and the rank of every true parameter among 99
posterior draws spread over the fit's thinned draws. Calibrated inference gives ranks uniform
on 0..99; each parameter's rank histogram (10 bins) is tested by a chi-square test,
Bonferroni-corrected over the 6 parameters.

- ``constant``: ConstantRates with fixed thresholds and the censored likelihood; every interval
  is rounded to its 1/128 s bin (what the censored likelihood describes).
- ``feedback``: FeedbackRates (delays in beats, (tau_sym, tau_vag) = (8, 2), sigmoids at the
  paper's values; free SYM, lam_int, PARASYM, T) with the density likelihood on exact
  intervals. Every data set starts with the same 8 intervals of 0.8 s (``HISTORY``), from which
  the simulation continues: the likelihood conditions on its first 8 intervals, and fixed ones
  carry no information about theta, so the conditional likelihood is the whole likelihood.
  (The censored feedback likelihood senses the rounded intervals, which ``simulate`` does not
  reproduce: it senses the exact ones.)

Writes per model (prefix ``feedback_`` for the feedback model) ``ranks.csv`` (truths and ranks
per simulation), ``chi_square.csv/.md``, ``rank_histograms.png`` (with the 99% band of a
uniform histogram), and ``summary.json`` for both. A full run interrupted part-way resumes
from ``<prefix>sbc.ckpt.npz`` (the fits done so far, per model, stamped with their code in
``<prefix>sbc.code.json`` and committed between sessions; removed when both models' SBC is
complete; ``wall_time_s`` then counts only the resumed part). ``--quick``: 2
simulations of 80 intervals per model with the shortest runs (a smoke run, no verdict).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pandas as pd
import scipy.stats
from _common import (
    SBC_RULE,
    drop_stale,
    figure,
    parse,
    save_figure,
    sbc_convergence_text,
    sbc_verdict,
    write_json,
    write_table,
)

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
HISTORY = [0.8] * 8  # feedback: fixed first intervals (the longest delay, 8 beats)


#: What each model's SBC tests, said beside its verdict: the feedback SBC uses the density
#: likelihood on exact intervals, not the censored one that every real-data fit uses.
LIKELIHOODS = {
    "constant": "censored likelihood on 1/128 s bins, as real-data fits use",
    "feedback": "density likelihood on exact intervals; the censored feedback likelihood that "
    "every real-data fit uses is NOT calibrated here",
}


def models() -> dict:
    """name -> (model, rate parameter names, sbc keyword arguments, file prefix)."""
    from cardiotone.models import ConstantRates, FeedbackRates

    return {
        "constant": (ConstantRates(), ("lam_sym", "lam_int", "lam_vag"), {}, ""),
        "feedback": (
            FeedbackRates(likelihood="density"),
            ("sym", "lam_int", "parasym"),
            {"resolution": None, "history": HISTORY},
            "feedback_",
        ),
    }


def priors(rates) -> dict:
    """The rate priors of this calibration (the same for drawing truths and for fitting)."""
    return {p: scipy.stats.loguniform(*RATE_PRIOR) for p in rates}


def _plot(res, out: Path, name: str, prefix: str) -> None:
    hist = res.histogram()
    expected = res.ranks.shape[0] / res.bins
    lo, hi = scipy.stats.binom.ppf([0.005, 0.995], res.ranks.shape[0], 1 / res.bins)
    fig, axes = figure(2, 3, size=(10.0, 5.5))
    for j, (ax, param) in enumerate(zip(axes.ravel(), res.names, strict=True)):
        ax.axhspan(lo, hi, color="0.85", label="99% band (uniform)")
        ax.bar(np.arange(res.bins), hist[j], width=0.9, color="tab:blue")
        ax.axhline(expected, color="k", lw=1)
        ax.set_title(param)
        ax.set_xlabel(f"rank bin (of {res.draws + 1} ranks)")
    axes[0, 0].legend(loc="lower left", fontsize=7)
    fig.suptitle(
        f"SBC of fit(), {name} model: {res.ranks.shape[0]} prior draws, N = {res.settings['n']}"
    )
    save_figure(fig, out, f"{prefix}rank_histograms")


def checkpoint_path(args, prefix: str) -> Path:
    """Where a model's full SBC keeps its fits so far. It is committed with its code stamp
    (``<prefix>sbc.code.json``) so that a run cut short by the end of a session resumes in the
    next; a checkpoint made by code whose src/ files this script uses have changed since is
    dropped (``_common.drop_stale``)."""
    return args.out / f"{prefix}sbc.ckpt.npz"


def stamp_path(args, prefix: str) -> Path:
    """The code stamp of the checkpoint at :func:`checkpoint_path`."""
    return args.out / f"{prefix}sbc.code.json"


def calibrate(name, model, rates, extra, prefix, args) -> dict:
    """One model's SBC: its tables and figure, and its summary entry."""
    from cardiotone.checks.sbc import sbc

    settings = QUICK if args.quick else FULL
    # an interrupted full run resumes from here; removed by main once every model's SBC is
    # complete, so that a later run recomputes with its own code
    ckpt = None if args.quick else checkpoint_path(args, prefix)
    if ckpt is not None:
        drop_stale(stamp_path(args, prefix), ckpt, script=__file__)
    t0 = time.perf_counter()
    res = sbc(
        model,
        priors=priors(rates),
        rng=SEED,
        progress=not args.quick,
        checkpoint=ckpt,
        **settings,
        **extra,
    )
    wall = time.perf_counter() - t0
    frame = pd.DataFrame(res.truths, columns=[f"true_{n}" for n in res.names])
    for j, param in enumerate(res.names):
        frame[f"rank_{param}"] = res.ranks[:, j]
    frame["converged"] = res.converged
    frame.to_csv(args.out / f"{prefix}ranks.csv", index=False)
    table = res.table().reset_index()
    table["p_bonferroni"] = np.minimum(1.0, table["p_value"] * len(res.names))
    write_table(
        table,
        args.out,
        f"{prefix}chi_square",
        f"{name} model: chi-square tests of uniform SBC ranks ({res.ranks.shape[0]} "
        f"simulations, {res.bins} bins, {res.draws} posterior draws each; seed {SEED}).",
    )
    conv = res.subset(res.converged)
    if conv.ranks.shape[0] >= 2 * res.bins:
        write_table(
            conv.table().reset_index(),
            args.out,
            f"{prefix}chi_square_converged",
            f"{name} model: the same tests on the {conv.ranks.shape[0]} converged fits only.",
        )
    else:  # too few converged fits to test: no table of an earlier run may stand for this one
        for ext in (".csv", ".md"):
            (args.out / f"{prefix}chi_square_converged{ext}").unlink(missing_ok=True)
    _plot(res, args.out, name, prefix)
    conv_p = conv.min_p() if conv.ranks.shape[0] >= 2 * res.bins else None
    verdict = sbc_verdict(res.min_p(), res.unconverged, conv_p)
    print(table.to_string(index=False))
    print(
        f"{name}: min Bonferroni p = {res.min_p():.3g}; {res.unconverged} unconverged; {wall:.0f} s"
    )
    return {
        "verdict": "cannot be decided" if args.quick else verdict,
        "quick": args.quick,
        "rule": SBC_RULE,
        "likelihood": LIKELIHOODS[name],
        "min_p_bonferroni": res.min_p(),
        "p_values": dict(zip(table["parameter"], table["p_value"], strict=True)),
        "unconverged_fits": res.unconverged,
        "min_p_bonferroni_converged_only": conv_p,
        "settings": res.settings | {"seed": SEED, "rate_prior_loguniform": list(RATE_PRIOR)},
        "wall_time_s": wall,
    }


def main(argv=None) -> int:
    args = parse(STEM, __doc__.splitlines()[0], argv)
    results = {name: calibrate(name, *spec, args) for name, spec in models().items()}
    verdicts = {r["verdict"] for r in results.values()}
    if len(verdicts) > 1:
        verdicts = {"does not hold" if "does not hold" in verdicts else "cannot be decided"}
    write_json(
        args.out / "summary.json",
        {
            "claim": "fit() is calibrated: SBC ranks are uniform (chi-square, Bonferroni)",
            "verdict": verdicts.pop(),
            "models": results,
            "text": "; ".join(sbc_convergence_text(k, v) for k, v in results.items()),
        },
    )
    for *_, prefix in models().values():
        checkpoint_path(args, prefix).unlink(missing_ok=True)
        stamp_path(args, prefix).unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
