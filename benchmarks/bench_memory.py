"""Peak memory of a 24 h fit: the whole cleaned nsr001 (about 106 000 intervals over 24 h).

Each fit runs in a fresh Python process started by a small wrapper process, which reports
``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` once the fit has exited: the peak resident
set size of that one fit, with the interpreter and every import included. Targets: <= 2 GB for
the constant model, <= 4 GB for the feedback model (delays in beats, (8, 2)), both fitted to
convergence with the default sampler settings (quick mode: 100 steps). Their memory is set by
the data, the chain and the pointwise log likelihood kept for LOO, which
:func:`cardiotone.fit` caps at ``max_loglik_bytes`` by thinning the draws (the note gives its
size).
"""

from __future__ import annotations

import json
import subprocess
import sys

from _harness import Figure

# The fits run in subprocesses from the code below; importing what they use here also names
# that code among this benchmark's dependencies (tools/provenance.py reads imports).
from cardiotone.inference import fit  # noqa: F401
from cardiotone.models import ConstantRates, FeedbackRates

GB = 1024**3

_FIT = """
import json, time
import cardiotone
from cardiotone.models import {cls}
data = cardiotone.load_record("nsr001", download=False)
t0 = time.perf_counter()
fit = cardiotone.fit({cls}(), data, rng=1, progress=False{options})
ll = fit.posterior["log_likelihood"]["rr"]
print(json.dumps({{"wall_s": time.perf_counter() - t0, "n": len(data),
                  "hours": float(data.rr.sum() / 3600), "loglik_bytes": int(ll.nbytes),
                  "steps": fit.convergence.n_steps, "converged": fit.convergence.converged}}))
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
    options = ", max_steps=100" if quick else ""
    runs = [
        ("constant", ConstantRates.__name__, options, 2),
        ("feedback", FeedbackRates.__name__, options, 4),
    ]
    figs = []
    for label, cls, options, limit_gb in runs:
        m = measure(cls, options)
        peak_gb = m["peak_bytes"] / GB
        how = "converged" if m["converged"] else "not converged"
        figs.append(
            Figure(
                name=f"memory: 24 h {label} fit (nsr001, N={m['n']}, {m['hours']:.1f} h)",
                ours_s=m["wall_s"],
                baseline=None,
                baseline_s=None,
                target=f"peak RSS <= {limit_gb} GB",
                passed=peak_gb <= limit_gb,
                note=f"peak RSS {peak_gb:.2f} GB ({m['peak_bytes'] / 2**20:.0f} MiB); time is "
                f"the fit's wall time, {m['steps']} steps ({how}); pointwise log-lik "
                f"{m['loglik_bytes'] / 2**20:.0f} MiB",
            )
        )
    return figs
