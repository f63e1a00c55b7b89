"""Peak memory of a 24 h fit: the whole cleaned nsr001 (about 106 000 intervals over 24 h).

Each fit runs in a fresh Python process started by a small wrapper process, which reports
``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` once the fit has exited: the peak resident
set size of that one fit, with the interpreter and every import included. Targets: <= 2 GB for
the constant model (fitted to convergence), <= 4 GB for the feedback model. The feedback fit
is capped at ``FEEDBACK_STEPS`` steps (its cost is linear in N, see bench_scaling.py): memory
is set by the data, the pointwise log-likelihood kept for LOO and the chain, not by how long
the sampler runs once the chain is stored in thinned form.
"""

from __future__ import annotations

import json
import subprocess
import sys

from _harness import Figure

GB = 1024**3
FEEDBACK_STEPS = 2000

_FIT = """
import json, time
import cardiotone
from cardiotone.models import {cls}
data = cardiotone.load_record("nsr001", download=False)
t0 = time.perf_counter()
fit = cardiotone.fit({cls}(), data, rng=1, progress=False{options})
print(json.dumps({{"wall_s": time.perf_counter() - t0, "n": len(data),
                  "hours": float(data.rr.sum() / 3600)}}))
"""

_WRAPPER = """
import json, resource, subprocess, sys
res = subprocess.run([sys.executable, "-c", sys.argv[1]], capture_output=True, text=True)
if res.returncode:
    sys.exit(res.stderr[-2000:])
out = json.loads(res.stdout.strip().splitlines()[-1])
out["maxrss_kb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
print(json.dumps(out))
"""


def measure(cls: str, options: str = "") -> dict:
    """Run one fit of nsr001 in a subprocess; its wall time and peak RSS (bytes)."""
    code = _FIT.format(cls=cls, options=options)
    res = subprocess.run(
        [sys.executable, "-c", _WRAPPER, code], capture_output=True, text=True, check=False
    )
    if res.returncode:
        raise RuntimeError(f"{cls} fit subprocess failed: {res.stderr.strip()[-1000:]}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out["peak_bytes"] = out.pop("maxrss_kb") * 1024
    return out


def figures(quick: bool) -> list[Figure]:
    """Peak RSS of the 24 h constant and feedback fits against their limits."""
    steps = 300 if quick else FEEDBACK_STEPS
    runs = [
        ("constant", "ConstantRates", "", 2),
        ("feedback", "FeedbackRates", f", max_steps={steps}", 4),
    ]
    figs = []
    for label, cls, options, limit_gb in runs:
        m = measure(cls, options)
        peak_gb = m["peak_bytes"] / GB
        capped = f", capped at {steps} steps" if options else ", to convergence"
        figs.append(
            Figure(
                name=f"memory: 24 h {label} fit (nsr001, N={m['n']}, {m['hours']:.1f} h)",
                ours_s=m["wall_s"],
                baseline=None,
                baseline_s=None,
                target=f"peak RSS <= {limit_gb} GB",
                passed=peak_gb <= limit_gb,
                note=f"peak RSS {peak_gb:.2f} GB ({m['peak_bytes'] / 2**20:.0f} MiB); "
                f"time is the fit's wall time{capped}",
            )
        )
    return figs
