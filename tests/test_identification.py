"""Posterior contraction and identification labels (checks/identification.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.stats

from _reportfit import TRUTH, small_fit
from cardiotone.checks.identification import identification


@pytest.fixture(scope="module")
def fit():
    return small_fit()


def test_contraction_of_a_rate_against_the_closed_form_prior(fit):
    """lam_sym's prior is log-uniform on [0.01, 50]: Var(log lam) = log(5000)^2 / 12."""
    table = identification(fit, rng=1)
    post = np.log(fit.posterior["posterior"]["lam_sym"].values.ravel())
    expected = 1 - np.var(post) / (np.log(5000.0) ** 2 / 12)
    assert table.loc["lam_sym", "scale"] == "log"
    assert table.loc["lam_sym", "contraction"] == pytest.approx(expected, abs=0.01)
    assert table.loc["T_sym", "scale"] == "linear"
    assert table.loc["T_sym", "label"] == "identified"
    assert {"P_vag", "mean_rr"} <= set(table.index)


def test_a_silenced_channel_threshold_is_not_identified():
    """With T_sym's prior held below the shortest intervals' onset (<= 0.5 s, truth 0.55 s) the
    sympathetic channel falls silent (lam_sym at the lower end of its prior) and its threshold
    is free: its posterior is its prior (contraction ~0), while the other channels stay
    identified."""
    from cardiotone.inference import ConvergenceWarning
    from cardiotone.inference import fit as run
    from cardiotone.models import ConstantRates

    model = ConstantRates()
    data = model.simulate(model.as_theta(TRUTH), 400, rng=7, resolution=1 / 128)
    priors = {"T_sym": scipy.stats.uniform(0.2, 0.3)}  # T_sym <= 0.5 s; truth 0.55 s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        f = run(model, data, priors=priors, nwalkers=12, chains=2, max_steps=300, rng=2,
                progress=False)  # fmt: skip
    table = identification(f, rng=1)
    assert abs(table.loc["T_sym", "contraction"]) < 0.2
    assert table.loc["T_sym", "label"] == "not identified"
    assert table.loc["lam_sym", "label"] != "identified"
    assert (table.loc[["T_int", "T_vag", "lam_vag"], "label"] == "identified").all()
