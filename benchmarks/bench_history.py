"""HistoryRates (race with history) figures.

- Log-likelihood of 1000 intervals (nsr001, 128 Hz annotations) for 64 theta rows with
  inverse-Gaussian thresholds (no rate feedback): the compiled kernel (``history_ig``) against
  the numpy route (``method="direct"``, the ``thresholds`` kernels on the shifted edges) in the
  same run; censored and density. Target <= 10 ms (censored). Rows with kappa ~ 1e3 (every
  channel in the tilting closed form) and, untargeted, kappa ~ 1 (channels with
  z = 2 mu^2 Lam / kappa >= 1 go to the 2 x 64-node Gauss-Legendre quadrature).
The note gives the CPU time of one compiled call beside the wall times (on a shared machine
the two differ by the load). Quick mode uses 16 theta rows.
"""

from __future__ import annotations

import os
import time

import numpy as np
from _harness import Figure, best_time


def _data(n):
    from cardiotone import load_record

    os.environ.setdefault(
        "CARDIOTONE_DATA",
        os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "physionet"),
    )
    return load_record("nsr001", download=False).window(0, beats=n)


def _thetas(rows, kappa, rng):
    """lam around (5, 1.5, 10) /s, T = (0.45, 0.6, 0.8) s, a = (0.3, 0.1), kappa scaled."""
    th = np.empty((rows, 11))
    th[:, :3] = np.array([5.0, 1.5, 10.0]) * rng.uniform(0.5, 1.5, (rows, 3))
    th[:, 3:6] = [0.45, 0.6, 0.8]
    th[:, 6:8] = [0.3, 0.1]
    th[:, 8:] = kappa * rng.uniform(0.5, 1.5, (rows, 3))
    return th


def figures(quick: bool) -> list[Figure]:
    from cardiotone.models import HistoryRates

    rng = np.random.default_rng(0)
    data = _data(1002)
    rows = 16 if quick else 64
    figs = []
    for kappa, lik in ((1e3, "censored"), (1e3, "density"), (1.0, "censored")):
        m = HistoryRates(order=2, thresholds="inverse_gaussian", likelihood=lik).bind(data)
        th = _thetas(rows, kappa, rng)
        fast_ll = m.log_likelihood(th, data, pointwise=True)  # compiles / loads the cache
        direct_ll = m.log_likelihood(th, data, pointwise=True, method="direct")
        fast = best_time(lambda m=m, th=th: m.log_likelihood(th, data), repeat=5)
        direct = best_time(lambda m=m, th=th: m.log_likelihood(th, data, method="direct"), repeat=2)
        t0 = time.process_time()
        m.log_likelihood(th, data)
        cpu = time.process_time() - t0
        fin = np.isfinite(direct_ll) & (direct_ll != 0)
        gap = np.abs(fast_ll[fin] - direct_ll[fin])
        err = np.max(gap / np.abs(direct_ll[fin]))
        targeted = kappa > 10 and lik == "censored"
        figs.append(
            Figure(
                f"history IG log-lik {lik}, kappa ~ {kappa:g}, "
                f"{m._prepare(data).r.size} intervals x {rows} theta",
                fast,
                "numpy thresholds kernels on the shifted edges",
                direct,
                "<= 10 ms" if targeted else "none",
                fast <= 0.01 if targeted else None,
                f"max difference {gap.max():.1e} (rel. {err:.1e}); CPU time of one call "
                f"{cpu * 1e3:.1f} ms",
            )
        )
    return figs
