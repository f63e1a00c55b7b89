"""RR-interval models: Case I (constant rates), Case II (modulated), Case III (feedback)."""

from .base import Model
from .constant import ConstantRates

__all__ = ["ConstantRates", "Model"]
