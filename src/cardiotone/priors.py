"""Prior distributions as data: one frozen ``scipy.stats`` distribution per parameter name.

Every parameter name any cardiotone model uses has a default here, found by exact name or by
name prefix, each with its reason (:data:`RULES`). A user's ``priors`` dict overrides the
defaults by name. Support constraints that tie parameters together (the ordering
T_sym < T_int < T_vag [10-12], T_sym below the shortest RR under the density [16]) belong to
the model's ``support``, not to the priors: the prior actually used is the product of the
marginals below, restricted to the model's support.

:class:`Priors` also fixes the sampling parametrisation: each parameter is mapped to the real
line through its prior's support (log for (a, inf), logit for (a, b), logit of log for a wide
positive (a, b)), so that samplers and optimisers never step outside the prior's support.

Defaults (rates in 1/s, times in s)
-----------------------------------
``lam_*``, ``sym``, ``parasym``
    log-uniform on [0.01, 50]. The tones are spike rates on the scale of heart rates (~1/s):
    0.01/s fires once per ~100 s (a practically silent, denervated channel), 50/s is ~40 times
    a resting heart rate (that channel would win every beat within ~20 ms). Log-uniform because
    the rate's scale is unknown over these 3.7 decades and no decade is favoured a priori. A
    rate of exactly 0 (denervation) is a choice of model, not of prior.
``T_*``, ``rrref_*``
    uniform on [0.2, 2.5]: threshold (plus refractory) times and sigmoid reference intervals
    lie within the physiological RR range, 0.2 s (300/min) to 2.5 s (24/min).
``kappa_*`` (inverse-Gaussian threshold shape)
    log-uniform on [0.5, 1e5]. The threshold time's coefficient of variation is
    sqrt(T / kappa): at T = 0.6 s this spans CV 1.1 (very noisy) to 0.0024 (1.5 ms, below the
    7.8 ms resolution of 128 Hz annotations, i.e. indistinguishable from a fixed threshold).
``jitter`` (HistoryRates' Gaussian threshold jitter, s)
    log-uniform on [1e-4, 0.2]: from 0.1 ms (far below the 7.8 ms resolution of 128 Hz
    annotations: a fixed threshold) to 200 ms (the whole beat-to-beat spread of a resting
    record); the model's support adds jitter < T_sym / 6.
``alpha_*`` (Pareto threshold shape)
    log-uniform on [1.1, 1000]: from a very heavy tail (alpha > 1 keeps the mean RR finite)
    to a mean extra delay T / (alpha - 1) below 1 ms at T = 0.6 s (a fixed threshold).
``beta_*`` (baroreflex sigmoid steepness)
    log-uniform on [0.5, 50], around the paper's 7 (Ottesen 1997) on a log scale.
``amp_*`` (relative modulation amplitude)
    uniform on [0, 1]: lambda (1 + a sin(2 pi f t + phi)) stays >= 0.
``freq_*`` (modulation frequency, Hz)
    uniform on [0.01, 0.5]: covers Mayer waves (~0.1 Hz) and respiration (0.15-0.4 Hz) up to
    the Nyquist frequency of beat-to-beat sampling at 60/min.
``phase_*``
    uniform on [0, 2 pi].
``a_*`` (HistoryRates: threshold shift per second of past-RR deviation)
    a_1 uniform on [-3, 3], a_j (j >= 2) on [-1, 1]; the model's support keeps only stable
    filters (its stationarity rule), so the prior actually used is uniform on the stable region
    inside this box. Real records need a_1 near 1 (lag-1 correlation ~0.9; least-squares
    AR(9) fits of the 83 cohort windows have theta_1 in -0.18..1.16 and |theta_j| <= 0.63 for
    j >= 2). The later lags are held to [-1, 1] because the stable region has vanishing volume
    in a wider box (AR(9): 5e-6 of [-3, 3]^9 against 2e-3 of [-3, 3] x [-1, 1]^8), so that
    draws from the prior can reach it at all.
``b_*`` (HistoryRates rate feedback: log-rate change per second of past-RR deviation, 1/s)
    uniform on [-50, 50]: at +-50/s a 20 ms longer interval changes the rate e-fold, far
    stronger than any baroreflex gain; the sign says whether the channel acts as a
    baroreflex limb.
``theta0``, ``theta_*`` (IG-AR mean: mu_k = theta0 + sum theta_j RR_{k-j})
    theta0 and theta_1 uniform on [-3, 3] (s and dimensionless), theta_j (j >= 2) on [-1, 1]
    as for ``a_*``; stability (and mu_k > 0) is the model's support.
``kappa`` (IG-AR shape, s)
    log-uniform on [0.1, 1e7]: Var RR = mu^3 / kappa, so at mu = 0.8 s the RR's sd spans
    2.3 s (no regularity) down to 0.23 ms (below the 7.8 ms resolution of 128 Hz annotations).
``sin_*``, ``cos_*`` (ModulatedRates' cartesian form: a sin(w t + phi) = s sin(w t) + c cos(w t))
    uniform on [-1, 1] each; with the model's s^2 + c^2 <= 1, uniform on the unit disc: every
    modulation vector equally likely, the amplitude's density 2a on [0, 1] and the phase uniform.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.stats
from scipy.special import expit, log_expit

from .errors import BadInput

__all__ = [
    "RULES",
    "PriorRule",
    "Priors",
    "default_prior",
    "describe",
    "draw_in_support",
    "resolve",
]


@dataclass(frozen=True)
class PriorRule:
    """A default prior for the parameter names matching ``pattern`` (exact name, or a prefix
    ending in ``_``), with the reason for it."""

    pattern: str
    dist: str
    args: tuple[float, ...]
    reason: str

    def matches(self, name: str) -> bool:
        return name == self.pattern or (
            self.pattern.endswith("_") and name.startswith(self.pattern)
        )

    def frozen(self):
        return getattr(scipy.stats, self.dist)(*self.args)


_RATE = "spike rate on the scale of heart rates, no decade favoured (1/s)"
RULES: tuple[PriorRule, ...] = (
    PriorRule("lam_", "loguniform", (0.01, 50.0), _RATE),
    PriorRule("sym", "loguniform", (0.01, 50.0), _RATE),
    PriorRule("parasym", "loguniform", (0.01, 50.0), _RATE),
    PriorRule("T_", "uniform", (0.2, 2.3), "threshold time within the RR range 0.2-2.5 s"),
    PriorRule("rrref_", "uniform", (0.2, 2.3), "sigmoid reference RR within 0.2-2.5 s"),
    PriorRule("kappa_", "loguniform", (0.5, 1e5), "IG shape: threshold CV ~1 down to ~0.002"),
    PriorRule("jitter", "loguniform", (1e-4, 0.2), "threshold jitter sd: 0.1 ms to 200 ms (s)"),
    PriorRule("alpha_", "loguniform", (1.1, 1e3), "Pareto shape: heavy tail to ~fixed"),
    PriorRule("beta_", "loguniform", (0.5, 50.0), "sigmoid steepness around the paper's 7"),
    PriorRule("amp_", "uniform", (0.0, 1.0), "relative modulation depth keeping rates >= 0"),
    PriorRule("freq_", "uniform", (0.01, 0.49), "modulation frequency 0.01-0.5 Hz"),
    PriorRule("phase_", "uniform", (0.0, 2.0 * np.pi), "phase over a full cycle"),
    PriorRule("a_1", "uniform", (-3.0, 6.0), "threshold-shift filter, lag 1; stable by support"),
    PriorRule("a_", "uniform", (-1.0, 2.0), "threshold-shift filter, lags >= 2; stable by support"),
    PriorRule("b_", "uniform", (-50.0, 100.0), "log-linear rate feedback gain (1/s)"),
    PriorRule("theta0", "uniform", (-3.0, 6.0), "IG-AR intercept (s)"),
    PriorRule("theta_1", "uniform", (-3.0, 6.0), "IG-AR coefficient, lag 1; stable by support"),
    PriorRule("theta_", "uniform", (-1.0, 2.0), "IG-AR coefficients, lags >= 2; stable by support"),
    PriorRule("kappa", "loguniform", (0.1, 1e7), "IG-AR shape: RR sd 2.3 s to 0.23 ms at 0.8 s"),
    PriorRule("sin_", "uniform", (-1.0, 2.0), "modulation coefficient; (sin, cos) on the disc"),
    PriorRule("cos_", "uniform", (-1.0, 2.0), "modulation coefficient; (sin, cos) on the disc"),
)


def default_prior(name: str):
    """The default prior of parameter ``name`` (exact-name rules win over prefix rules).

    Raises
    ------
    BadInput
        No rule covers ``name``.
    """
    exact = [r for r in RULES if r.pattern == name]
    rules = exact or [r for r in RULES if r.matches(name)]
    if not rules:
        raise BadInput(
            f"no default prior for parameter {name!r}; pass priors={{{name!r}: "
            "scipy.stats.<distribution>(...)}}"
        )
    return max(rules, key=lambda r: len(r.pattern)).frozen()


def _spec(dist) -> dict:
    """JSON-able description of a frozen scipy distribution (name, args, kwds)."""
    plain = [float(a) for a in dist.args]
    kwds = {k: float(v) for k, v in dist.kwds.items()}
    return {"dist": dist.dist.name, "args": plain, "kwds": kwds}


def describe(dist) -> str:
    """Text form of a frozen scipy distribution, e.g. ``loguniform(0.01, 50)``."""
    s = _spec(dist)
    parts = [f"{a:g}" for a in s["args"]] + [f"{k}={v:g}" for k, v in s["kwds"].items()]
    return f"{s['dist']}({', '.join(parts)})"


def _check_dist(name: str, dist):
    if not isinstance(dist, scipy.stats.distributions.rv_frozen) or not isinstance(
        dist.dist, scipy.stats.rv_continuous
    ):
        raise BadInput(
            f"prior for {name!r} must be a frozen continuous scipy.stats distribution, "
            f"e.g. scipy.stats.uniform(0.2, 2.3); got {dist!r}"
        )
    try:
        _spec(dist)
    except (TypeError, ValueError):
        raise BadInput(f"prior for {name!r} must have numeric parameters; got {dist!r}") from None
    lo, hi = (float(v) for v in dist.support())
    if not lo < hi:
        raise BadInput(f"prior for {name!r} ({describe(dist)}) has an empty support")
    return dist


# ------------------------------------------------------------- fast log densities
def _box_form(dist):
    """(lo, hi, c, s) with logpdf = c - s log(x) on [lo, hi] for uniform (s = 0) and
    log-uniform (s = 1) priors, else None. These are evaluated for all such parameters in one
    vectorised expression: scipy's frozen logpdf costs ~50 us per call, more than a whole
    Case I likelihood evaluation."""
    _, loc, scale = dist.dist._parse_args(*dist.args, **dist.kwds)
    lo, hi = (float(v) for v in dist.support())
    if dist.dist.name == "uniform":
        return lo, hi, -np.log(hi - lo), 0.0
    if dist.dist.name in ("loguniform", "reciprocal") and loc == 0 and scale == 1:
        return lo, hi, -np.log(np.log(hi / lo)), 1.0
    return None


def _checked_box(dist):
    """The box form if it reproduces scipy's logpdf at test points to 1e-12, else None."""
    form = _box_form(dist)
    if form is None:
        return None
    lo, hi, c, s = form
    x = dist.ppf(np.linspace(0.01, 0.99, 7))
    val = c - s * np.log(x) if s else np.full(x.shape, c)  # uniform boxes may reach below 0
    ok = np.allclose(val, dist.logpdf(x), rtol=1e-12, atol=1e-12)
    return form if ok else None


# ------------------------------------------------------------- transforms
_KINDS = ("identity", "log", "neglog", "logit", "logit_log")


def _kind(lo: float, hi: float) -> str:
    if np.isinf(lo) and np.isinf(hi):
        return "identity"
    if np.isinf(hi):
        return "log"
    if np.isinf(lo):
        return "neglog"
    if lo > 0 and hi / lo >= 10:
        return "logit_log"
    return "logit"


@dataclass(frozen=True, eq=False)
class Priors:
    """Priors of a model's parameters, in ``names`` order, with the sampling parametrisation.

    Attributes
    ----------
    names : tuple of str
    dists : tuple of frozen scipy.stats distributions
    kinds : tuple of str
        Per parameter, the map to the real line used for sampling and optimisation:
        ``identity`` (support R), ``log`` (z = log(x - lo)), ``neglog`` (z = log(hi - x)),
        ``logit`` (z = logit((x - lo) / (hi - lo))) or ``logit_log`` (the logit of
        log(x / lo) / log(hi / lo), for positive supports spanning a factor >= 10).
    """

    names: tuple[str, ...]
    dists: tuple

    def __post_init__(self):
        bounds = np.array([[float(v) for v in d.support()] for d in self.dists]).reshape(-1, 2)
        kinds = tuple(_kind(lo, hi) for lo, hi in bounds)
        cols = {k: np.array([j for j, kk in enumerate(kinds) if kk == k], dtype=int)
                for k in _KINDS}  # fmt: skip
        boxes = [_checked_box(d) for d in self.dists]
        box_cols = np.array([j for j, b in enumerate(boxes) if b is not None], dtype=int)
        box = np.array([boxes[j] for j in box_cols]).reshape(-1, 4).T
        others = tuple((j, self.dists[j].logpdf) for j, b in enumerate(boxes) if b is None)
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "_lo", bounds[:, 0])
        object.__setattr__(self, "_hi", bounds[:, 1])
        object.__setattr__(self, "_cols", {k: v for k, v in cols.items() if v.size})
        object.__setattr__(self, "_box", (box_cols, *box))
        object.__setattr__(self, "_others", others)

    def __getitem__(self, name: str):
        return self.dists[self.names.index(name)]

    def __len__(self) -> int:
        return len(self.names)

    def logpdf(self, x) -> np.ndarray:
        """Sum of the marginal log densities over the last axis of ``x`` (..., ndim)."""
        x = np.asarray(x, dtype=np.float64)
        cols, lo, hi, c, s = self._box
        with np.errstate(divide="ignore", invalid="ignore"):
            xb = x[..., cols]
            inside = np.all((xb >= lo) & (xb <= hi), axis=-1)
            logx = np.log(np.where(s > 0, np.clip(xb, lo, hi), 1.0))  # s = 0: uniform, any sign
            val = np.sum(c - s * logx, axis=-1)
            out = np.where(inside, val, -np.inf)
            for j, fn in self._others:
                out = out + fn(x[..., j])
        return out

    def sample(self, n: int, rng) -> np.ndarray:
        """``n`` independent draws from the marginals, shape (n, ndim) (no support check)."""
        return np.stack([d.rvs(size=n, random_state=rng) for d in self.dists], axis=-1)

    def describe(self) -> dict[str, str]:
        """Parameter name -> text form of its prior (for provenance)."""
        return {n: describe(d) for n, d in zip(self.names, self.dists, strict=True)}

    def to_json(self) -> str:
        """JSON form from which :meth:`from_json` rebuilds the priors."""
        return json.dumps({n: _spec(d) for n, d in zip(self.names, self.dists, strict=True)})

    @classmethod
    def from_json(cls, text: str) -> Priors:
        spec = json.loads(text)
        dists = tuple(
            getattr(scipy.stats, s["dist"])(*s["args"], **s["kwds"]) for s in spec.values()
        )
        return cls(tuple(spec), dists)

    # --------------------------------------------------------- sampling parametrisation
    def to_unconstrained(self, x) -> np.ndarray:
        """Map ``x`` (..., ndim) inside the priors' supports to the real line."""
        x = np.asarray(x, dtype=np.float64)
        z = x.copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            for kind, j in self._cols.items():
                lo, hi, xj = self._lo[j], self._hi[j], x[..., j]
                if kind == "log":
                    z[..., j] = np.log(xj - lo)
                elif kind == "neglog":
                    z[..., j] = np.log(hi - xj)
                elif kind != "identity":
                    if kind == "logit_log":
                        u = np.log(xj / lo) / np.log(hi / lo)
                    else:
                        u = (xj - lo) / (hi - lo)
                    z[..., j] = np.log(u) - np.log1p(-u)
        return z

    def from_unconstrained(self, z) -> tuple[np.ndarray, np.ndarray]:
        """Inverse map: ``(x, log_jacobian)`` with log |dx/dz| summed over the last axis."""
        z = np.asarray(z, dtype=np.float64)
        x = z.copy()
        logj = np.zeros(z.shape[:-1])
        for kind, j in self._cols.items():
            lo, hi, zj = self._lo[j], self._hi[j], z[..., j]
            if kind == "log":
                x[..., j] = lo + np.exp(zj)
                logj = logj + zj.sum(axis=-1)
            elif kind == "neglog":
                x[..., j] = hi - np.exp(zj)
                logj = logj + zj.sum(axis=-1)
            elif kind != "identity":
                ll = log_expit(zj) + log_expit(-zj)
                if kind == "logit_log":
                    width = np.log(hi / lo)
                    xj = np.clip(lo * np.exp(width * expit(zj)), lo, hi)
                    logj = logj + np.sum(np.log(xj) + np.log(width) + ll, axis=-1)
                else:
                    xj = np.clip(lo + (hi - lo) * expit(zj), lo, hi)
                    logj = logj + np.sum(np.log(hi - lo) + ll, axis=-1)
                x[..., j] = xj
        return x, logj


def resolve(model, priors: Mapping | None = None) -> Priors:
    """The priors of ``model``'s parameters: the defaults (the model's own
    :meth:`~cardiotone.models.base.Model.default_priors` before the rules of this module),
    overridden by ``priors`` by name.

    Parameters
    ----------
    model : cardiotone.models.Model
    priors : mapping of parameter name -> frozen scipy.stats distribution, optional

    Raises
    ------
    BadInput
        A name in ``priors`` is not a parameter of the model, a prior is not a frozen
        continuous scipy.stats distribution, or a parameter has no default and no prior.
    """
    priors = dict(priors or {})
    own = model.default_priors()
    unknown = sorted(set(priors) - set(model.param_names))
    if unknown:
        raise BadInput(
            f"priors given for {unknown}, which are not parameters of {model.name} "
            f"({', '.join(model.param_names)})"
        )
    dists = []
    for name in model.param_names:
        if name in priors:
            dists.append(_check_dist(name, priors[name]))
        else:
            dists.append(own[name] if name in own else default_prior(name))
    return Priors(tuple(model.param_names), tuple(dists))


def draw_in_support(model, priors: Priors, data, n: int, rng, *, tries: int = 20) -> np.ndarray:
    """``n`` draws from the priors restricted to ``model.support(theta, data)`` (rejection).

    ``data=None`` gives draws from the prior itself (the model's data-free constraints only),
    as simulation-based calibration needs.

    Raises
    ------
    BadInput
        No draw out of ``tries`` batches of max(n, 4096) falls inside the support: the priors
        have no (or negligible) mass there. The message names the priors.
    """
    batch = max(n, 4096)
    kept: list[np.ndarray] = []
    have = 0
    for _ in range(tries):
        x = priors.sample(batch, rng)
        ok = model.support(x, data) & np.isfinite(priors.logpdf(x))
        kept.append(x[ok])
        have += int(ok.sum())
        if have >= n:
            return np.concatenate(kept)[:n]
    if have:
        out = np.concatenate(kept)
        return out[rng.integers(0, have, size=n)]
    where = f" given {data!r}" if data is not None else ""
    text = ", ".join(f"{k} ~ {v}" for k, v in priors.describe().items())
    raise BadInput(
        f"the priors have no mass inside the support of {model.name}{where}: none of "
        f"{tries * batch} prior draws is admissible ({text}); widen or move the priors"
    )
