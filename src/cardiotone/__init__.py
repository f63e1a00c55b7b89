"""cardiotone: Bayesian inference of autonomic tones from RR-interval records.

Implements the point-process model of B. Emmanuel, "Regulation of Heart Beats by the
Autonomous Nervous System in Health and Disease" (see ``__bibtex__``).
"""

from __future__ import annotations

from importlib import import_module

from .errors import CardiotoneError
from .records import RRSeries

__version__ = "0.1.0"

__bibtex__ = """@article{emmanuel_ans_heartbeats,
  author = {Emmanuel, B.},
  title  = {Regulation of Heart Beats by the Autonomous Nervous System in Health and Disease:
            Point-Process-Theory based Models and Simulation},
}"""

# Heavier entry points are imported on first use so that `import cardiotone` stays light.
_LAZY = {
    "load_record": "physionet",
    "load_rr_file": "textfiles",
    "databases": "physionet",
    "list_records": "physionet",
    "fit": "inference",
    "load_fit": "fitresult",
    "compare": "fitresult",
    "Fit": "fitresult",
    "ConvergenceWarning": "fitresult",
    "hurst_rs": "checks.fractal",
    "dfa": "checks.fractal",
    "posterior_predictive": "checks.ppc",
    "ppc_statistics": "checks.ppc",
    "goodness": "checks.goodness",
    "fit_cohort": "cohort",
    "write_report": "report",
    "simulate_constant": "simulate",
    "detect_beats": "signals.detect",
    "load_beats_file": "signals.formats",
    "track": "tracking",
    "load_track": "trackresult",
    "Track": "trackresult",
}

__all__ = ["CardiotoneError", "RRSeries", "__bibtex__", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    if name in {"models", "analytic", "checks", "priors"}:
        return import_module(f".{name}", __name__)
    raise AttributeError(f"module 'cardiotone' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
