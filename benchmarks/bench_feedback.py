"""Case III (FeedbackRates) figures.

- Log-likelihood of 100 000 intervals (nsr001, 128 Hz annotations) for 64 theta rows, delays in
  beats: the grouped sufficient-statistics path against the per-(RR, sensed pair) evaluation of
  Eq. 16 (``method="direct"``) in the same run; censored and density. Target <= 50 ms.
- The same with delays in seconds (exact piecewise time rescaling; 10 000 intervals, no target),
  and with inverse-Gaussian thresholds (piecewise convolution; 1000 intervals, no target).
- Simulation of 500 draws x 1000 beats, delays in beats, against a plain per-beat Python loop
  doing the same work (500 draws x 1000 beats), both timed alike (warm-up, best of 2); delays
  in seconds (a different algorithm, with no plain-loop twin here) against its target only.
  Target <= 2 s.
- A fit of the first 1000 intervals of nsr001 to convergence (cardiotone.fit). Target <= 60 s.
Quick mode uses 10x smaller sizes and skips the fit.
"""

from __future__ import annotations

import math
import os
import random
import time

import numpy as np
from _harness import Figure, best_time, compare_times

TH = np.array([5.0, 1.5, 10.0, 0.45, 0.6, 0.8])


def _data(n):
    from cardiotone import load_record

    os.environ.setdefault(
        "CARDIOTONE_DATA",
        os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "physionet"),
    )
    return load_record("nsr001", download=False).window(0, beats=n)


def _thetas(rows, rng):
    th = np.tile(TH, (rows, 1))
    th[:, :3] *= rng.uniform(0.5, 1.5, (rows, 3))
    return th


def _plain_loop(thetas, n, seed=1):
    """Each draw, one beat at a time, scalar Python (the baseline of the beats simulator)."""
    gen = random.Random(seed)
    ref = 93.0 / 0.16 / 1000.0
    for sym, lam_int, parasym, t1, t2, t3 in thetas.tolist():
        _one_draw(gen, n, ref, sym, lam_int, parasym, (t1, t2, t3))


def _one_draw(gen, n, ref, sym, lam_int, parasym, T):
    rr = [0.8] * 8
    for _ in range(n):
        s = 1.0 / (1.0 + (rr[-8] / ref) ** -7.0)
        v = 1.0 / (1.0 + (rr[-2] / ref) ** 7.0)
        lam = (sym * s, lam_int, parasym * v)
        waits = [gen.expovariate(x) if x > 0 else math.inf for x in lam]
        i = waits.index(min(waits))
        rr.append(waits[i] + T[i])
    return rr


def _untargeted(name: str, call, target: str, note: str) -> Figure:
    """A figure without a baseline or target: the best of two timed calls after the warm-up
    call (which builds the model's cached data structures)."""
    return Figure(name, best_time(call, repeat=2), None, None, target, None, note)


def figures(quick: bool) -> list[Figure]:
    from cardiotone.models import FeedbackRates

    rng = np.random.default_rng(0)
    n_ll = 10_000 if quick else 100_000
    data = _data(n_ll)
    th = _thetas(64, rng)
    figs = []
    for lik in ("censored", "density"):
        m = FeedbackRates(likelihood=lik)
        m.log_likelihood(th, data)  # builds the cached tables
        fast, direct = compare_times(
            lambda m=m: m.log_likelihood(th, data),
            lambda m=m: m.log_likelihood(th, data, method="direct"),
            repeat=3,
        )
        groups = m._prepare(data).groups.n_groups
        figs.append(
            Figure(
                f"feedback log-lik {lik}, beats (8, 2), {len(data)} intervals x 64 theta",
                fast,
                "per-(RR, sensed pair) Eq. 16",
                direct,
                "<= 50 ms",
                fast <= 0.05,
                f"{groups} distinct sensed pairs",
            )
        )
    ms = FeedbackRates("seconds", fixed={"tau_sym": 6.0, "tau_vag": 1.5})
    small = data.window(0, beats=1000 if quick else 10_000)
    figs.append(
        _untargeted(
            f"feedback log-lik censored, seconds (6 s, 1.5 s), {len(small)} intervals x 64",
            lambda: ms.log_likelihood(th, small),
            "none (exact piecewise rescaling)",
            f"{ms._prepare(small).starts.shape[1]} pieces max per interval",
        )
    )
    mig = FeedbackRates("seconds", "inverse_gaussian", fixed={"tau_sym": 6.0, "tau_vag": 1.5})
    th_ig = np.column_stack([th, np.exp(rng.uniform(np.log(1.0), np.log(1000.0), (64, 3)))])
    ig_data = data.window(0, beats=100 if quick else 1000)
    figs.append(
        _untargeted(
            f"feedback log-lik censored, seconds, IG thresholds, {len(ig_data)} intervals x 64",
            lambda: mig.log_likelihood(th_ig, ig_data),
            "none (exact piecewise convolution)",
            "kappa log-uniform on [1, 1000]; tilting closed form or quadrature per piece",
        )
    )
    draws, beats = (50, 1000) if quick else (500, 1000)
    thd = _thetas(draws, rng)
    mb = FeedbackRates("beats")
    t_sim, t_base = compare_times(
        lambda: mb.simulate_array(thd, beats, rng=1), lambda: _plain_loop(thd, beats), repeat=2
    )
    figs.append(
        Figure(
            f"feedback simulate beats: {draws} draws x {beats} beats",
            t_sim,
            f"plain Python loop, same {draws} draws x {beats} beats",
            t_base,
            "<= 2 s",
            t_sim <= 2.0,
            f"per draw-beat {t_sim / (draws * beats) * 1e6:.2f} us vs "
            f"{t_base / (draws * beats) * 1e6:.2f} us; both warm-up + best of 2",
        )
    )
    ms6 = FeedbackRates("seconds", fixed={"tau_sym": 6.0, "tau_vag": 1.5})
    t_sec = best_time(lambda: ms6.simulate_array(thd, beats, rng=1), repeat=2)
    figs.append(
        Figure(
            f"feedback simulate seconds (6 s, 1.5 s): {draws} draws x {beats} beats",
            t_sec,
            None,
            None,
            "<= 2 s",
            t_sec <= 2.0,
            "no baseline: the beats loop is a different algorithm (delays in seconds look back "
            "over a variable number of beats)",
        )
    )
    if not quick:
        import warnings

        from cardiotone.inference import fit

        d1000 = data.window(0, beats=1000)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = fit(FeedbackRates(), d1000, rng=1, progress=False)
        t_fit = time.perf_counter() - t0
        c = f.convergence
        figs.append(
            Figure(
                "feedback fit, nsr001 first 1000 intervals, to convergence",
                t_fit,
                None,
                None,
                "<= 60 s",
                t_fit <= 60.0 and c.converged,
                f"converged={c.converged}, {c.n_steps} steps, ESS/s {c.ess_per_s:.1f}",
            )
        )
    return figs
