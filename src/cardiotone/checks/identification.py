"""What the data identify: posterior contraction of every parameter and derived quantity.

A fit can pass every goodness-of-fit check while some of its "tones" are not determined by the
data at all (MODELS.md, "Identifiability": with inverse-Gaussian thresholds and fast rates the
RR law stops depending on the rates). The posterior then reproduces the prior there, or piles
against a prior edge. Following Betancourt (2018, "Calibrating model-based inferences and
decisions", arXiv:1803.08393), the posterior contraction of a quantity q is::

    c(q) = 1 - Var_post(q) / Var_prior(q),

measured on the scale of its prior (log for log-uniform and log-normal priors, the value
itself otherwise; derived quantities on the log scale when they are positive and span
more than a decade under the prior). The prior variance of a derived quantity comes from draws
of the prior restricted to the model's data-free support. Labels, fixed conventions stated
with every table:

- ``identified``: c >= 0.99 (posterior sd at most a tenth of the prior's) and not at a prior
  edge (:meth:`Fit.prior_edges`);
- ``weak``: 0.75 <= c < 0.99 (sd at most half the prior's), not at an edge;
- ``not identified``: c < 0.75, or the posterior piles against an edge of the prior (the
  bound, not the data, then limits it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from .._validate import as_rng
from ..priors import draw_in_support

__all__ = ["IDENTIFIED", "WEAK", "identification", "identification_section"]

_LOG_SCALE = ("loguniform", "reciprocal", "lognorm")
IDENTIFIED = 0.99
WEAK = 0.75


def _scale(values: np.ndarray, log: bool) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(values) if log else values


def identification(fit, *, prior_draws: int = 4000, rng=None) -> pd.DataFrame:
    """Posterior contraction and an identification label per parameter and derived quantity.

    Parameters
    ----------
    fit : Fit
    prior_draws : int
        Draws of the prior (restricted to the model's data-free support) for the prior
        variances.
    rng : None, int or Generator

    Returns
    -------
    DataFrame indexed by quantity with columns ``scale`` ("log" or "linear"), ``prior_sd``,
    ``posterior_sd`` (on that scale), ``contraction``, ``prior_edge`` (None, "lower" or
    "upper") and ``label`` ("identified", "weak", "not identified").
    """
    rng = as_rng(rng)
    model = fit.model
    prior = draw_in_support(model, fit.priors, None, int(prior_draws), rng)
    post = fit.draws()
    edges = fit.prior_edges()
    rows = {}
    quantities = {name: (prior[:, j], post[:, j]) for j, name in enumerate(model.param_names)}
    d_prior, d_post = model.derived(prior), model.derived(post)
    for name in d_prior:
        quantities[name] = (np.asarray(d_prior[name]), np.asarray(d_post[name]))
    for name, (pr, po) in quantities.items():
        if name in model.param_names:
            log = fit.priors[name].dist.name in _LOG_SCALE
        else:
            finite = pr[np.isfinite(pr)]
            log = bool(finite.size and finite.min() > 0 and finite.max() > 10 * finite.min())
        pr, po = _scale(pr, log), _scale(po, log)
        pr, po = pr[np.isfinite(pr)], po[np.isfinite(po)]
        if pr.size < 2 or po.size < 2:
            continue
        sd_pr, sd_po = float(np.std(pr)), float(np.std(po))
        c = 1.0 - (sd_po / sd_pr) ** 2 if sd_pr > 0 else np.nan
        edge = edges.get(name, {}).get("edge")
        if edge is None and c >= IDENTIFIED:
            label = "identified"
        elif edge is None and c >= WEAK:
            label = "weak"
        else:
            label = "not identified"
        rows[name] = {
            "scale": "log" if log else "linear",
            "prior_sd": sd_pr,
            "posterior_sd": sd_po,
            "contraction": c,
            "prior_edge": edge,
            "label": label,
        }
    return pd.DataFrame.from_dict(rows, orient="index")


def identification_section(fit, checks_ok: bool, *, rng=None) -> dict[str, Any]:
    """Which parameters and derived quantities the data identify (posterior contraction and
    prior edges, :mod:`cardiotone.checks.identification`), and whether the tones may be read
    as physiology at all: only when the model passes its goodness-of-fit checks."""
    table = identification(fit, rng=rng)
    rows = {
        k: {
            "scale": r["scale"],
            "contraction": float(r["contraction"]) if np.isfinite(r["contraction"]) else None,
            "prior_edge": r["prior_edge"],
            "label": r["label"],
        }
        for k, r in table.iterrows()
    }
    tones = [k for k in rows if k.startswith("lam_") or k in ("sym", "parasym")]
    unident = [k for k, r in rows.items() if r["label"] == "not identified"]
    ident = [k for k, r in rows.items() if r["label"] == "identified"]
    if not checks_ok:
        verdict = (
            "The model fails its goodness-of-fit checks (time rescaling above), so its tones "
            "are properties of a model the data reject, not measurements of autonomic "
            "activity: do not read them as physiology."
        )
    elif any(t in unident for t in tones):
        verdict = (
            "The model passes its checks, but the data do not identify "
            + ", ".join(t for t in tones if t in unident)
            + ": their posteriors are set by the prior. Identified: "
            + (", ".join(ident) if ident else "nothing")
            + "."
        )
    else:
        verdict = (
            "The model passes its checks and every tone is at least weakly identified; "
            "identified: " + (", ".join(ident) if ident else "nothing") + "."
        )
    return {
        "rows": rows,
        "verdict": verdict,
        "ok": bool(checks_ok and not any(t in unident for t in tones)),
        "note": "posterior contraction c = 1 - Var_post / Var_prior (Betancourt 2018) on the "
        "prior's scale (log for log-uniform priors and for positive derived quantities "
        f"spanning over a decade); identified: c >= {IDENTIFIED} and not at a prior edge; "
        f"weak: c >= {WEAK}; not identified: otherwise or at a prior edge "
        "(Fit.prior_edges). Prior variances from 4000 prior draws in the model's support.",
    }
