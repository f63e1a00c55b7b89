"""RR-interval models: Case I (constant rates), Case II (modulated), Case III (feedback), the
race with history and the inverse-Gaussian AR standard.

Each model is imported on first use (``from cardiotone.models import ConstantRates`` loads
``constant`` and what it needs, not the other models), so code that uses one model does not
depend on the others' source (``tools/provenance.py`` counts what an analysis imports).
"""

from __future__ import annotations

from importlib import import_module

_LAZY = {
    "ConstantRates": "constant",
    "FeedbackRates": "feedback",
    "HistoryRates": "history",
    "InverseGaussianAR": "igar",
    "Model": "base",
    "ModulatedRates": "modulated",
    "delay_grid": "feedback",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'cardiotone.models' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
