"""Fractal measures: R/S Hurst plus DFA alpha_1 and alpha_2 on one 100 000-beat series, ours
(cardiotone.checks.fractal, vectorised numpy) against nolds with the same window sizes in the
same run; and the posterior-predictive statistics of 500 series of 1000 beats (ours only).

The series is exact fGn (H = 0.8, Davies-Harte) scaled to RR units, 0.8 s + 50 ms * X. Quick
mode uses 10 000 beats and 50 predictive series.
"""

from __future__ import annotations

import numpy as np
from _harness import Figure, best_time, compare_times

N_LONG = 100_000
N_PPC, LEN_PPC = 500, 1000


def _ours(x):
    from cardiotone.checks.fractal import dfa_alpha1, dfa_alpha2, hurst_rs

    return hurst_rs(x), dfa_alpha1(x), dfa_alpha2(x)


def _nolds(x, windows, scales1, scales2):
    return (_nolds_rs(x, windows), *_nolds_dfa(x, scales1, scales2))


def _fractal_figures(quick: bool) -> list[Figure]:
    """R/S and DFA against nolds, each side timed alike (warm-up, then best of 2: nolds takes
    ~15 s for all three at 100 000 beats); R/S and DFA also apart, since the combined ratio
    is nearly all DFA's."""
    from cardiotone.fgn import fgn

    n = 10_000 if quick else N_LONG
    x = 0.8 + 0.05 * fgn(n, 0.8, rng=20261214)
    ours = _ours(x)
    sizes = (ours[0].windows, ours[1].scales, ours[2].scales)
    ref = _nolds(x, *sizes)
    diff = max(abs(float(o) - r) for o, r in zip(ours, ref, strict=True))
    ours_s, nolds_s = compare_times(lambda: _ours(x), lambda: _nolds(x, *sizes), repeat=2)
    rs_ours, rs_nolds = compare_times(lambda: _ours_rs(x), lambda: _nolds_rs(x, sizes[0]), repeat=2)
    dfa_ours, dfa_nolds = compare_times(
        lambda: _ours_dfa(x), lambda: _nolds_dfa(x, *sizes[1:]), repeat=2
    )
    same = "(same windows, fit=poly)"
    return [
        Figure(
            name=f"R/S + DFA alpha1 + alpha2, {n:,} beats",
            ours_s=ours_s,
            baseline=f"nolds {same}",
            baseline_s=nolds_s,
            target=">= 10x faster than nolds",
            passed=nolds_s / ours_s >= 10,
            note=f"max |ours - nolds| = {diff:.1e}; H = {float(ours[0]):.4f}, alpha1 = "
            f"{float(ours[1]):.4f}, alpha2 = {float(ours[2]):.4f}; the ratio is nearly all "
            f"DFA's (next two rows); both sides warm-up + best of 2",
        ),
        Figure(
            name=f"R/S Hurst alone, {n:,} beats",
            ours_s=rs_ours,
            baseline=f"nolds {same}",
            baseline_s=rs_nolds,
            target="none (nolds' R/S is already numpy per window)",
            passed=None,
            note="both sides warm-up + best of 2",
        ),
        Figure(
            name=f"DFA alpha1 + alpha2 alone, {n:,} beats",
            ours_s=dfa_ours,
            baseline=f"nolds {same}",
            baseline_s=dfa_nolds,
            target="none",
            passed=None,
            note="both sides warm-up + best of 2",
        ),
    ]


def _ours_rs(x):
    from cardiotone.checks.fractal import hurst_rs

    return hurst_rs(x)


def _nolds_rs(x, windows):
    import nolds

    return nolds.hurst_rs(x, nvals=windows, fit="poly", corrected=False)


def _ours_dfa(x):
    from cardiotone.checks.fractal import dfa_alpha1, dfa_alpha2

    return dfa_alpha1(x), dfa_alpha2(x)


def _nolds_dfa(x, scales1, scales2):
    import nolds

    return (
        nolds.dfa(x, nvals=scales1, overlap=False, fit_exp="poly"),
        nolds.dfa(x, nvals=scales2, overlap=False, fit_exp="poly"),
    )


def _ppc_figure(quick: bool) -> Figure:
    from types import SimpleNamespace

    import arviz as az

    from cardiotone.checks.ppc import PPC_STATISTICS, posterior_predictive, ppc_statistics
    from cardiotone.models import ConstantRates

    rows = 50 if quick else N_PPC
    model = ConstantRates()
    theta = np.array([5.0, 5.481, 2.159, 0.55, 0.63, 0.72])
    data = model.simulate(theta, LEN_PPC, rng=1, resolution=1 / 128)
    draws = theta * (1 + 0.01 * np.random.default_rng(2).standard_normal((rows, theta.size)))
    post = {p: draws[None, :, j] for j, p in enumerate(model.param_names)}

    def run():
        fit = SimpleNamespace(model=model, data=data, posterior=az.from_dict({"posterior": post}))
        posterior_predictive(fit, draws=rows, rng=3)
        return ppc_statistics(fit)

    ours_s = best_time(run, repeat=3)
    limit = 0.5 if quick else 5.0
    return Figure(
        name=f"PPC: {rows} predictive series x {LEN_PPC} beats, simulate + all statistics",
        ours_s=ours_s,
        baseline=None,
        baseline_s=None,
        target=f"<= {limit:g} s" + (" (quick: 1/10 of the series)" if quick else ""),
        passed=ours_s <= limit,
        note=f"constant model (Case I); statistics {', '.join(PPC_STATISTICS)}",
    )


def figures(quick: bool) -> list[Figure]:
    """The fractal-measure speed against nolds, and the PPC-statistics time."""
    return [*_fractal_figures(quick), _ppc_figure(quick)]
