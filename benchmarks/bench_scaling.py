"""Scaling in the number of intervals N: one likelihood evaluation and a full fit.

Data are simulated at N = 1e3, 1e4, 1e5, 1e6 and quantised to 1/128 s like nsr2db annotations.
Case I (ConstantRates) must be flat in N once the data are preprocessed (sorted, distinct values
counted; that one-off cost is reported in the note), because its fast paths cost O(log N)
(Eq. 16 through the sufficient statistics [26]) or O(#distinct) (censored). The baseline is the
direct O(N) per-interval evaluation, timed in the same run. Case III (FeedbackRates) has no
sufficient statistic of fixed size: nearly every simulated interval is its own (RR, sensed pair)
entry of the grouped path's sparse form, so its cost is linear in N, and the figure checks the
log-log slope.

"One evaluation" is one theta row. "Full fit" is :func:`cardiotone.fit` with a fixed budget
(2 ensembles, ``FIT_STEPS`` steps per walker, stopping there unconverged) so that the figures
compare cost per N rather than how many steps a given data set happens to need. Each fit runs
in its own process with its address space capped at ``FIT_MEMORY_CAP``: a fit that needs more
fails with MemoryError, and that is reported as the figure, instead of the machine's
out-of-memory killer ending the benchmark (or another process).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _harness import Figure, compare_times

# The fits run in subprocesses (the code below); importing fit here also names its code among
# this benchmark's dependencies (tools/provenance.py reads imports).
from cardiotone.inference import fit  # noqa: F401

RESOLUTION = 1.0 / 128
THETA_CONSTANT = np.array([1.2, 1.6, 0.6, 0.52, 0.64, 0.80])
# FeedbackRates (beats delays, the paper's tau_vag = 2, tau_sym = 8): sym, lam_int, parasym, T's
THETA_FEEDBACK = np.array([2.0, 1.5, 3.0, 0.50, 0.64, 0.80])
FEEDBACK_BLOCK = 100_000  # feedback data: independent simulated series of this length, joined
FIT_STEPS = 200  # fixed budget per fit: steps per walker, 2 ensembles, default walkers
FIT_MEMORY_CAP = 8 * 1024**3  # bytes of address space per fit process
#: The simulated feedback series have 0.7-0.95 N distinct (RR, sensed pair) triples and too
#: many groups x values (2e4 x 340 at N = 1e5) for the dense tables of ``models._grouped``, so
#: they take its sparse form: one 64-row censored evaluation costs 0.13 s at N = 1e5 and 0.68 s
#: at 1e6, against 2.1 s and 27 s by the per-triple path (which had stopped these fits at 1e4).
FLAT_FACTOR = 3.0  # "flat": cost at N within this factor of the cost at N = 1e3
SLOPE_RANGE = (0.8, 1.2)  # "linear": log-log slope of cost against N


def _sizes(quick: bool) -> tuple[int, ...]:
    return (1_000, 10_000, 100_000) if quick else (1_000, 10_000, 100_000, 1_000_000)


def _quantised(rr):
    """Intervals rounded to multiples of RESOLUTION (so that the censored likelihood's bins of
    +-RESOLUTION/2 hold the simulated intervals)."""
    from cardiotone import RRSeries

    return RRSeries.from_rr(np.round(rr / RESOLUTION) * RESOLUTION, resolution=RESOLUTION)


def _constant_data(n: int, seed: int):
    from cardiotone.models import ConstantRates

    return _quantised(ConstantRates().simulate(THETA_CONSTANT, n, rng=seed).rr)


def _feedback_data(n: int, seed: int):
    """Feedback intervals; beyond FEEDBACK_BLOCK they are independent series of that length
    simulated at once (the simulator loops over beats) and joined end to end."""
    from cardiotone.models import FeedbackRates

    rows = -(-n // FEEDBACK_BLOCK)
    theta = np.broadcast_to(THETA_FEEDBACK, (rows, THETA_FEEDBACK.size))
    rr = FeedbackRates().simulate_array(theta, min(n, FEEDBACK_BLOCK), rng=seed)
    return _quantised(rr.ravel()[:n])


def _slope(ns, ts) -> float:
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def _verdict(growth: str, ns: list[int], ts: list[float], last: bool):
    """(target, passed, note) of the latest size for "flat" (within FLAT_FACTOR of N = 1e3)
    or "linear" (log-log slope of cost against N so far, judged on the last size)."""
    if growth == "flat":
        return f"flat in N (<= {FLAT_FACTOR:g}x the N=1e3 cost)", ts[-1] <= FLAT_FACTOR * ts[0], ""
    slope = _slope(ns, ts) if len(ns) > 1 else float("nan")
    passed = bool(slope <= SLOPE_RANGE[1]) if last else None
    return f"at most linear: log-log slope <= {SLOPE_RANGE[1]}", passed, f"; slope {slope:.2f}"


def _loglik_rows(label, model, theta, data_fn, baseline, quick, *, growth) -> list[Figure]:
    """One figure per N: a single-theta log-likelihood, fast path against ``method="direct"``."""
    sizes = _sizes(quick)
    ns, ts, figs = [], [], []
    for n in sizes:
        data = data_fn(n, seed=n)
        t0 = time.perf_counter()
        value = model.log_likelihood(theta, data)  # preprocessing happens here, once
        prep_s = time.perf_counter() - t0
        if not np.isfinite(value):
            raise RuntimeError(f"{label}: log-likelihood at the true theta is {value} (N={n})")
        fast, direct = compare_times(
            lambda d=data: model.log_likelihood(theta, d),
            lambda d=data: model.log_likelihood(theta, d, method="direct"),
            repeat=3 if n >= 100_000 else 5,
        )
        ns.append(n)
        ts.append(fast)
        target, passed, extra = _verdict(growth, ns, ts, n == sizes[-1])
        figs.append(
            Figure(
                name=f"scaling: {label} loglik, 1 theta, N={n:.0e}",
                ours_s=fast,
                baseline=baseline,
                baseline_s=direct,
                target=target,
                passed=passed,
                note=f"{fast / ts[0]:.2f}x N=1e3; {np.unique(data.rr).size} distinct RR; first "
                f"call incl. preprocessing {prep_s * 1e3:.1f} ms{extra}",
            )
        )
    return figs


_FIT = """
import json, sys, time, warnings
sys.path.insert(0, {here!r})
import bench_scaling as b
from cardiotone.inference import ConvergenceWarning, fit
model, data = b.CASES[{label!r}][0](), b.CASES[{label!r}][1]({n}, seed={n} + 1)
warnings.simplefilter("ignore", ConvergenceWarning)
t0 = time.perf_counter()
r = fit(model, data, chains=2, max_steps={steps}, rng={n}, progress=False)
print(json.dumps({{"total": time.perf_counter() - t0, "sampling": r.convergence.wall_time_s,
                  "nwalkers": r.convergence.nwalkers}}))
"""


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (FIT_MEMORY_CAP, FIT_MEMORY_CAP))


def _fit_once(label: str, n: int, steps: int) -> dict:
    """One fixed-budget fit in a capped subprocess: its times, or the error that ended it."""
    code = _FIT.format(here=str(Path(__file__).resolve().parent), label=label, n=n, steps=steps)
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=False,
        preexec_fn=_cap_memory,
    )
    if res.returncode:
        lines = res.stderr.strip().splitlines() or [f"exit status {res.returncode}"]
        return {"error": lines[-1][:160]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def _fit_rows(label: str, quick: bool, *, growth: str) -> list[Figure]:
    """A fixed-budget fit per N (mode search + sampling); the baseline is the same fit at
    N = 1e3."""
    steps = 60 if quick else FIT_STEPS
    sizes = _sizes(quick)
    ns, ts, figs = [], [], []
    for n in sizes:
        name = f"scaling: {label} fit ({steps} steps x 2 ensembles), N={n:.0e}"
        m = _fit_once(label, n, steps)
        if "error" in m:
            figs.append(
                Figure(name, float("nan"), "same fit at N=1e3", ts[0] if ts else None,
                       "completes", False, f"failed: {m['error']}")
            )  # fmt: skip
            continue
        ns.append(n)
        ts.append(m["sampling"])  # mode search + sampling
        target, passed, extra = _verdict(growth, ns, ts, n == sizes[-1])
        figs.append(
            Figure(
                name=name,
                ours_s=ts[-1],
                baseline="same fit at N=1e3",
                baseline_s=ts[0],
                target=target,
                passed=passed,
                note=f"mode search + sampling, {m['nwalkers']} walkers; whole fit() with the "
                f"pointwise log-likelihood for LOO and the DataTree {m['total']:.1f} s{extra}",
            )
        )
    return figs


def _constant_censored():
    from cardiotone.models import ConstantRates

    return ConstantRates(likelihood="censored")


def _constant_density():
    from cardiotone.models import ConstantRates

    return ConstantRates(likelihood="density")


def _feedback():
    from cardiotone.models import FeedbackRates

    return FeedbackRates()


#: label -> (model factory, data factory, theta, baseline name, growth)
CASES = {
    "constant censored": (
        _constant_censored,
        _constant_data,
        THETA_CONSTANT,
        "direct O(N)",
        "flat",
    ),
    "constant density": (_constant_density, _constant_data, THETA_CONSTANT, "direct O(N)", "flat"),
    "feedback censored": (
        _feedback,
        _feedback_data,
        THETA_FEEDBACK,
        "method='direct' (per distinct RR/sensed triple)",
        "linear",
    ),
}


def figures(quick: bool) -> list[Figure]:
    """The scaling table (see the module docstring)."""
    figs = []
    for label, (model, data, theta, baseline, growth) in CASES.items():
        figs += _loglik_rows(label, model(), theta, data, baseline, quick, growth=growth)
    for label in ("constant censored", "feedback censored"):
        figs += _fit_rows(label, quick, growth=CASES[label][4])
    return figs
