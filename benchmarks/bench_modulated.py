"""Case II (ModulatedRates) against Case I (ConstantRates) on nsr001's first 500 intervals,
measured in the same run: one censored log-likelihood call for 64 theta rows (the compiled
kernel of ``models._modulated_kernel`` against the direct per-row trigonometry), and a whole
:func:`cardiotone.fit` to convergence of each model with the package defaults (4 ensembles,
DE moves, 50 tau, R-hat < 1.01, bulk ESS >= 400) at three seeds. Target: the median
ModulatedRates fit within 6x the median ConstantRates fit.

``quick`` uses 200 intervals, 2 ensembles and at most 1000 steps (a smoke run; no target).
"""

from __future__ import annotations

import time

import numpy as np
from _harness import Figure, best_time

TARGET_RATIO = 6.0
SEEDS = (1, 2, 3)


def _rows(m: int) -> np.ndarray:
    rng = np.random.default_rng(2026)
    th = np.array([1.2, 1.6, 0.6, 0.50, 0.64, 0.80, 0.3, 1.0, 0.3, 2.0])
    th = np.tile(th, (m, 1))
    th[:, :6] *= np.exp(rng.normal(0.0, 0.05, (m, 6)))
    th[:, 3] = np.minimum(th[:, 3], 0.53)
    th[:, [6, 8]] = rng.uniform(0.0, 1.0, (m, 2))
    th[:, [7, 9]] = rng.uniform(0.0, 2 * np.pi, (m, 2))
    return th


def _fit(model, data, options):
    import warnings

    import cardiotone

    t0, cpu0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", cardiotone.ConvergenceWarning)
        result = cardiotone.fit(model, data, **options)
    wall = time.perf_counter() - t0
    c = result.convergence
    note = (
        f"CPU {time.process_time() - cpu0:.1f} s; "
        f"{'converged' if c.converged else 'NOT converged'}; {c.chains} x {c.nwalkers} walkers "
        f"x {c.n_steps} steps, max tau {max(c.tau.values()):.1f}, min bulk ESS "
        f"{min(c.ess_bulk.values()):.0f}"
    )
    if caught:
        note += f"; warning: {caught[0].message}"
    return wall, c.converged, note


def figures(quick: bool) -> list[Figure]:
    import cardiotone
    from cardiotone.models import ConstantRates, ModulatedRates

    n = 200 if quick else 500
    data = cardiotone.load_record("nsr001", download=False).window(0, beats=n)
    model = ModulatedRates(phase="polar")  # _rows are (amp, phase) pairs
    th = _rows(64)
    fast = model.log_likelihood(th, data)
    direct = model.log_likelihood(th, data, method="direct")
    rel = float(np.max(np.abs(fast - direct) / np.abs(direct)))
    t_fast = best_time(lambda: model.log_likelihood(th, data), repeat=3 if quick else 5)
    t_direct = best_time(lambda: model.log_likelihood(th, data, method="direct"), repeat=2)
    t_const = best_time(lambda: ConstantRates().log_likelihood(th[:, :6], data), number=10)
    figs = [
        Figure(
            name=f"modulated log-lik censored, nsr001 first {n}, 64 theta rows",
            ours_s=t_fast,
            baseline="direct trigonometry per row, node and interval",
            baseline_s=t_direct,
            target="-",
            passed=None,
            note=f"max rel. diff {rel:.1e}; ConstantRates censored, same rows: "
            f"{t_const * 1e3:.2f} ms ({t_fast / t_const:.1f}x)",
        )
    ]
    options = {"progress": False}
    if quick:
        options |= {"chains": 2, "max_steps": 1000}
    # the stopping step is sensitive to the chain's path (a last-digit change of the likelihood
    # moved it from 12 277 to 7951 steps at one seed), so the default form is timed at SEEDS
    # and judged by the medians; the polar form at the first seed only
    for phase in ("cartesian", "polar"):
        seeds = SEEDS[:1] if quick or phase == "polar" else SEEDS
        runs = []
        for seed in seeds:
            const = _fit(ConstantRates(), data, options | {"rng": seed})
            runs.append((const, _fit(ModulatedRates(phase=phase), data, options | {"rng": seed})))
        t_c = float(np.median([c[0] for c, _ in runs]))
        t_m = float(np.median([m[0] for _, m in runs]))
        ok = all(c[1] and m[1] for c, m in runs)
        ratio = t_m / t_c
        per_seed = "; ".join(
            f"seed {s}: {m[0]:.1f} s vs {c[0]:.1f} s ({m[0] / c[0]:.1f}x), modulated: {m[2]}; "
            f"constant: {c[2]}"
            for s, (c, m) in zip(seeds, runs, strict=True)
        )
        what = (
            f"median of seeds {', '.join(map(str, seeds))}"
            if len(seeds) > 1
            else f"seed {seeds[0]}"
        )
        figs.append(
            Figure(
                name=f"fit ModulatedRates (phase={phase}) vs ConstantRates, nsr001 first {n}, "
                f"to convergence ({what})",
                ours_s=t_m,
                baseline="ConstantRates fit, same data and settings",
                baseline_s=t_c,
                target=f"<= {TARGET_RATIO:g}x the ConstantRates fit" if not quick else "smoke",
                passed=(ratio <= TARGET_RATIO and ok) if not quick else None,
                note=f"{ratio:.1f}x; {per_seed}",
            )
        )
    return figs
