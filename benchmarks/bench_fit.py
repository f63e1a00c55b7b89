"""A full Bayesian fit to convergence: the whole cleaned nsr001 (~106k intervals), ConstantRates
with fixed thresholds and the censored likelihood, :func:`cardiotone.fit` with its defaults
(4 ensembles x 32 walkers, DE moves, blocks until chain length > 50 tau, R-hat < 1.01 and bulk
ESS >= 400). Target: <= 30 s wall on the 2-core machine. The wall time is the whole fit() call:
mode search, sampling, diagnostics and the pointwise log-likelihood group (capped at 512 MiB).
The note carries the convergence figures and the smallest bulk ESS per second.

``quick`` fits the first 2000 intervals with 2 ensembles instead (a smoke run; no target).
"""

from __future__ import annotations

import time

from _harness import Figure

TARGET_S = 30.0


def figures(quick: bool) -> list[Figure]:
    import warnings

    import cardiotone
    from cardiotone.models import ConstantRates

    data = cardiotone.load_record("nsr001", download=False)
    options = {"rng": 1, "progress": False}
    if quick:
        data = data.window(0, beats=2000)
        options |= {"chains": 2, "max_steps": 3000}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", cardiotone.ConvergenceWarning)
        result = cardiotone.fit(ConstantRates(), data, **options)
    wall = time.perf_counter() - t0
    c = result.convergence
    note = (
        f"N = {len(data)}; {'converged' if c.converged else 'NOT converged'}; "
        f"{c.chains} x {c.nwalkers} walkers x {c.n_steps} steps, max tau "
        f"{max(c.tau.values()):.1f}, max R-hat {max(c.rhat.values()):.4f}, min bulk ESS "
        f"{min(c.ess_bulk.values()):.0f} ({min(c.ess_bulk.values()) / wall:.0f} ESS/s over the "
        f"whole call; sampling {c.wall_time_s:.1f} s)"
    )
    if caught:
        note += f"; warning: {caught[0].message}"
    name = "fit nsr001 " + ("first 2000 (quick)" if quick else "whole record") + " to convergence"
    return [
        Figure(
            name=name,
            ours_s=wall,
            baseline=None,
            baseline_s=None,
            target=f"<= {TARGET_S:.0f} s" if not quick else "smoke run",
            passed=(wall <= TARGET_S and c.converged) if not quick else None,
            note=note,
        )
    ]
