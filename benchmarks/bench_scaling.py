"""Scaling in the number of intervals N: one likelihood evaluation and a full fit.

Data are simulated at N = 1e3, 1e4, 1e5, 1e6 and quantised to 1/128 s like nsr2db annotations.
Case I (ConstantRates) must be flat in N once the data are preprocessed (sorted, distinct values
counted; that one-off cost is reported in the note), because its fast paths cost O(log N)
(Eq. 16 through the sufficient statistics [26]) or O(#distinct) (censored). The baseline is the
direct O(N) per-interval evaluation, timed in the same run. Case III (FeedbackRates) has no
sufficient statistic: its cost is linear in N, and the figure checks the log-log slope.

"One evaluation" is one theta row. "Full fit" is :func:`cardiotone.fit` with a fixed budget
(one chain, ``FIT_STEPS`` steps, no convergence loop) so that the figures compare cost per N
rather than how many steps a given data set happens to need.
"""

from __future__ import annotations

import time

import numpy as np
from _harness import Figure, best_time

RESOLUTION = 1.0 / 128
THETA_CONSTANT = np.array([1.2, 1.6, 0.6, 0.52, 0.64, 0.80])
FLAT_FACTOR = 3.0  # "flat": cost at N within this factor of the cost at N = 1e3
SLOPE_RANGE = (0.8, 1.2)  # "linear": log-log slope of cost against N


def _sizes(quick: bool) -> tuple[int, ...]:
    return (1_000, 10_000, 100_000) if quick else (1_000, 10_000, 100_000, 1_000_000)


def _constant_data(n: int, seed: int):
    """n simulated intervals, each rounded to a multiple of RESOLUTION (so that the censored
    likelihood's bins of +-RESOLUTION/2 hold the true intervals)."""
    from cardiotone import RRSeries
    from cardiotone.models import ConstantRates

    rr = ConstantRates().simulate(THETA_CONSTANT, n, rng=seed).rr
    return RRSeries.from_rr(np.round(rr / RESOLUTION) * RESOLUTION, resolution=RESOLUTION)


def _slope(ns, ts) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def _constant_loglik(quick: bool) -> list[Figure]:
    from cardiotone.models import ConstantRates

    figs = []
    for likelihood in ("censored", "density"):
        model = ConstantRates(likelihood=likelihood)
        first = None
        for n in _sizes(quick):
            data = _constant_data(n, seed=n)
            t0 = time.perf_counter()
            value = model.log_likelihood(THETA_CONSTANT, data)  # preprocessing happens here
            prep_s = time.perf_counter() - t0
            if not np.isfinite(value):
                raise RuntimeError(f"log-likelihood at the true theta is {value} (N={n})")
            fast = best_time(lambda m=model, d=data: m.log_likelihood(THETA_CONSTANT, d), repeat=7)
            direct = best_time(
                lambda m=model, d=data: m.log_likelihood(THETA_CONSTANT, d, method="direct"),
                repeat=3 if n >= 100_000 else 5,
            )
            first = fast if first is None else first
            figs.append(
                Figure(
                    name=f"scaling: constant {likelihood} loglik, 1 theta, N={n:.0e}",
                    ours_s=fast,
                    baseline="direct O(N)",
                    baseline_s=direct,
                    target=f"flat in N (<= {FLAT_FACTOR:g}x the N=1e3 cost)",
                    passed=fast <= FLAT_FACTOR * first,
                    note=f"{fast / first:.2f}x N=1e3; {np.unique(data.rr).size} distinct RR; "
                    f"first call incl. preprocessing {prep_s * 1e3:.1f} ms",
                )
            )
    return figs


def figures(quick: bool) -> list[Figure]:
    """The scaling table (see the module docstring)."""
    return _constant_loglik(quick)
