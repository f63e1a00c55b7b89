"""The model contract shared by every RR-interval model (Case I, II and III).

A model is a small object whose parameters are declared as data (``param_names``). ``theta`` is
either an array whose last axis runs over ``param_names`` (any leading axes are vectorised
over: emcee's ``vectorize=True`` and posterior-predictive runs pass many rows at once) or a
dict of names to scalars/arrays.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import BadInput

__all__ = ["Model"]


class Model:
    """Base class of cardiotone's models.

    Subclasses set ``name`` and ``param_names`` and implement :meth:`support`,
    :meth:`log_likelihood`, :meth:`simulate` and :meth:`pit`.

    Attributes
    ----------
    name : str
        Short model name used in reports and provenance.
    param_names : tuple of str
        Parameter order of the last axis of ``theta``.
    n_conditioning : int
        Number of leading intervals the likelihood conditions on (0 for iid models): the
        pointwise log-likelihood has ``len(data) - n_conditioning`` entries.
    """

    name: str = "model"
    param_names: tuple[str, ...] = ()

    @property
    def ndim(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

    @property
    def n_conditioning(self) -> int:
        return 0

    def config(self) -> dict[str, Any]:
        """The model's settings as plain data (for provenance and for rebuilding it)."""
        return {"name": self.name}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.config().items() if k != "name")
        return f"{type(self).__name__}({args})"

    # ----------------------------------------------------------------- theta handling
    def as_theta(self, theta) -> np.ndarray:
        """Return ``theta`` as a float array of shape (..., ndim).

        Raises
        ------
        ValueError (BadInput)
            Wrong last-axis length, unknown or missing names in a dict, or NaN, naming the
            parameter.
        """
        if isinstance(theta, Mapping):
            unknown = set(theta) - set(self.param_names)
            if unknown:
                raise BadInput(
                    f"unknown parameter(s) {sorted(unknown)} for {self.name}; "
                    f"expected {list(self.param_names)}"
                )
            missing = [p for p in self.param_names if p not in theta]
            if missing:
                raise BadInput(f"missing parameter(s) {missing} for {self.name}")
            cols = np.broadcast_arrays(
                *[np.asarray(theta[p], dtype=np.float64) for p in self.param_names]
            )
            arr = np.stack(cols, axis=-1)
        else:
            try:
                arr = np.asarray(theta, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise BadInput(f"theta for {self.name} must be numeric: {exc}") from None
            if arr.ndim == 0 or arr.shape[-1] != self.ndim:
                raise BadInput(
                    f"theta for {self.name} must have last axis of length {self.ndim} "
                    f"({', '.join(self.param_names)}), got shape {arr.shape}"
                )
        nan = np.isnan(arr)
        if nan.any():
            bad = [p for j, p in enumerate(self.param_names) if nan[..., j].any()]
            raise BadInput(f"theta for {self.name} has NaN in parameter(s) {bad}")
        return arr

    def unpack(self, theta) -> dict[str, np.ndarray]:
        """Dict of parameter name to array of shape theta.shape[:-1]."""
        arr = self.as_theta(theta)
        return {p: arr[..., j] for j, p in enumerate(self.param_names)}

    # ----------------------------------------------------------------- the contract
    def support(self, theta, data=None) -> np.ndarray:
        """Boolean array over theta rows: True where the parameters are admissible."""
        raise NotImplementedError

    def log_likelihood(self, theta, data, *, pointwise: bool = False) -> np.ndarray:
        """Log-likelihood of ``data`` (an RRSeries) for each theta row; -inf off the support.

        With ``pointwise=True`` the result has a trailing axis over intervals.
        """
        raise NotImplementedError

    def simulate(self, theta, n: int, *, rng=None, history=None):
        """Simulate ``n`` RR intervals; an RRSeries for one theta row."""
        raise NotImplementedError

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """Time-rescaled (probability-integral-transformed) u_k, Uniform(0, 1) under the model."""
        raise NotImplementedError

    def modelled(self, data) -> np.ndarray:
        """Boolean mask over the ``len(data) - n_conditioning`` pointwise log-likelihood entries:
        True where the likelihood models the interval. History-dependent models set False where
        the needed history is cut by a cleaning gap (those entries are conditioned on, and are
        left out of the stored pointwise log likelihood so PSIS-LOO does not count them)."""
        return np.ones(len(data) - self.n_conditioning, dtype=bool)

    def default_priors(self) -> dict[str, Any]:
        """Priors this model sets for some of its parameters in place of the name rules of
        :mod:`cardiotone.priors` (a user's ``priors`` still override them); none by default."""
        return {}

    def start_candidates(self, x: np.ndarray, data, rng: np.random.Generator) -> np.ndarray:
        """Data-informed starting points for the posterior-mode search.

        ``x`` (n, ndim) are prior draws; the thresholds among them (``T_sym < T_int < T_vag``,
        those that are free) are replaced by points where the data put them: ``T_sym`` just
        below the shortest interval (a threshold above it has zero likelihood, one far below
        it wastes the sympathetic channel) and the later thresholds ordered uniformly between
        it and the 99.5th percentile of RR. Prior draws alone put most candidates where a
        channel sees no data, so the search would start in label-switched local optima
        (a channel taking another's role) and the sampler could settle there.

        Returns
        -------
        ndarray (n, ndim)
            A modified copy of ``x``; rows may fall outside the support (the caller filters).
        """
        names = list(self.param_names)
        if data is None or "T_sym" not in names:
            return x
        rr = np.asarray(data.rr)
        lo, hi = float(rr.min()), float(np.quantile(rr, 0.995))
        x = np.array(x, dtype=np.float64, copy=True)
        n = x.shape[0]
        t_sym = lo - (0.08 * rng.random(n)) * lo
        x[:, names.index("T_sym")] = t_sym
        later = [p for p in ("T_int", "T_vag") if p in names]
        if later:
            u = np.sort(rng.random((n, len(later))), axis=1)
            for j, p in enumerate(later):
                x[:, names.index(p)] = t_sym + u[:, j] * (hi - t_sym)
        return x

    def bind(self, data) -> Model:
        """The model to fit to ``data``: settings that default to a property of the data
        (HistoryRates' ``center``) are fixed here, so the fitted model's configuration records
        them. Models without such settings return themselves."""
        return self

    def derived(self, theta) -> dict[str, np.ndarray]:
        """Derived quantities stored beside the parameters in a posterior (may be empty)."""
        return {}

    def check_data(self, data) -> None:
        """Raise BadInput if ``data`` cannot be used by this model."""
        from ..records import RRSeries

        if not isinstance(data, RRSeries):
            raise BadInput(
                f"{self.name} needs an RRSeries (see cardiotone.load_record / RRSeries.from_rr), "
                f"got {type(data).__name__}"
            )
