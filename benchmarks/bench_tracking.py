"""Tone trajectories (:func:`cardiotone.track`) through the whole of nsr001.

- ``track`` with the defaults (``HistoryRates()``, order 8 with jittered thresholds, tracked
  lam_int and jitter on a 40 x 40 grid, phi and sigma by empirical Bayes on 4000 intervals)
  over the whole cleaned record (~1.06e5 intervals): target <= 10 min on 2 cores. Peak memory
  (RSS growth of this process) and the segment-KS share go in the note.
- Baseline in the same run: one ConstantRates fit of the same record (package defaults).

``quick``: the first 5000 intervals, grid 16, against a constant fit of the same.
"""

from __future__ import annotations

import resource
import time
import warnings

from _harness import Figure


def figures(quick: bool) -> list[Figure]:
    import cardiotone
    from cardiotone.models import ConstantRates

    rec = cardiotone.load_record("nsr001", download=False)
    data = rec.window(0, beats=5000) if quick else rec
    settings = {"grid": 16, "fit_beats": 1000} if quick else {}
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    tr = cardiotone.track(data, rng=1, progress=False, **settings)
    wall = time.perf_counter() - t0
    peak = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    ks = tr.segment_ks(1000)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        f = cardiotone.fit(ConstantRates(), data, rng=1, progress=False)
    base = time.perf_counter() - t0
    return [
        Figure(
            name=f"track() nsr001, {len(data)} intervals ({tr.meta['model_description']}, "
            f"{' x '.join(tr.meta['tracked'])})",
            ours_s=wall,
            baseline="one ConstantRates fit of the same data",
            baseline_s=base,
            target="<= 600 s" if not quick else "smoke run",
            passed=wall <= 600 if not quick else None,
            note=(
                f"peak RSS growth {peak:.0f} MiB; segment-KS share {ks.inside.mean():.2f} of "
                f"{len(ks)} segments of 1000; constant fit "
                f"{'converged' if f.convergence.converged else 'NOT converged'}"
            ),
        )
    ]
