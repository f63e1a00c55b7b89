"""RR-interval models: Case I (constant rates), Case II (modulated), Case III (feedback)."""

from .base import Model
from .constant import ConstantRates
from .feedback import FeedbackRates, delay_grid
from .modulated import ModulatedRates

__all__ = ["ConstantRates", "FeedbackRates", "Model", "ModulatedRates", "delay_grid"]
