"""Beat detection (issue targets: a 30-min 360 Hz two-lead record <= 3 s; a 24-h 128 Hz
Holter-length signal <= 2 min and <= 2 GB).

- mitdb 100, 30 min, both leads, through the consensus, against wfdb's stock XQRS alone on
  one lead; both timed by the same protocol (a warm-up call, which pays NeuroKit2's
  seconds-long import, then the best of 2).
- XQRS on one lead with the exact local-peak finder of ``signals._fastpaths`` against
  stock XQRS (the beats are checked equal).
- 24 h: mitdb 100 resampled to 128 Hz (``scipy.signal.resample_poly``) and tiled to 24 h
  (48 copies), both leads, in a fresh process that reports its peak RSS (as bench_memory).

``quick``: 2 minutes, and 1 h for the Holter-length figure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from _harness import Figure, compare_times

GB = 1024**3

_HOLTER = """
import json, resource, sys, time
import numpy as np
from scipy.signal import resample_poly
from cardiotone import detect_beats
from cardiotone.signals.formats import read_signal
sig = read_signal(sys.argv[1])
x = resample_poly(sig.data, 16, 45, axis=0)  # 360 -> 128 Hz
n = int(float(sys.argv[2]) * 3600 * 128)
x = np.tile(x, (int(np.ceil(n / x.shape[0])), 1))[:n]
t0 = time.perf_counter()
det = detect_beats(x, fs=128.0)
print(json.dumps({"wall_s": time.perf_counter() - t0, "beats": int(det.times.size),
                  "peak_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def _stock_xqrs(x, fs):
    from wfdb import processing

    xq = processing.XQRS(sig=x, fs=fs)
    xq.detect(verbose=False)
    return np.asarray(xq.qrs_inds)


def figures(quick: bool) -> list[Figure]:
    from cardiotone import detect_beats
    from cardiotone.signals import detect
    from cardiotone.signals.formats import read_signal

    path = Path(os.environ["CARDIOTONE_DATA"]) / "mitdb" / "100"
    sig = read_signal(path)
    minutes = 2 if quick else 30
    sig = replace(sig, data=sig.data[: int(minutes * 60 * sig.fs)])
    x = sig.data[:, 0]
    det = detect_beats(sig)
    ours, base = compare_times(
        lambda: detect_beats(sig), lambda: detect._quietly(_stock_xqrs, x, sig.fs), repeat=2
    )
    same = np.array_equal(detect._xqrs(x, sig.fs), detect._quietly(_stock_xqrs, x, sig.fs))
    fast, stock = compare_times(
        lambda: detect._xqrs(x, sig.fs), lambda: detect._quietly(_stock_xqrs, x, sig.fs), repeat=2
    )
    hours = 1.0 if quick else 24.0
    res = subprocess.run(
        [sys.executable, "-c", _HOLTER, str(path), str(hours)], capture_output=True, text=True
    )
    if res.returncode:
        raise RuntimeError(f"Holter-length detection failed: {res.stderr.strip()[-1000:]}")
    h = json.loads(res.stdout.strip().splitlines()[-1])
    peak = h["peak_kb"] * 1024 / GB
    return [
        Figure(
            name=f"detect_beats, {minutes} min 360 Hz 2 leads (mitdb 100)",
            ours_s=ours,
            baseline="wfdb XQRS alone (stock), 1 lead",
            baseline_s=base,
            target="<= 3 s (30 min)",
            passed=None if quick else ours <= 3.0,
            note=f"{det.times.size} beats; {len(det.provenance['voters'])} voters (6 "
            "detectors x 2 leads); both sides warm-up + best of 2",
        ),
        Figure(
            name=f"XQRS, {minutes} min 360 Hz 1 lead, exact fast local-peak finder",
            ours_s=fast,
            baseline="wfdb XQRS (stock)",
            baseline_s=stock,
            target="the same beats",
            passed=same,
            note="signals._fastpaths.local_peaks for wfdb's find_local_peaks; "
            "both sides warm-up + best of 2",
        ),
        Figure(
            name=f"detect_beats, {hours:g} h 128 Hz 2 leads (mitdb 100 resampled and tiled)",
            ours_s=h["wall_s"],
            baseline=None,
            baseline_s=None,
            target="<= 2 min, <= 2 GB (24 h)",
            passed=None if quick else (h["wall_s"] <= 120.0 and peak <= 2.0),
            note=f"{h['beats']} beats; peak RSS {peak:.2f} GB (a fresh process, imports "
            "included); one run",
        ),
    ]
