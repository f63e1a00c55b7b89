"""A small real fit (simulated constant-model data, tiny sampler settings) for the report tests.

Imported by test_report.py and test_browser.py (pytest puts tests/ on sys.path).
"""

from __future__ import annotations

import warnings

from cardiotone.workflow import DEMO_TRUTH as TRUTH


def small_fit(n: int = 400, seed: int = 7):
    """Fit ConstantRates to ``n`` intervals simulated from TRUTH at 128 Hz resolution; a short
    run (it need not converge: the report must say so, not fail)."""
    from cardiotone.inference import ConvergenceWarning, fit
    from cardiotone.models import ConstantRates

    model = ConstantRates()
    data = model.simulate(model.as_theta(TRUTH), n, rng=seed, resolution=1 / 128)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return fit(model, data, nwalkers=12, chains=2, max_steps=300, rng=seed, progress=False)


#: Truth of the pressure-driven fit (rates in 1/s, thresholds in s; sigmoids fixed at
#: Ottesen's 93 mmHg and 7).
PRESSURE_TRUTH = {
    "sym": 4.0,
    "lam_int": 3.0,
    "parasym": 12.0,
    "T_sym": 0.45,
    "T_int": 0.6,
    "T_vag": 0.8,
}


def pressure_record(n: int = 300, seed: int = 7):
    """``n`` intervals at 250 Hz replicated from ``FeedbackRates(drive="pressure")`` at
    PRESSURE_TRUTH on a systolic pressure swinging around 93 mmHg (mean pressure 20 mmHg
    below), as ``detect_beats(...).rr()`` attaches it; returns (model, data)."""
    import numpy as np

    from cardiotone import RRSeries
    from cardiotone.models import FeedbackRates

    rng = np.random.default_rng(seed)
    fs = 250.0
    base = RRSeries.from_rr(np.full(n, 0.8), fs=fs)
    sys_p = 93 + 14 * np.sin(np.arange(n) / 7) + 3 * rng.standard_normal(n)
    table = {"times": base.times, "systolic": sys_p, "mean": sys_p - 20}
    base = RRSeries.from_rr(base.rr, fs=fs, meta={"pressure": table})
    model = FeedbackRates(drive="pressure", fixed={"tau_sym": 2, "tau_vag": 1})
    theta = model.as_theta(PRESSURE_TRUTH)
    (data,) = model.replicate(theta, base, rng=rng, resolution=1 / fs)
    return model, data


def small_pressure_fit(path):
    """Fit the pressure-driven model to :func:`pressure_record` with tiny settings, save it to
    ``path`` and return the fit read back (so the report sees what a saved fit keeps)."""
    from cardiotone import load_fit
    from cardiotone.inference import ConvergenceWarning, fit

    model, data = pressure_record()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        f = fit(model, data, nwalkers=14, chains=2, max_steps=200, rng=3, progress=False)
    f.save(path)
    return load_fit(path)
