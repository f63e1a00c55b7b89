"""Case II: rates that are known functions of time, without feedback (MODELS.md, "Case II").

Each rate is sinusoidally modulated,

    lambda_i(t) = lambda_i (1 + a_i sin(2 pi f_i t + phi_i)),   0 <= a_i <= 1

(parameters ``amp_i`` = a_i, ``freq_i`` = f_i in Hz, ``phase_i`` = phi_i in [0, 2 pi]),

e.g. respiratory sinus arrhythmia at ~0.25 Hz on the vagal rate and a ~0.1 Hz Mayer wave on the
sympathetic rate; t is the record's time (``RRSeries.times``). After the beat at t_k the first
spike wins: channel i fires first at waiting time w with density
lambda_i(t_k + w) exp(-Lambda(t_k, w)) and RR = w + T_i, where the integrated intensity is
closed form,

    Lambda_i(t, w) = lambda_i [w - a_i / (2 pi f_i) (cos(2 pi f_i (t + w) + phi_i)
                                                   - cos(2 pi f_i t + phi_i))].

So p(r) = sum_i lambda_i(t_k + r - T_i) exp(-Lambda(t_k, r - T_i)) H(r - T_i) is exact. The CDF
has no closed form in general (lambda_i / Lambda varies with time); with w_i = r - T_i
(w_1 > w_2 > w_3),

    F(r) = [1 - exp(-Lambda(w_3))] + int_{w_3}^{w_2} (lambda_1 + lambda_2) e^{-Lambda}
           + int_{w_2}^{w_1} lambda_1 e^{-Lambda},

the first term exact and the two short integrals (over the threshold gaps) by composite
Gauss-Legendre quadrature; a censored bin's probability is one short integral per channel,
also by Gauss-Legendre. Tested against adaptive quadrature to 1e-10 (absolute).
Simulation is by thinning (Lewis-Shedler) against the bound sum_i lambda_i (1 + a_i).
"""

from __future__ import annotations

import warnings

import numpy as np

from .._validate import as_rng
from ..errors import BadInput
from ._modulated_kernel import modulated_terms
from ._partial import PartialModel

__all__ = ["ModulatedRates"]

CHANNELS = ("sym", "int", "vag")
PARAMS = (
    *(f"lam_{c}" for c in CHANNELS),
    *(f"T_{c}" for c in CHANNELS),
    *(f"{k}_{c}" for c in CHANNELS for k in ("amp", "freq", "phase")),
)
DEFAULTS = {
    "amp_sym": 0.0, "freq_sym": 0.1, "phase_sym": 0.0,
    "amp_int": 0.0, "freq_int": 0.1, "phase_int": 0.0,
    "amp_vag": 0.0, "freq_vag": 0.25, "phase_vag": 0.0,
}  # fmt: skip
#: the cartesian form: a sin(w t + phi) = s sin(w t) + c cos(w t), s = a cos phi, c = a sin phi
PARAMS_CARTESIAN = (
    *(f"lam_{c}" for c in CHANNELS),
    *(f"T_{c}" for c in CHANNELS),
    *(f"{k}_{c}" for c in CHANNELS for k in ("sin", "cos", "freq")),
)
DEFAULTS_CARTESIAN = {
    **{f"{k}_{c}": 0.0 for c in CHANNELS for k in ("sin", "cos")},
    **{f"freq_{c}": DEFAULTS[f"freq_{c}"] for c in CHANNELS},
}
PHASES = ("cartesian", "polar")
_BIN_NODES = np.polynomial.legendre.leggauss(3)  # a bin is short: Lam * width << 1
_GAP_NODES = np.polynomial.legendre.leggauss(12)
_GAP_PIECES = 4  # composite rule over each threshold gap
_SAFE = {  # stand-in values for rows outside the support (their result is -inf anyway)
    **{f"lam_{c}": 1.0 for c in CHANNELS},
    **{f"amp_{c}": 0.0 for c in CHANNELS},
    **{f"freq_{c}": 0.1 for c in CHANNELS},
    **{f"phase_{c}": 0.0 for c in CHANNELS},
    **{f"{k}_{c}": 0.0 for c in CHANNELS for k in ("sin", "cos")},
    "T_sym": 0.3,
    "T_int": 0.4,
    "T_vag": 0.5,
}
_CHUNK = 2_000_000


class ModulatedRates(PartialModel):
    """Sinusoidally modulated rates (Case II).

    Parameters
    ----------
    likelihood : {"censored", "density"}
        As for ConstantRates; ``censored`` needs the data's resolution (falls back to
        ``density`` with a warning).
    free : sequence of str, optional
        Fitted parameters; default ``lam_*, T_*`` and the modulation (``sin_*, cos_*``, or
        ``amp_*, phase_*`` in the polar form) of the sympathetic (Mayer, freq_sym = 0.1 Hz)
        and vagal (respiratory, freq_vag = 0.25 Hz) modulation. Frequencies are fixed unless
        made free.
    fixed : dict, optional
        Values of the non-free parameters (defaults: amp = 0, phase = 0, freq as above).
    phase : {"cartesian", "polar"}
        How each modulation is parametrised (default ``cartesian``): ``polar`` by its
        amplitude and phase (``amp_i``, ``phase_i``); ``cartesian`` by the coefficients of
        sin and cos, a_i sin(w t + phi_i) = s_i sin(w t) + c_i cos(w t) (``sin_i`` = a cos phi,
        ``cos_i`` = a sin phi). The phase is a circular variable: on its interval [0, 2 pi]
        a posterior near 0 = 2 pi is cut in two and one of weak amplitude spreads over all of
        it, both of which emcee explores badly; (s, c) has neither edge nor singularity.
        The posterior then carries ``amp_i`` and ``phase_i`` as derived quantities. Default
        priors: s, c uniform on [-1, 1] with s^2 + c^2 <= 1 (uniform on the unit disc, so
        the amplitude's prior density is 2a instead of uniform).

    Notes
    -----
    Support: lam_i >= 0 with sum > 0, 0 < T_sym < T_int < T_vag, 0 <= amp_i <= 1, freq_i > 0,
    0 <= phase_i <= 2 pi, or sin_i^2 + cos_i^2 <= 1 (the priors of cardiotone.priors use
    these names).
    """

    name = "modulated"
    safe_values = _SAFE
    all_params = PARAMS
    defaults = DEFAULTS
    default_free = (
        "lam_sym", "lam_int", "lam_vag", "T_sym", "T_int", "T_vag",
        "amp_sym", "phase_sym", "amp_vag", "phase_vag",
    )  # fmt: skip

    def __init__(self, likelihood: str = "censored", free=None, fixed=None, *, phase="cartesian"):
        if likelihood not in ("censored", "density"):
            raise BadInput(f"likelihood={likelihood!r}; use 'censored' or 'density'")
        if phase not in PHASES:
            raise BadInput(f"phase={phase!r}; use one of {PHASES}")
        self.likelihood = likelihood
        self.phase = phase
        if phase == "cartesian":
            self.all_params = PARAMS_CARTESIAN
            self.defaults = DEFAULTS_CARTESIAN
            self.default_free = (*self.default_free[:6], "sin_sym", "cos_sym", "sin_vag",
                                 "cos_vag")  # fmt: skip
        self._init_params(free, fixed)

    def config(self) -> dict:
        out = {**super().config(), "likelihood": self.likelihood}
        out["phase"] = self.phase
        return out

    def full(self, theta) -> dict[str, np.ndarray]:
        """Every parameter (see PartialModel.full); in the cartesian form also each channel's
        amplitude and phase, a = hypot(s, c), phi = atan2(c, s) in [0, 2 pi)."""
        p = super().full(theta)
        if self.phase == "cartesian":
            for ch in CHANNELS:
                s, c = p[f"sin_{ch}"], p[f"cos_{ch}"]
                p[f"amp_{ch}"] = np.hypot(s, c)
                p[f"phase_{ch}"] = np.mod(np.arctan2(c, s), 2 * np.pi)
        return p

    def derived(self, theta) -> dict[str, np.ndarray]:
        """In the cartesian form, the amplitude and phase of every modulated channel."""
        if self.phase == "polar":
            return {}
        p = self.full(theta)
        names = [f"{k}_{ch}" for ch in CHANNELS if f"sin_{ch}" in self.param_names
                 for k in ("amp", "phase")]  # fmt: skip
        return {n: p[n] for n in names}

    # ----------------------------------------------------------------- parameters
    def support(self, theta, data=None) -> np.ndarray:
        return self._admissible(self.full(theta))

    def _admissible(self, p) -> np.ndarray:
        """The support mask from the full parameters ``p`` (see the class notes)."""

        def get(k):
            return np.stack([p[f"{k}_{c}"] for c in CHANNELS], -1)

        lam, amp = get("lam"), get("amp")
        ok = np.all(lam >= 0, -1) & (lam.sum(-1) > 0)
        ok &= (p["T_sym"] > 0) & (p["T_sym"] < p["T_int"]) & (p["T_int"] < p["T_vag"])
        ok &= np.all((amp >= 0) & (amp <= 1) & (get("freq") > 0), -1)
        if self.phase == "polar":  # the cartesian form's phases lie in [0, 2 pi) by design
            phase = get("phase")
            ok &= np.all((phase >= 0) & (phase <= 2 * np.pi), -1)
        return ok

    def _rows(self, theta):
        """As :meth:`PartialModel._rows`, with the full parameters formed once."""
        arr = self.as_theta(theta)
        flat = arr.reshape(-1, self.ndim)
        p = self.full(flat)
        ok = self._admissible(p)
        if not ok.all():
            p = {k: np.where(ok, v, self.safe_values.get(k, 0.0)) for k, v in p.items()}
        return arr.shape[:-1], p, ok

    def _kind(self, data):
        """(likelihood used, half bin width): censored needs a known resolution."""
        self.check_data(data)
        if self.likelihood == "density":
            return "density", 0.0
        if data.resolution is None:
            warnings.warn(
                f"{data!r} has no known resolution: ModulatedRates uses the density likelihood",
                UserWarning,
                stacklevel=3,
            )
            return "density", 0.0
        return "censored", 0.5 * data.resolution

    @staticmethod
    def _coef(p):
        """Per-channel coefficient arrays (B, 1, 3): lam, a, omega = 2 pi f, phi, T."""

        def get(k):
            return np.stack([p[f"{k}_{c}"] for c in CHANNELS], -1)[:, None, :]

        return get("lam"), get("amp"), 2 * np.pi * get("freq"), get("phase"), get("T")

    @staticmethod
    def _own_rate(coef, t0, u):
        """lambda_i(t0 + u_i) of channel i at its own waiting time u_i; u (B, M, 3)."""
        lam, a, om, phi, _ = coef
        return lam * (1.0 + a * np.sin(om * (t0[:, None] + u) + phi))

    @staticmethod
    def _Lambda(coef, t0, u):
        """Lambda(t0, u_i) = sum_j int_0^{u_i} lambda_j(t0 + s) ds for each u_i, (B, M, 3),
        with cos(A + B) - cos(A) = -2 sin(B / 2) sin(A + B / 2) (no cancellation)."""
        lam, a, om, phi, _ = (c[..., None, :] for c in coef)  # (B, 1, 1, 3) over channels j
        uu = u[..., None]
        wave = np.sin(0.5 * om * uu) * np.sin(om * (t0[:, None, None] + 0.5 * uu) + phi)
        return np.sum(lam * (uu + 2.0 * a / om * wave), axis=-1)

    def _log_integral(self, coef, t0, a, b, nodes, pieces=1):
        """log int_{a_i}^{b_i} lambda_i(t0 + u) exp(-Lambda(t0, u)) du per channel, (B, M, 3),
        by composite Gauss-Legendre; -inf where b_i <= a_i."""
        x, wts = nodes
        step = (b - a) / pieces
        half = 0.5 * step
        terms = []
        with np.errstate(divide="ignore"):
            for k in range(pieces):
                mid = a + (k + 0.5) * step
                for xn, wn in zip(x, wts, strict=True):
                    u = mid + half * xn
                    own = self._own_rate(coef, t0, u)
                    terms.append(np.log(wn * half * own) - self._Lambda(coef, t0, u))
        lt = np.stack(terms)
        m = np.max(lt, axis=0)
        ms = np.where(np.isfinite(m), m, 0.0)
        with np.errstate(divide="ignore"):
            out = np.log(np.sum(np.exp(lt - ms), axis=0)) + ms
        return np.where((b > a) & np.isfinite(m), out, -np.inf)

    def _log_terms(self, coef, t0, r, half):
        """Per channel, log of the probability (censored) or density of RR = r, (B, M, 3)."""
        T = coef[4]
        if half > 0:
            a = np.maximum(r[:, None] - half - T, 0.0)
            b = np.maximum(r[:, None] + half - T, 0.0)
            return self._log_integral(coef, t0, a, b, _BIN_NODES)
        w = r[:, None] - T
        u = np.maximum(w, 0.0)
        with np.errstate(divide="ignore"):
            lt = np.log(self._own_rate(coef, t0, u)) - self._Lambda(coef, t0, u)
        return np.where(w >= 0, lt, -np.inf)

    def _direct_terms(self, coef, t0, r, half) -> np.ndarray:
        """Per-interval log-likelihood terms (B, K), summed over channels from
        :meth:`_log_terms` in chunks."""
        out = np.empty((coef[0].shape[0], r.size))
        nodes = _BIN_NODES[0].size if half else 1
        step = max(1, _CHUNK // (out.shape[0] * 3 * nodes))
        for s0 in range(0, r.size, step):
            sl = slice(s0, s0 + step)
            lt = self._log_terms(coef, t0[sl], r[sl], half)
            m = np.max(lt, -1)
            ms = np.where(np.isfinite(m), m, 0.0)
            with np.errstate(divide="ignore"):
                v = np.log(np.sum(np.exp(lt - ms[..., None]), -1)) + ms
            out[:, sl] = np.where(np.isfinite(m), v, -np.inf)
        return out

    def cdf(self, theta, data, x=None) -> np.ndarray:
        """F(x_k | beat at t_k) for every interval (x = data.rr by default), (..., N):
        1 - exp(-Lambda(w_3)) + sum_{i=1,2} int_{w_3}^{w_i} lambda_i e^{-Lambda} (module doc)."""
        self.check_data(data)
        batch, p, ok = self._rows(theta)
        t0 = data.times - data.rr
        x = data.rr if x is None else np.asarray(x, dtype=np.float64)
        coef = self._coef(p)
        w = np.maximum(x[:, None] - coef[4], 0.0)  # (B, M, 3)
        w3 = np.broadcast_to(w[..., 2:3], w.shape)
        base = -np.expm1(-self._Lambda(coef, t0, w3)[..., 0])
        extra = np.exp(self._log_integral(coef, t0, w3, w, _GAP_NODES, _GAP_PIECES))
        out = base + extra.sum(-1)
        out = np.where(ok[:, None], out, np.nan)
        return out.reshape(*batch, out.shape[-1])

    def log_likelihood(
        self, theta, data, *, pointwise: bool = False, method: str = "auto"
    ) -> np.ndarray:
        """log-likelihood (sum over intervals, or per interval with ``pointwise=True``);
        -inf off the support.

        ``method``: ``auto`` takes the compiled kernel of :mod:`._modulated_kernel` (angle
        addition from per-interval, per-row and per-node tables) when every admissible theta row
        has the same frequencies (always, unless a ``freq_*`` is free), else the ``direct``
        evaluation of the trigonometric terms per row, node and interval."""
        if method not in ("auto", "direct"):
            raise BadInput(f"method={method!r}; choose 'auto' or 'direct'")
        _, half = self._kind(data)  # checks the data
        batch, p, ok = self._rows(theta)
        coef = self._coef(p)
        om = coef[2][ok, 0, :]  # rows off the support hold stand-in values; they get -inf
        r = data.rr
        if not ok.any():
            out = np.full((ok.size, r.size), -np.inf)
        elif method == "auto" and bool(np.all(om == om[:1])):
            lam, amp, _, phi, T = (c[:, 0, :] for c in coef)
            out = modulated_terms(r, data.times, lam, amp, phi, T, om[0], half, _BIN_NODES)
        else:
            out = self._direct_terms(coef, data.times - r, r, half)
        out[~ok] = -np.inf
        if pointwise:
            return out.reshape(*batch, r.size)
        return out.sum(-1).reshape(batch)

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """u_k = F(RR_k | t_k), randomised within the sampling bin for quantised data."""
        kind, half = self._kind(data)
        batch, _, ok = self._rows(theta)
        if not ok.all():
            raise BadInput(f"pit: theta row(s) {np.flatnonzero(~ok).tolist()} outside support")
        if not half:
            return self.cdf(theta, data)
        lo = self.cdf(theta, data, np.maximum(data.rr - half, 0.0))
        hi = self.cdf(theta, data, data.rr + half)
        return lo + as_rng(rng).random(lo.shape) * (hi - lo)

    # ----------------------------------------------------------------- simulation
    def simulate(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """Simulate ``n`` intervals by thinning; ``history`` (RR array or RRSeries) only sets
        the start time (its end), the intervals being independent given time.

        Returns an RRSeries (times from that start) for one theta row, a list for 2-D theta.
        """
        from ..records import RRSeries

        arr = self.as_theta(theta)
        if arr.ndim > 2:
            raise BadInput(f"simulate takes theta of shape (ndim,) or (m, ndim), got {arr.shape}")
        t0 = 0.0
        if history is not None:
            t0 = float(history.times[-1]) if hasattr(history, "times") else float(np.sum(history))
        rr = self.simulate_array(arr, n, rng=rng, t0=t0)
        if resolution is not None:
            if not resolution > 0:
                raise BadInput(f"resolution={resolution!r} must be > 0 seconds")
            beats = np.round((t0 + np.cumsum(rr, axis=-1)) / resolution)
            prev = np.round(t0 / resolution)
            rr = np.diff(beats, axis=-1, prepend=np.broadcast_to(prev, beats.shape[:-1] + (1,)))
            rr = rr * resolution
            t0 = prev * resolution
        meta = {"simulated": self.config()}
        if rr.ndim == 1:
            return RRSeries.from_rr(rr, resolution=resolution, t0=t0, meta=meta)
        return [RRSeries.from_rr(x, resolution=resolution, t0=t0, meta=meta) for x in rr]

    def simulate_array(self, theta, n: int, *, rng=None, t0: float = 0.0) -> np.ndarray:
        """(..., n) intervals for every theta row at once, starting at time ``t0``."""
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise BadInput(f"n={n!r} must be a positive integer")
        batch, p, ok = self._rows(theta)
        if not ok.all():
            raise BadInput(
                f"simulate: theta row(s) {np.flatnonzero(~ok).tolist()} are outside the support"
            )
        rng = as_rng(rng)
        lam, a, om, phi, T = (c[:, 0, :] for c in self._coef(p))  # (B, 3)
        bound = np.sum(lam * (1.0 + a), -1)
        B = ok.size
        rows = np.arange(B)
        now = np.full(B, float(t0))
        out = np.empty((B, n))
        for k in range(n):
            w = np.zeros(B)
            todo = rows
            while todo.size:
                w[todo] += rng.standard_exponential(todo.size) / bound[todo]
                rate = lam[todo] * (
                    1.0 + a[todo] * np.sin(om[todo] * (now[todo] + w[todo])[:, None] + phi[todo])
                )
                u = rng.random(todo.size) * bound[todo]
                cum = np.cumsum(rate, -1)
                hit = u < cum[:, 2]
                ch = np.sum(u[hit, None] > cum[hit, :2], -1)
                done = todo[hit]
                out[done, k] = w[done] + T[done, ch]
                todo = todo[~hit]
            now += out[:, k]
        return out.reshape(*batch, n)
