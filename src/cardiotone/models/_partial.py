"""Models with many parameters of which only some are fitted (``free``), the rest held fixed.

Case II and Case III declare a full parameter list with defaults; ``param_names`` is then only
the free ones, so the models plug into the generic fitter unchanged, while :meth:`full` gives
every parameter (free ones from ``theta``, the others broadcast from their fixed values).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import BadInput
from .base import Model

__all__ = ["PartialModel"]


class PartialModel(Model):
    """Base for models with a full parameter list of which ``free`` are fitted.

    Subclasses set ``all_params`` (order of the full list), ``defaults`` (a value for every
    parameter that may be held fixed without being given) and ``default_free``.
    """

    all_params: tuple[str, ...] = ()
    defaults: Mapping[str, float] = {}
    default_free: tuple[str, ...] = ()
    never_free: frozenset[str] = frozenset()

    def _init_params(self, free: Sequence[str] | None, fixed: Mapping[str, float] | None):
        free = tuple(self.default_free if free is None else free)
        fixed = dict(fixed or {})
        unknown = (set(free) | set(fixed)) - set(self.all_params)
        if unknown:
            raise BadInput(
                f"unknown parameter(s) {sorted(unknown)} for {self.name}; "
                f"known: {list(self.all_params)}"
            )
        if len(set(free)) != len(free):
            raise BadInput(f"free={list(free)} names a parameter twice")
        both = set(free) & set(fixed)
        if both:
            raise BadInput(f"parameter(s) {sorted(both)} are both free and fixed; choose one")
        bad = set(free) & self.never_free
        if bad:
            raise BadInput(
                f"parameter(s) {sorted(bad)} of {self.name} cannot be free (integer delays): "
                "fit one model per delay, see cardiotone.models.delay_grid"
            )
        values = {}
        for p in self.all_params:
            if p in free:
                continue
            v = fixed.get(p, self.defaults.get(p))
            if v is None:
                raise BadInput(f"{self.name}: parameter {p!r} is neither free nor given in fixed")
            if not np.isfinite(float(v)):
                raise BadInput(f"{self.name}: fixed {p}={v!r} must be finite")
            values[p] = float(v)
        # keep the declared order of the full list for the free parameters
        self.param_names = tuple(p for p in self.all_params if p in free)
        self.fixed = values

    #: stand-in values of each parameter for rows outside the support (their result is -inf
    #: anyway), so vectorised evaluation never sees invalid arithmetic; unnamed ones get 0
    safe_values: dict[str, float] = {}

    def _rows(self, theta):
        """(batch shape, dict of (B,) full-parameter arrays with off-support rows replaced by
        ``safe_values``, support mask (B,))."""
        arr = self.as_theta(theta)
        flat = arr.reshape(-1, self.ndim)
        ok = self.support(flat)
        p = {k: np.where(ok, v, self.safe_values.get(k, 0.0)) for k, v in self.full(flat).items()}
        return arr.shape[:-1], p, ok

    def full(self, theta) -> dict[str, np.ndarray]:
        """Every parameter as an array of the batch shape of ``theta``."""
        free = self.unpack(theta)
        shape = next(iter(free.values())).shape if free else np.shape(theta)[:-1]
        out = {}
        for p in self.all_params:
            out[p] = free[p] if p in free else np.full(shape, self.fixed[p])
        return out

    def config(self) -> dict:
        return {"name": self.name, "free": list(self.param_names), "fixed": dict(self.fixed)}
