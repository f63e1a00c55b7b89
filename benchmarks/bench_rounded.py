"""The exact likelihood of rounded beat times (ConstantRates(likelihood="rounded"), fixed and
inverse-Gaussian thresholds; HistoryRates(likelihood="rounded"), the default order-8 jittered
race) on nsr001's first 1000 intervals x 64 theta rows, against the censored likelihood of the
same rows in the same run, and the compiled forward recursion against its numpy twin. The
constant models' rounded cost is one set of Toeplitz transitions per distinct RR value
(2 cells - 1 fine bins, shared between neighbouring values) plus the forward recursion over
the 1000 intervals (cells^2 per row and interval, cells where the transition has rank one);
the race with history has a law of its own for every interval, so its 2 cells - 1 fine bins
are evaluated for each.

``quick`` uses 8 rows (a smoke run).
"""

from __future__ import annotations

from functools import partial

import numpy as np
from _harness import Figure, best_time, compare_times

THETA0 = np.array([1.2, 1.6, 0.6, 0.50, 0.64, 0.80])


def _rows(m: int, t_min: float, kind: str) -> np.ndarray:
    rng = np.random.default_rng(2026)
    th = THETA0 * np.exp(rng.normal(0.0, 0.1, size=(m, 6)))
    th[:, 3] = np.minimum(th[:, 3], t_min - 1e-3)
    th[:, 4] = np.maximum(th[:, 4], th[:, 3] + 0.05)
    th[:, 5] = np.maximum(th[:, 5], th[:, 4] + 0.05)
    if kind == "inverse_gaussian":
        th = np.hstack([th, rng.uniform(50.0, 400.0, size=(m, 3))])
    return th


def figures(quick: bool) -> list[Figure]:
    import cardiotone
    from cardiotone.models import ConstantRates, _rounded
    from cardiotone.models.constant import _prepare

    data = cardiotone.load_record("nsr001", download=False).window(0, beats=1000)
    m = 8 if quick else 64
    figs = []
    for kind in ("fixed", "inverse_gaussian"):
        th = _rows(m, float(data.rr.min()), kind)
        rounded = ConstantRates(kind, likelihood="rounded")
        censored = ConstantRates(kind, likelihood="censored")
        rounded.log_likelihood(th, data)  # compiles the kernel, caches the data
        t_r = best_time(partial(rounded.log_likelihood, th, data), repeat=3 if quick else 5)
        t_c = best_time(partial(censored.log_likelihood, th, data), repeat=5, number=5)
        gap = rounded.log_likelihood(th, data) - censored.log_likelihood(th, data)
        figs.append(
            Figure(
                name=f"loglik {kind}/rounded, nsr001 first 1000 intervals x {m} theta rows",
                ours_s=t_r,
                baseline=f"{kind}/censored, same rows",
                baseline_s=t_c,
                target="-",
                passed=None,
                note=f"{rounded.cells} cells per sample; rounded - censored log-lik: median "
                f"{np.median(gap):.2f}, range {gap.min():.2f} to {gap.max():.2f} nat",
            )
        )
    figs.append(_history(data, m, quick))
    # the forward recursion alone: compiled against the numpy twin
    th = _rows(m, float(data.rr.min()), "fixed")
    prep = _prepare(data)
    model = ConstantRates(likelihood="rounded")

    def lbp(lo, hi):
        from cardiotone.models import _eq16

        return _eq16.log_bin_prob(lo.ravel(), hi.ravel(), th[:, None, :3], th[:, None, 3:6])

    T, scale = _rounded.transitions(
        lambda lo, hi: lbp(lo, hi).reshape(m, *lo.shape), prep.values, data.resolution,
        cells=model.cells,
    )  # fmt: skip
    t_fast = best_time(lambda: _rounded.forward(T, scale, prep.inverse, prep.restart), repeat=5)
    t_np = best_time(lambda: _rounded.forward_numpy(T, scale, prep.inverse, prep.restart), repeat=2)
    diff = np.max(
        np.abs(
            _rounded.forward(T, scale, prep.inverse, prep.restart)
            - _rounded.forward_numpy(T, scale, prep.inverse, prep.restart)
        )
    )
    figs.append(
        Figure(
            name=f"rounded forward recursion, 1000 intervals x {m} rows, {model.cells} cells",
            ours_s=t_fast,
            baseline="numpy twin (einsum per interval)",
            baseline_s=t_np,
            target="-",
            passed=None,
            note=f"max |compiled - numpy| {diff:.1e}",
        )
    )
    return figs


def _history(data, m: int, quick: bool) -> Figure:
    """HistoryRates() rounded against censored on the same rows: nsr001's window-fit medians
    (analyses/10: jitter 9 ms, mean wait 7 ms) with 5% log-normal scatter on the rates,
    thresholds and jitter."""
    from cardiotone.models import HistoryRates

    rng = np.random.default_rng(2026)
    med = np.array([16.2, 122.2, 0.05, 0.5917, 0.6033, 1.274, 0.58, 0.517, -0.051, -0.121,
                    -0.107, 0.066, 0.061, -0.016, 0.009])  # fmt: skip
    th = np.tile(med, (m, 1))
    idx = [0, 1, 2, 3, 4, 5, 14]
    th[:, idx] *= np.exp(rng.normal(0.0, 0.05, size=(m, len(idx))))
    th[:, 3:6] = np.sort(th[:, 3:6], axis=1)
    rounded = HistoryRates(likelihood="rounded").bind(data)
    censored = HistoryRates().bind(data)
    rounded.log_likelihood(th, data), censored.log_likelihood(th, data)  # compile, cache
    t_r, t_c = compare_times(
        partial(rounded.log_likelihood, th, data),
        partial(censored.log_likelihood, th, data),
        repeat=2 if quick else 5,
    )
    gap = rounded.log_likelihood(th, data) - censored.log_likelihood(th, data)
    return Figure(
        name=f"loglik HistoryRates() rounded, nsr001 first 1000 intervals x {m} theta rows",
        ours_s=t_r,
        baseline="censored, same rows",
        baseline_s=t_c,
        target="-",
        passed=None,
        note=f"order 8, jittered thresholds, {rounded.cells} cells per sample "
        f"({2 * rounded.cells - 1} fine bins per interval); rounded - censored log-lik: median "
        f"{np.median(gap):.2f}, range {gap.min():.2f} to {gap.max():.2f} nat",
    )
