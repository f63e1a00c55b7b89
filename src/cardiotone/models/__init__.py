"""RR-interval models: Case I (constant rates), Case II (modulated), Case III (feedback), the
race with history and the inverse-Gaussian AR standard."""

from .base import Model
from .constant import ConstantRates
from .feedback import FeedbackRates, delay_grid
from .history import HistoryRates
from .igar import InverseGaussianAR
from .modulated import ModulatedRates

__all__ = [
    "ConstantRates",
    "FeedbackRates",
    "HistoryRates",
    "InverseGaussianAR",
    "Model",
    "ModulatedRates",
    "delay_grid",
]
