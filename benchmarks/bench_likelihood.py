"""Case I log-likelihood of the whole of nsr001 (~106k intervals at 128 Hz): fast paths against
direct per-interval evaluation, measured in the same run.

Fast paths (ConstantRates, ``method="auto"``): Eq. 16 through the sufficient statistics [26]
(one sort per data set, then a binary search per theta row), the censored likelihood and the
random-threshold likelihoods on the distinct RR values with their counts. The direct baseline
evaluates the same kernels once per interval (``method="direct"``). Preprocessing (sort,
distinct values) happens once per data object and is excluded: the first call pays it.
"""

from __future__ import annotations

import numpy as np
from _harness import Figure, best_time, compare_times

THETA0 = np.array([1.2, 1.6, 0.6, 0.50, 0.64, 0.80])


def _data(quick: bool):
    from cardiotone import load_record

    return load_record("nsr001", download=False)


def _rows(kind: str, m: int, t_min: float) -> np.ndarray:
    rng = np.random.default_rng(2026)
    th = THETA0 * np.exp(rng.normal(0.0, 0.1, size=(m, 6)))
    th[:, 3] = np.minimum(th[:, 3], t_min - 1e-3)
    th[:, 4] = np.maximum(th[:, 4], th[:, 3] + 0.05)
    th[:, 5] = np.maximum(th[:, 5], th[:, 4] + 0.05)
    if kind == "inverse_gaussian":
        th = np.hstack([th, rng.uniform(50.0, 400.0, size=(m, 3))])
    elif kind == "pareto":
        th = np.hstack([th, rng.uniform(4.0, 12.0, size=(m, 3))])
    return th


def _pair(kind, likelihood, data, m: int, target: float | None, repeat: int):
    from cardiotone.models import ConstantRates

    model = ConstantRates(kind, likelihood)
    th = _rows(kind, m, float(data.rr.min()))
    fast_val = model.log_likelihood(th, data)  # preprocessing (cached per data object)
    direct_val = model.log_likelihood(th, data, method="direct")
    rel = float(np.max(np.abs(fast_val - direct_val) / np.abs(direct_val)))
    fast, direct = compare_times(
        lambda: model.log_likelihood(th, data),
        lambda: model.log_likelihood(th, data, method="direct"),
        repeat=repeat,
    )
    ratio = direct / fast
    return Figure(
        name=f"loglik {kind}/{likelihood}, nsr001 (N={len(data)}), {m} theta rows",
        ours_s=fast,
        baseline="direct per interval",
        baseline_s=direct,
        target="-" if target is None else f">= {target:g}x faster than direct",
        passed=None if target is None else ratio >= target,
        note=f"{fast / m * 1e6:.2f} us per row; max rel. diff fast vs direct {rel:.1e}",
    )


def _single(kind: str, likelihood: str, data, target_s: float | None):
    from cardiotone.models import ConstantRates

    model = ConstantRates(kind, likelihood)
    th = _rows(kind, 1, float(data.rr.min()))[0]
    model.log_likelihood(th, data)
    t = best_time(lambda: model.log_likelihood(th, data), repeat=7, number=200)
    return Figure(
        name=f"loglik {kind}/{likelihood}, nsr001, one theta row (1-D)",
        ours_s=t,
        baseline=None,
        baseline_s=None,
        target="-" if target_s is None else f"<= {target_s * 1e6:g} us",
        passed=None if target_s is None else t <= target_s,
        note="a single call, all Python/numpy overhead included",
    )


def figures(quick: bool) -> list[Figure]:
    """Fast vs direct for each likelihood on nsr001 (see the module docstring)."""
    data = _data(quick)
    m = 8 if quick else 64
    rep = 2 if quick else 5
    figs = [
        _pair("fixed", "density", data, m, 1000.0, rep),
        _pair("fixed", "censored", data, m, 100.0, rep),
        _single("fixed", "density", data, 20e-6),
        _single("fixed", "censored", data, None),
    ]
    m_rand = 1 if quick else 2  # direct quadrature per interval is slow (~10 s per row)
    figs += [
        _pair("inverse_gaussian", "censored", data, m_rand, None, 1),  # both sides best of 1
        _pair("pareto", "censored", data, m_rand, None, 1),
    ]
    return figs
