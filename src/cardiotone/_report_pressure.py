"""The pressure section of a posterior report (see :mod:`cardiotone.report`).

For a fit of ``FeedbackRates(drive="pressure")``: the per-beat arterial pressures the fit used
(read from its data, ``meta["pressure"]``, which :meth:`Fit.save` keeps in the provenance of
the DataTree) and the fitted sigmoids T_S(P), T_P(P) and rates SYM T_S(P), PARASYM T_P(P)
over the observed pressure range: the posterior median curve and a 90% band, pointwise over
posterior draws.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .models.pressure_feedback import KINDS, sensed_pressure

__all__ = ["BAND", "pressure_section"]

#: Probability of the pointwise band of the fitted curves.
BAND = 0.90
_GRID = 121  # pressures at which the curves are drawn
_CURVES = {
    "T_S": "T_S(P) = 1 / (1 + (P / pref_sym)^beta_sym)",
    "T_P": "T_P(P) = 1 / (1 + (P / pref_vag)^-beta_vag)",
    "lam_sym": "lambda_sym = SYM T_S(P) (spikes/s)",
    "lam_vag": "lambda_vag = PARASYM T_P(P) (spikes/s)",
}


def _curves(model, theta: np.ndarray, pressure: np.ndarray) -> dict[str, np.ndarray]:
    """The (lower, median, upper) pointwise band, shape (3, G), of each curve of
    :data:`_CURVES` at ``pressure`` over the draws ``theta`` (m, ndim)."""
    tones = model.tones(theta, pressure)  # (m, G, 2)
    p = model.full(theta)
    per_draw = {
        "T_S": tones[..., 0],
        "T_P": tones[..., 1],
        "lam_sym": p["sym"][:, None] * tones[..., 0],
        "lam_vag": p["parasym"][:, None] * tones[..., 1],
    }
    q = (0.5 - BAND / 2, 0.5, 0.5 + BAND / 2)
    return {k: np.quantile(v, q, axis=0) for k, v in per_draw.items()}


def pressure_section(fit, theta: np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
    """The pressure section of the report and the data of its figure.

    Parameters
    ----------
    fit : Fit
        A fit of ``FeedbackRates(drive="pressure")`` (a model with ``tones``).
    theta : ndarray, shape (m, ndim)
        Posterior draws over which the bands are taken.

    Returns
    -------
    content : dict
        JSON-ready: the pressures' summary, the sigmoid parameters, the curves at the 5%, 50%
        and 95% quantiles of the sensed pressure, a note.
    figure : dict
        The keyword arguments of :func:`cardiotone.plotting.pressure_plot`.
    """
    model, data = fit.model, fit.data
    table = data.meta.get("pressure") or {}
    series = {k: sensed_pressure(data, k) for k in KINDS if k in table or k == model.pressure}
    p = series[model.pressure]
    grid = np.linspace(p.min(), p.max(), _GRID)
    at = np.quantile(p, [0.05, 0.5, 0.95])
    bands = _curves(model, theta, at)
    rows = [
        {
            "curve": _CURVES[k],
            "pressure_quantile": q,
            "pressure_mmHg": float(x),
            "median": float(b[1, j]),
            "lower": float(b[0, j]),
            "upper": float(b[2, j]),
        }
        for k, b in bands.items()
        for j, (q, x) in enumerate(zip((0.05, 0.5, 0.95), at, strict=True))
    ]
    sigmoid = {
        k: "free" if k in model.param_names else float(model.fixed[k])
        for k in ("pref_sym", "beta_sym", "pref_vag", "beta_vag")
    }
    content = {
        "sensed": model.pressure,
        "delays_beats": {"tau_sym": int(model.tau_sym), "tau_vag": int(model.tau_vag)},
        "sigmoid_parameters": sigmoid,
        "series": {
            k: {
                "n": int(v.size),
                "min": float(v.min()),
                "median": float(np.median(v)),
                "max": float(v.max()),
                "sensed": k == model.pressure,
            }
            for k, v in series.items()
        },
        "rows": rows,
        "note": f"per-beat pressure (mmHg) of the pulse ejected during each interval, as the "
        f"fit read it from its data; interval k senses the {model.pressure} pressure of "
        f"interval k - tau (tau_sym = {model.tau_sym}, tau_vag = {model.tau_vag} beats). "
        f"Curves: posterior median and equal-tailed {BAND:.0%} band, pointwise over "
        f"{theta.shape[0]} posterior draws, at the 5%, 50% and 95% quantiles of the sensed "
        "pressure (Ottesen 1997; the tones are 0-1, the rates in spikes/s).",
    }
    figure = {
        "times": data.times,
        "series": series,
        "sensed": model.pressure,
        "grid": grid,
        "curves": _curves(model, theta, grid),
        "band_label": f"{BAND:.0%} band over {theta.shape[0]} draws",
    }
    return content, figure
