"""Beat detection: a 30-min 360 Hz two-lead record (mitdb 100) through the consensus against
XQRS alone on one lead in the same run (target <= 3 s), after a warm-up call that pays the
imports (NeuroKit2 takes seconds to import); quick mode uses 2 minutes.

The 24-h 128 Hz Holter-length figure of the issue is not measured here yet.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

from _harness import Figure


def figures(quick: bool) -> list[Figure]:
    from cardiotone import detect_beats
    from cardiotone.signals import detect
    from cardiotone.signals.formats import read_signal

    sig = read_signal(Path(os.environ["CARDIOTONE_DATA"]) / "mitdb" / "100")
    minutes = 2 if quick else 30
    detect_beats(replace(sig, data=sig.data[: int(20 * sig.fs)]))  # imports, caches: warm-up
    sig = replace(sig, data=sig.data[: int(minutes * 60 * sig.fs)])
    t0 = time.perf_counter()
    det = detect_beats(sig)
    ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    detect._xqrs(sig.data[:, 0], sig.fs)
    base = time.perf_counter() - t0
    return [
        Figure(
            name=f"detect_beats, {minutes} min 360 Hz 2 leads (mitdb 100)",
            ours_s=ours,
            baseline="XQRS alone, 1 lead",
            baseline_s=base,
            target="<= 3 s (30 min)",
            passed=None if quick else ours <= 3.0,
            note=f"{det.times.size} beats; {len(det.provenance['voters'])} voters",
        )
    ]
