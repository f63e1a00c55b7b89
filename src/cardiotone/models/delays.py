"""Delay grids of the feedback models: one model per (tau_sym, tau_vag) pair."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .feedback import FeedbackRates

__all__ = ["delay_grid"]


def delay_grid(tau_sym, tau_vag, **model_kwargs) -> dict[str, FeedbackRates]:
    """One FeedbackRates per (tau_sym, tau_vag) on the product grid, keyed
    ``"tau_sym=a,tau_vag=b"``: fit each (``cardiotone.fit``) and compare or weight them by
    PSIS-LOO (``cardiotone.compare``: elpd differences and stacking weights). All other options
    go to every model; a ``fixed`` dict is shared (its delays are overridden by the grid).

    Why a grid: delays in beats are integers, so the likelihood is not continuous in them and
    emcee's stretch moves cannot propose them; one fit per delay pair is exact for every pair on
    the grid, and LOO compares the pairs on the same intervals (those after the largest delay).
    ``analyses/09_feedback_nsr001.py`` runs a 4 x 4 grid on nsr001."""
    from .feedback import FeedbackRates  # noqa: F811 (the runtime import of the annotation's class)

    fixed = dict(model_kwargs.pop("fixed", None) or {})
    out = {}
    for a, b in itertools.product(np.atleast_1d(tau_sym), np.atleast_1d(tau_vag)):
        a, b = (int(x) if float(x).is_integer() else float(x) for x in (a, b))
        out[f"tau_sym={a},tau_vag={b}"] = FeedbackRates(
            **model_kwargs, fixed={**fixed, "tau_sym": a, "tau_vag": b}
        )
    return out
