"""Fractal measures: R/S Hurst plus DFA alpha_1 and alpha_2 on one 100 000-beat series, ours
(cardiotone.checks.fractal, vectorised numpy) against nolds with the same window sizes in the
same run; and the posterior-predictive statistics of 500 series of 1000 beats (ours only).

The series is exact fGn (H = 0.8, Davies-Harte) scaled to RR units, 0.8 s + 50 ms * X. Quick
mode uses 10 000 beats and 50 predictive series.
"""

from __future__ import annotations

import time

import numpy as np
from _harness import Figure, best_time

N_LONG = 100_000
N_PPC, LEN_PPC = 500, 1000


def _ours(x):
    from cardiotone.checks.fractal import dfa_alpha1, dfa_alpha2, hurst_rs

    return hurst_rs(x), dfa_alpha1(x), dfa_alpha2(x)


def _nolds(x, windows, scales1, scales2):
    import nolds

    return (
        nolds.hurst_rs(x, nvals=windows, fit="poly", corrected=False),
        nolds.dfa(x, nvals=scales1, overlap=False, fit_exp="poly"),
        nolds.dfa(x, nvals=scales2, overlap=False, fit_exp="poly"),
    )


def _fractal_figure(quick: bool) -> Figure:
    from cardiotone.fgn import fgn

    n = 10_000 if quick else N_LONG
    x = 0.8 + 0.05 * fgn(n, 0.8, rng=20261214)
    ours = _ours(x)
    ours_s = best_time(lambda: _ours(x), repeat=5)
    sizes = (ours[0].windows, ours[1].scales, ours[2].scales)
    t0 = time.perf_counter()
    ref = _nolds(x, *sizes)
    nolds_s = time.perf_counter() - t0  # one call: nolds takes ~15 s at 100 000 beats
    rs_ours = best_time(lambda: _ours_rs(x), repeat=5)
    rs_nolds = best_time(lambda: _nolds_rs(x, sizes[0]), repeat=5)
    diff = max(abs(float(o) - r) for o, r in zip(ours, ref, strict=True))
    return Figure(
        name=f"R/S + DFA alpha1 + alpha2, {n:,} beats",
        ours_s=ours_s,
        baseline="nolds (same windows, fit=poly)",
        baseline_s=nolds_s,
        target=">= 10x faster than nolds",
        passed=nolds_s / ours_s >= 10,
        note=f"max |ours - nolds| = {diff:.1e}; H = {float(ours[0]):.4f}, alpha1 = "
        f"{float(ours[1]):.4f}, alpha2 = {float(ours[2]):.4f}; R/S alone {rs_ours * 1e3:.1f} ms "
        f"vs nolds {rs_nolds * 1e3:.1f} ms (nolds' R/S is already numpy per window)",
    )


def _ours_rs(x):
    from cardiotone.checks.fractal import hurst_rs

    return hurst_rs(x)


def _nolds_rs(x, windows):
    import nolds

    return nolds.hurst_rs(x, nvals=windows, fit="poly", corrected=False)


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
    return [_fractal_figure(quick), _ppc_figure(quick)]
