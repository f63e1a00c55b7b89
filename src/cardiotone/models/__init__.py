"""RR-interval models: Case I (constant rates), Case II (modulated), Case III (feedback)."""

from .base import Model

__all__ = ["Model"]
