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
