"""The race with history and the IG-AR standard: per-interval likelihoods and fits.

- HistoryRates(order=2, thresholds="fixed"), censored: one log-likelihood call for 1e5 intervals
  x 64 theta rows through the compiled kernel, against the direct numpy route (the ``_eq16``
  kernels on the shifted bin edges) in the same run, both best of 3 after a warm-up. Target
  <= 150 ms.
- HistoryRates(order=2, thresholds="inverse_gaussian"), 1000 intervals x 64 rows: the compiled
  kernel (``history_ig``) against the numpy route (the ``thresholds`` kernels on the shifted
  edges), censored (target <= 10 ms) and density at kappa ~ 1e3 (every channel in the tilting
  closed form), and censored at kappa ~ 1 (channels with z = 2 mu^2 Lam / kappa >= 1 go to the
  2 x 64-node Gauss-Legendre quadrature; no target). The note gives the CPU time of one call
  beside the wall time (on a shared machine the two differ by the load).
- InverseGaussianAR(order=9), censored, 1000 x 64 (no target; the numpy route).
- HistoryRates(order=2, thresholds="gaussian"), 1000 x 64: the compiled kernel
  (``history_gauss``) against the numpy route, censored and density (no target).
- Converged fits of nsr001's first 1000 intervals: HistoryRates(order=2) with fixed and with
  Gaussian thresholds and the default HistoryRates() (order 8, Gaussian; targets <= 30 s) and
  IG-AR(9), package defaults; and HistoryRates(order=2)
  on the whole record (target <= 10 min).

``quick``: 1e4 intervals, fits of 300 intervals with 2 ensembles (a smoke run; no targets).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from _harness import Figure, best_time


def _rows(model, data, n: int, rng) -> np.ndarray:
    """n admissible rows near a fitted-looking point (rates, thresholds below the data)."""
    lo = float(np.min(data.rr))
    base = np.array([1.0, 17.0, 47.0, lo - 0.12, lo - 0.09, lo - 0.07, 0.65, 0.28])
    rows = np.tile(base, (n, 1)) * rng.uniform(0.95, 1.05, (n, base.size))
    rows[:, 3:6] = np.sort(rows[:, 3:6], axis=1)
    return rows


def _fit(model, data, quick: bool):
    import cardiotone

    options = {"rng": 1, "progress": False}
    if quick:
        options |= {"chains": 2, "max_steps": 600}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        f = cardiotone.fit(model, data, **options)
    wall = time.perf_counter() - t0
    c = f.convergence
    note = (
        f"N = {len(data)}; {'converged' if c.converged else 'NOT converged'}; {c.chains} x "
        f"{c.nwalkers} walkers x {c.n_steps} steps; min bulk ESS {min(c.ess_bulk.values()):.0f}"
    )
    return wall, c.converged, note


def _ig_thetas(rows, kappa, rng):
    """lam around (5, 1.5, 10) /s, T = (0.45, 0.6, 0.8) s, a = (0.3, 0.1), kappa scaled."""
    th = np.empty((rows, 11))
    th[:, :3] = np.array([5.0, 1.5, 10.0]) * rng.uniform(0.5, 1.5, (rows, 3))
    th[:, 3:6] = [0.45, 0.6, 0.8]
    th[:, 6:8] = [0.3, 0.1]
    th[:, 8:] = kappa * rng.uniform(0.5, 1.5, (rows, 3))
    return th


def _ig_figures(data, rows: int, rng) -> list[Figure]:
    from cardiotone.models import HistoryRates

    figs = []
    for kappa, lik in ((1e3, "censored"), (1e3, "density"), (1.0, "censored")):
        m = HistoryRates(order=2, thresholds="inverse_gaussian", likelihood=lik).bind(data)
        th = _ig_thetas(rows, kappa, rng)
        fast_ll = m.log_likelihood(th, data, pointwise=True)  # compiles / loads the cache
        direct_ll = m.log_likelihood(th, data, pointwise=True, method="direct")
        fast = best_time(lambda m=m, th=th: m.log_likelihood(th, data), repeat=3)
        direct = best_time(lambda m=m, th=th: m.log_likelihood(th, data, method="direct"), repeat=3)
        t0 = time.process_time()
        m.log_likelihood(th, data)
        cpu = time.process_time() - t0
        fin = np.isfinite(direct_ll) & (direct_ll != 0)
        gap = np.abs(fast_ll[fin] - direct_ll[fin])
        targeted = kappa > 10 and lik == "censored"
        figs.append(
            Figure(
                f"HistoryRates(2, IG) {lik} log-lik, kappa ~ {kappa:g}, "
                f"{m._prepare(data).r.size} intervals x {rows} rows",
                fast,
                "numpy thresholds kernels on the shifted edges",
                direct,
                "<= 10 ms" if targeted else "-",
                fast <= 0.01 if targeted else None,
                f"max difference {gap.max():.1e} (rel. {np.max(gap / np.abs(direct_ll[fin])):.1e});"
                f" CPU time of one call {cpu * 1e3:.1f} ms; best of 3 after a warm-up, both sides",
            )
        )
    return figs


def _gauss_figures(data, rows: int, rng) -> list[Figure]:
    """HistoryRates(2, gaussian): the compiled kernel against the numpy route, both
    likelihoods, rows near a fitted-looking point (Lam ~ 75 /s, jitter ~ 11 ms)."""
    from cardiotone.models import HistoryRates

    th = np.tile([0.1, 38.0, 37.0, 0.61, 0.70, 0.71, 1.0, -0.08, 0.011], (rows, 1))
    th *= rng.uniform(0.95, 1.05, th.shape)
    th[:, 3:6] = np.sort(th[:, 3:6], axis=1)
    figs = []
    for lik in ("censored", "density"):
        m = HistoryRates(order=2, thresholds="gaussian", likelihood=lik).bind(data)
        fast_ll = m.log_likelihood(th, data, pointwise=True)  # compiles / loads the cache
        direct_ll = m.log_likelihood(th, data, pointwise=True, method="direct")
        fast = best_time(lambda m=m: m.log_likelihood(th, data), repeat=3)
        direct = best_time(lambda m=m: m.log_likelihood(th, data, method="direct"), repeat=3)
        fin = np.isfinite(direct_ll) & (direct_ll != 0)
        rel = np.max(np.abs(fast_ll[fin] - direct_ll[fin]) / np.abs(direct_ll[fin]))
        figs.append(
            Figure(
                f"HistoryRates(2, gaussian) {lik} log-lik, {m._prepare(data).r.size} intervals "
                f"x {rows} rows",
                fast,
                "numpy thresholds kernels (kind gaussian) on the shifted edges",
                direct,
                "-",
                None,
                f"max rel. difference {rel:.1e}; best of 3 after a warm-up, both sides",
            )
        )
    return figs


def figures(quick: bool) -> list[Figure]:
    import cardiotone
    from cardiotone.models import HistoryRates, InverseGaussianAR

    rng = np.random.default_rng(1)
    rec = cardiotone.load_record("nsr001", download=False)
    n_big = 10_000 if quick else 100_000
    big = rec.window(0, beats=n_big)
    model = HistoryRates(order=2, thresholds="fixed").bind(big)
    rows = _rows(model, big, 64, rng)
    assert np.isfinite(model.log_likelihood(rows, big)).all()
    ours = best_time(lambda: model.log_likelihood(rows, big), repeat=3)
    direct = best_time(lambda: model.log_likelihood(rows, big, method="direct"), repeat=3)
    figs = [
        Figure(
            name=f"HistoryRates(2) censored log-lik, {n_big:.0e} intervals x 64 rows",
            ours_s=ours,
            baseline="direct numpy route (_eq16 kernels, shifted edges)",
            baseline_s=direct,
            target="<= 150 ms" if not quick else "smoke run",
            passed=ours <= 0.150 if not quick else None,
            note="compiled region-lookup kernel (numba); best of 3 after a warm-up, both sides",
        )
    ]
    win = rec.window(0, beats=1000)
    figs += _ig_figures(win, 16 if quick else 64, rng)
    figs += _gauss_figures(win, 16 if quick else 64, rng)
    igar = InverseGaussianAR(order=9)
    theta = np.tile(np.r_[0.03, 0.65, 0.25, np.zeros(7), 1000.0], (64, 1))
    theta[:, 1] *= rng.uniform(0.98, 1.0, 64)
    igar.log_likelihood(theta, win)
    figs.append(
        Figure(
            name="InverseGaussianAR(9) censored log-lik, 1000 intervals x 64 rows",
            ours_s=best_time(lambda: igar.log_likelihood(theta, win), repeat=3),
            baseline=None,
            baseline_s=None,
            target="-",
            passed=None,
            note="numpy route (log-space IG CDF and survival function at both bin edges)",
        )
    )
    data = win.window(0, beats=300) if quick else win
    for label, m, target in (
        ("HistoryRates(2)", HistoryRates(order=2, thresholds="fixed"), 30.0),
        ("HistoryRates(2, gaussian)", HistoryRates(order=2, thresholds="gaussian"), 30.0),
        ("HistoryRates() (order 8, gaussian)", HistoryRates(), 30.0),
        ("InverseGaussianAR(9)", InverseGaussianAR(order=9), None),
    ):
        wall, ok, note = _fit(m, data, quick)
        figs.append(
            Figure(
                name=f"fit {label} on nsr001 first {len(data)} to convergence",
                ours_s=wall,
                baseline=None,
                baseline_s=None,
                target="smoke run" if quick or target is None else f"<= {target:.0f} s",
                passed=None if quick or target is None else (wall <= target and ok),
                note=note,
            )
        )
    if not quick:
        wall, ok, note = _fit(HistoryRates(order=2, thresholds="fixed"), rec, quick)
        figs.append(
            Figure(
                name="fit HistoryRates(2) on the whole nsr001 to convergence",
                ours_s=wall,
                baseline=None,
                baseline_s=None,
                target="<= 10 min",
                passed=wall <= 600 and ok,
                note=note,
            )
        )
    return figs
