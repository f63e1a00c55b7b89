"""Case III: baroreflex feedback with nerve-conduction delays (MODELS.md, "Case III").

The sympathetic and vagal rates follow sigmoids of a delayed, sensed RR interval (the paper's
RR form of Ottesen's pressure sigmoids):

    S(x) = 1 / (1 + (x / RRref_S)^(-beta_S)),   V(x) = 1 / (1 + (x / RRref_V)^(+beta_V))
    lambda_sym = SYM * S(sensed RR),  lambda_int constant,  lambda_vag = PARASYM * V(sensed RR)

Two delay conventions:

``beats``
    interval k uses RR_{k - tau} (tau = 1 is the previous interval): the rates are constant
    within each interval, which then has the law of Eq. 16 with its own rates (evaluated with
    the ``_eq16`` kernels, per distinct (RR_k, RR_{k-tau_S}, RR_{k-tau_V}) triple).
``seconds``
    at time t the sensed RR is the last interval completed before t - tau: the rates are
    piecewise constant within an interval, changing where t - tau crosses a past beat, and the
    conditional law is integrated exactly piece by piece (time rescaling, ``_pieces``; with
    random threshold times, the piecewise convolution with the threshold law of
    ``_pieces.random_kernels``).

The likelihood is the product of the conditional laws given the history. Intervals whose
history is not in the data are conditioned on, not modelled: the first ``n_conditioning``
(tau_max in ``beats``, 1 in ``seconds``) and any whose needed history reaches back before the
start of the data or across a gap left by cleaning (``RRSeries.contiguous`` False): a gap means
beats are missing, so the sensed interval would be wrong. They contribute 0 to the pointwise
log-likelihood (see :meth:`FeedbackRates.modelled`) and are left out of :meth:`pit`.

Quantised records: the rates are computed from the recorded intervals, so under ``censored``
the model is one whose baroreflex senses the recorded (rounded) RR. A heart sensing the exact
RR differs by up to half the resolution in every sensed interval; integrating over the
unrecorded exact values is not done. On data simulated with exact sensing and 128 Hz rounding
this moved the T_vag profile maximum by 2.8 ms on one of eight N = 2000 series (the others
within 0.7 ms); on data simulated with sensing of the rounded RR all eight were within 0.2 ms.

Delays are integers in ``beats`` and cannot be free parameters: fit one model per delay
(:func:`delay_grid`) and compare or weight the fits by PSIS-LOO (``cardiotone.compare``). A
discrete delay has no gradient and a random-walk move over integers mixes badly against the
continuous parameters; a small grid is cheap, exact and makes the delay's evidence explicit.

References
----------
B. Emmanuel, the paper's "Model with feedback" section; J. T. Ottesen, J. Math. Biol. 36 (1997)
41-63; E. N. Brown et al., Neural Computation 14 (2002) 325-346.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from .._validate import as_rng
from ..errors import BadInput
from . import _eq16, _pieces
from . import thresholds as _thresholds
from ._grouped import GroupTables
from ._partial import PartialModel
from .delays import delay_grid

__all__ = ["FeedbackRates", "delay_grid", "sigmoid_sym", "sigmoid_vag"]

PARAMS = (
    "sym",
    "lam_int",
    "parasym",
    "T_sym",
    "T_int",
    "T_vag",
    "tau_sym",
    "tau_vag",
    "beta_sym",
    "beta_vag",
    "rrref_sym",
    "rrref_vag",
)
RRREF = 93.0 / 0.16 / 1000.0  # alpha / gamma = 93 mmHg / 0.16 mmHg/ms = 0.58125 s
DEFAULTS = {
    "tau_sym": 8.0,
    "tau_vag": 2.0,
    "beta_sym": 7.0,
    "beta_vag": 7.0,
    "rrref_sym": RRREF,
    "rrref_vag": RRREF,
}
# stand-in values for rows outside the support (their result is -inf anyway)
_SAFE = dict(sym=1.0, lam_int=1.0, parasym=1.0, T_sym=0.3, T_int=0.4, T_vag=0.5, beta_sym=7.0)
_SAFE.update(beta_vag=7.0, rrref_sym=RRREF, rrref_vag=RRREF)
_SAFE.update({f"kappa_{c}": 1.0 for c in ("sym", "int", "vag")})
_CHUNK = 2_000_000  # elements per (theta row x interval x piece) block in seconds mode
_RANDOM_COST = 32  # random thresholds: per-element temporaries of channels x quadrature nodes


def sigmoid_sym(x, rrref=RRREF, beta=7.0):
    """S(x) = 1 / (1 + (x / RRref)^-beta): rises with the sensed RR (Ottesen's sigmoid)."""
    return expit(beta * np.log(x / rrref))


def sigmoid_vag(x, rrref=RRREF, beta=7.0):
    """V(x) = 1 / (1 + (x / RRref)^beta): falls with the sensed RR."""
    return expit(-beta * np.log(x / rrref))


@dataclass(frozen=True)
class _Prepared:
    """Data-only structures of one RRSeries (cached: a fit evaluates the same data often)."""

    kind: str  # "censored" | "density"
    n_out: int  # len(data) - n_conditioning
    cols: np.ndarray  # positions of the modelled intervals in the pointwise output
    inverse: np.ndarray  # modelled interval -> row of the distinct (beats) / itself (seconds)
    counts: np.ndarray  # multiplicity of each distinct row
    r: np.ndarray  # RR of each distinct row
    half: float  # half the resolution (censored)
    sensed_s: np.ndarray  # beats: (K,) ; seconds: (M, P) sensed RR of each piece
    sensed_v: np.ndarray
    starts: np.ndarray | None  # seconds: (M, P) piece starts
    groups: GroupTables | None = None  # beats: per sensed-pair tables (fast path), dense or sparse
    log_s: np.ndarray | None = None  # beats: log of the distinct sensed RR (sigmoid argument)
    log_v: np.ndarray | None = None


class FeedbackRates(PartialModel):
    """Baroreflex feedback rates with delays (Case III).

    Parameters
    ----------
    delay_unit : {"beats", "seconds"}
        How ``tau_sym`` / ``tau_vag`` are counted (see the module docstring).
    thresholds : {"fixed", "inverse_gaussian"}
        Fixed threshold times T_i, or inverse-Gaussian ones with means ``T_*`` and shapes
        ``kappa_*`` (three more parameters, free by default; MODELS.md "Random threshold
        times"): the first spike's channel sets the law of the threshold time added to it.
        Evaluated per interval (no grouped fast path) by the kernels of ``models.thresholds``
        (``beats``) or by the exact piecewise convolution of ``_pieces.random_kernels``
        (``seconds``).
    likelihood : {"censored", "density"}
        ``censored`` (default): each RR known to within its sampling bin (needs the data's
        resolution; falls back to ``density`` with a warning when unknown); ``density``: Eq. 16.
    free : sequence of str, optional
        The fitted parameters (``param_names``), default the six of Case I:
        ``sym, lam_int, parasym, T_sym, T_int, T_vag``. Delays cannot be free.
    fixed : dict, optional
        Values of parameters held fixed; unspecified ones take the paper's defaults
        (beta = 7, RRref = 0.58125 s, (tau_vag, tau_sym) = (2, 8)).
    drive : {"rr", "pressure"}
        What the baroreflex senses: the RR interval (the paper's RR form), or the recorded
        arterial pressure (Ottesen's form, ``models.pressure_feedback``).
    """

    name = "feedback"
    safe_values = _SAFE
    all_params = PARAMS
    defaults = DEFAULTS
    default_free = ("sym", "lam_int", "parasym", "T_sym", "T_int", "T_vag")
    never_free = frozenset({"tau_sym", "tau_vag"})
    _ref = ("rrref_sym", "rrref_vag")  # the sigmoids' reference parameters
    _sign = (1.0, -1.0)  # S rises with the sensed value, V falls

    def __new__(cls, *args, drive: str = "rr", **kwargs):
        if drive not in ("rr", "pressure"):
            raise BadInput(f"drive={drive!r}; use 'rr' or 'pressure'")
        if drive == "pressure" and cls is FeedbackRates:
            from .pressure_feedback import PressureFeedbackRates as cls
        return super().__new__(cls)

    def _drive(self, data):
        """The sensed series of the sympathetic and vagal sigmoids, one value per interval."""
        return data.rr, data.rr

    def __init__(
        self,
        delay_unit: str = "beats",
        thresholds: str = "fixed",
        likelihood: str = "censored",
        free=None,
        fixed=None,
        drive: str = "rr",
    ):
        if delay_unit not in ("beats", "seconds"):
            raise BadInput(f"delay_unit={delay_unit!r}; use 'beats' or 'seconds'")
        if thresholds not in ("fixed", "inverse_gaussian"):
            raise BadInput(f"thresholds={thresholds!r}; use 'fixed' or 'inverse_gaussian'")
        if thresholds == "inverse_gaussian":
            kappas = ("kappa_sym", "kappa_int", "kappa_vag")
            self.all_params = PARAMS + kappas
            self.default_free = self.default_free + kappas
        if likelihood not in ("censored", "density"):
            raise BadInput(f"likelihood={likelihood!r}; use 'censored' or 'density'")
        self.delay_unit = delay_unit
        self.thresholds = thresholds
        self.likelihood = likelihood
        self._init_params(free, fixed)
        taus = (self.fixed["tau_sym"], self.fixed["tau_vag"])
        if delay_unit == "beats":
            if any(t < 1 or t != int(t) for t in taus):
                raise BadInput(f"delays in beats must be integers >= 1, got {taus}")
            taus = tuple(int(t) for t in taus)
        elif any(t <= 0 for t in taus):
            raise BadInput(f"delays in seconds must be > 0, got {taus}")
        self.tau_sym, self.tau_vag = taus
        self._cache = None

    @property
    def n_conditioning(self) -> int:
        return max(self.tau_sym, self.tau_vag) if self.delay_unit == "beats" else 1

    def config(self) -> dict:
        return {
            **super().config(),
            "delay_unit": self.delay_unit,
            "thresholds": self.thresholds,
            "likelihood": self.likelihood,
        }

    # ----------------------------------------------------------------- parameters
    def support(self, theta, data=None) -> np.ndarray:
        """True where SYM, PARASYM >= 0, lam_int > 0, 0 < T_sym < T_int < T_vag and the
        sigmoid parameters are > 0 (under ``density`` also T_sym <= the smallest RR)."""
        p = self.full(theta)
        ok = (p["sym"] >= 0) & (p["parasym"] >= 0) & (p["lam_int"] > 0)
        ok &= (p["T_sym"] > 0) & (p["T_sym"] < p["T_int"]) & (p["T_int"] < p["T_vag"])
        for k in ("beta_sym", "beta_vag", *self._ref, *self._kappas):
            ok &= p[k] > 0
        ok &= np.all(np.isfinite(np.stack(list(p.values()), axis=-1)), axis=-1)
        if data is not None and self._kind(data) == "density" and not self._kappas:
            ok &= p["T_sym"] <= data.rr.min()
        return ok

    def _lam(self, p, sensed_s, sensed_v, extra_dims: int):
        """Rates (B, ..., 3) for sensed arrays (...) and parameter rows (B,)."""
        rs, rv = self._ref
        keys = ("sym", "parasym", "lam_int", rs, "beta_sym", rv, "beta_vag")
        col = {k: p[k].reshape(p[k].shape + (1,) * extra_dims) for k in keys}
        ss, sv = self._sign
        ls = col["sym"] * expit(ss * col["beta_sym"] * np.log(sensed_s / col[rs]))
        lv = col["parasym"] * expit(sv * col["beta_vag"] * np.log(sensed_v / col[rv]))
        li = np.broadcast_to(col["lam_int"], ls.shape)
        return np.stack([ls, li, lv], axis=-1)

    @property
    def _kappas(self) -> tuple[str, ...]:
        return self.all_params[len(PARAMS) :]

    def _shape(self, p, extra_dims: int):
        """IG shapes (B, 1..., 3), or None for fixed thresholds."""
        if not self._kappas:
            return None
        k = np.stack([p[name] for name in self._kappas], axis=-1)
        return k.reshape(k.shape[:1] + (1,) * extra_dims + (3,))

    def _kernel(self, p, extra_dims: int):
        """(kernels, extra args) of the delay unit: ``_eq16`` (beats) or ``_pieces``
        (seconds), or their random-threshold counterparts with the shapes."""
        beats = self.delay_unit == "beats"
        if not self._kappas:
            return (_eq16 if beats else _pieces), ()
        kernels = _thresholds.kernels if beats else _pieces.random_kernels
        return kernels(self.thresholds), (self._shape(p, extra_dims),)

    @staticmethod
    def _T(p, extra_dims: int):
        T = np.stack([p["T_sym"], p["T_int"], p["T_vag"]], axis=-1)
        return T.reshape(T.shape[:1] + (1,) * extra_dims + (3,))

    # ----------------------------------------------------------------- data preparation
    def _kind(self, data) -> str:
        if self.likelihood == "censored" and data.resolution is None:
            return "density"
        return self.likelihood

    def modelled(self, data) -> np.ndarray:
        """Boolean mask over the ``len(data) - n_conditioning`` pointwise entries: True where
        the interval's history is in the data (not cut by the start or a gap)."""
        m = self._prepare(data)
        mask = np.zeros(m.n_out, dtype=bool)
        mask[m.cols] = True
        return mask

    def _history_ok(self, data, m0):
        """Interval j is modelled when m0[j] >= 0 and intervals m0[j]+1 .. j are contiguous."""
        gaps = np.cumsum(~data.contiguous)
        j = np.arange(len(data))
        return (m0 >= 0) & (gaps[j] - gaps[np.maximum(m0, 0)] == 0)

    def _prepare(self, data) -> _Prepared:
        self.check_data(data)
        if self._cache is not None and self._cache[0] is data:
            return self._cache[1]
        kind = self._kind(data)
        if kind != self.likelihood:
            warnings.warn(
                f"{data!r} has no known resolution: FeedbackRates uses the density likelihood "
                "(set the resolution, e.g. RRSeries.from_rr(rr, fs=128), for 'censored')",
                UserWarning,
                stacklevel=3,
            )
        rr, times = data.rr, data.times
        n0 = self.n_conditioning
        data.require(n0 + 1, f"FeedbackRates (it conditions on the first {n0} intervals)")
        half = 0.5 * data.resolution if kind == "censored" else 0.0
        if self.delay_unit == "beats":
            tmax = max(self.tau_sym, self.tau_vag)
            j = np.arange(len(data))
            ok = self._history_ok(data, j - tmax)
            jm = j[ok]
            xs, xv = self._drive(data)
            trip = np.stack([rr[jm], xs[jm - self.tau_sym], xv[jm - self.tau_vag]], axis=1)
            uniq, inverse, counts = np.unique(trip, axis=0, return_inverse=True, return_counts=True)
            sens_s, a = np.unique(trip[:, 1], return_inverse=True)
            sens_v, b = np.unique(trip[:, 2], return_inverse=True)
            tables = GroupTables.build(trip[:, 0], a, b, half)
            prep = _Prepared(
                kind,
                len(data) - n0,
                jm - n0,
                inverse.ravel(),
                counts,
                uniq[:, 0],
                half,
                uniq[:, 1],
                uniq[:, 2],
                None,
                tables,
                np.log(sens_s),
                np.log(sens_v),
            )
        else:
            start = times - rr
            chans = []
            for tau in (self.tau_sym, self.tau_vag):
                m0 = np.searchsorted(times, start - tau, side="right") - 1
                # pieces up to w = RR + half: a censored bin's upper edge may pass a breakpoint
                m1 = np.searchsorted(times, times + half - tau, side="left") - 1
                m1 = np.minimum(m1, np.arange(len(data)) - 1)
                chans.append((m0, m1, tau))
            ok = self._history_ok(data, chans[0][0]) & self._history_ok(data, chans[1][0])
            ok[:n0] = False
            jm = np.flatnonzero(ok)
            bps, m0s = [], []
            for m0, m1, tau in chans:
                m0, m1 = m0[jm], m1[jm]
                k = np.arange(max(int(np.max(m1 - m0, initial=0)), 1))
                idx = m0[:, None] + 1 + k
                bp = times[np.minimum(idx, len(data) - 1)] + tau - start[jm, None]
                bps.append(np.where(idx <= m1[:, None], bp, np.inf))
                m0s.append(m0)
            starts, idx_s, idx_v = _pieces.merge_breakpoints(bps[0], m0s[0], bps[1], m0s[1])
            prep = _Prepared(
                kind,
                len(data) - n0,
                jm - n0,
                np.arange(jm.size),
                np.ones(jm.size),
                rr[jm],
                half,
                rr[idx_s],
                rr[idx_v],
                starts,
            )
        self._cache = (data, prep)
        return prep

    # ----------------------------------------------------------------- likelihood
    def _distinct_logp(self, p, prep) -> np.ndarray:
        """log-likelihood of each distinct modelled row, shape (B, K)."""
        r, h = prep.r, prep.half
        if self.delay_unit == "beats":
            lam = self._lam(p, prep.sensed_s, prep.sensed_v, 1)
            T = self._T(p, 1)
            kern, extra = self._kernel(p, 1)
            if prep.kind == "censored":
                lo = np.maximum(r - h, 0.0)[None, :]
                return kern.log_bin_prob(lo, (r + h)[None, :], lam, T, *extra)
            return kern.logpdf(r, lam, T, *extra)
        B = p["sym"].shape[0]
        out = np.empty((B, r.size))
        chunk = _CHUNK // _RANDOM_COST if self._kappas else _CHUNK
        step = max(1, chunk // max(1, B * prep.starts.shape[1]))
        T = self._T(p, 1)
        kern, extra = self._kernel(p, 1)
        for a in range(0, r.size, step):
            sl = slice(a, a + step)
            lam = self._lam(p, prep.sensed_s[sl], prep.sensed_v[sl], 2)
            st = prep.starts[sl]
            if prep.kind == "censored":
                out[:, sl] = kern.log_bin_prob(r[sl] - h, r[sl] + h, st, lam, T, *extra)
            else:
                out[:, sl] = kern.logpdf(r[sl], st, lam, T, *extra)
        return out

    def log_likelihood(
        self, theta, data, *, pointwise: bool = False, method: str = "auto"
    ) -> np.ndarray:
        """Conditional log-likelihood given the first intervals (see the module docstring).

        Parameters
        ----------
        theta : array_like (..., ndim) or dict
        data : RRSeries
        pointwise : bool
            Per-interval terms, shape (..., len(data) - n_conditioning), 0 at intervals that
            are conditioned on (:meth:`modelled`).
        method : {"auto", "direct"}
            ``auto`` sums, for ``beats`` delays and fixed thresholds, by the grouped sufficient
            statistics of ``_grouped``: dense tables (O(#distinct sensed pairs) per theta row)
            when the data are quantised enough for them to fit, else their sparse form
            (O(#distinct sensed pairs + #distinct (RR, sensed pair) triples) per row, with a
            few multiply-adds per triple); ``direct`` evaluates Eq. 16 once per distinct
            triple. Pointwise terms always take ``direct``.

        Returns
        -------
        ndarray, shape theta.shape[:-1]; -inf for rows outside the support.
        """
        if method not in ("auto", "direct"):
            raise BadInput(f"method={method!r}; choose 'auto' or 'direct'")
        prep = self._prepare(data)
        batch, p, ok = self._rows(theta)
        fast = prep.groups is not None and not self._kappas
        if not pointwise and method == "auto" and fast:
            col = {k: v[:, None] for k, v in p.items()}
            (rs, rv), (ss, sv) = self._ref, self._sign
            ls = col["sym"] * expit(ss * col["beta_sym"] * (prep.log_s - np.log(col[rs])))
            lv = col["parasym"] * expit(sv * col["beta_vag"] * (prep.log_v - np.log(col[rv])))
            total = prep.groups.log_likelihood(ls, col["lam_int"], lv, self._T(p, 0))
            return np.where(ok, total, -np.inf).reshape(batch)
        logp = self._distinct_logp(p, prep)
        if pointwise:
            out = np.zeros((logp.shape[0], prep.n_out))
            out[:, prep.cols] = logp[:, prep.inverse]
            out[~ok] = -np.inf
            return out.reshape(*batch, prep.n_out)
        total = np.sum(logp * prep.counts, axis=-1)
        return np.where(ok, total, -np.inf).reshape(batch)

    def pit(self, theta, data, *, rng=None) -> np.ndarray:
        """Time-rescaled u_k = F(RR_k | history) of the modelled intervals, shape (..., M).

        Under ``censored`` the randomised PIT u = F(r - d/2) + V (F(r + d/2) - F(r - d/2)),
        V ~ U(0, 1), which is exactly Uniform(0, 1) under the model.
        """
        prep = self._prepare(data)
        batch, p, ok = self._rows(theta)
        if not ok.all():
            raise BadInput(f"pit: theta row(s) {np.flatnonzero(~ok).tolist()} outside support")
        r, h = prep.r, prep.half
        T = self._T(p, 1)
        kern, extra = self._kernel(p, 1)
        lo_r, hi_r = np.maximum(r - h, 0.0)[None, :], (r + h)[None, :]
        if self.delay_unit == "beats":
            lam, pieces = self._lam(p, prep.sensed_s, prep.sensed_v, 1), ()
        else:
            lam, pieces = self._lam(p, prep.sensed_s, prep.sensed_v, 2), (prep.starts,)
        lo = kern.cdf(lo_r, *pieces, lam, T, *extra)
        mass = np.exp(kern.log_bin_prob(lo_r, hi_r, *pieces, lam, T, *extra)) if h else 0.0
        lo = lo[:, prep.inverse]
        if h:
            lo = lo + mass[:, prep.inverse] * as_rng(rng).random(lo.shape)
        return lo.reshape(*batch, lo.shape[-1])

    # ----------------------------------------------------------------- simulation
    def _start_history(self, p, history):
        """History RR (H,) to continue from: given, or intervals of the mean RR [30] of the
        rates at sensed RR = RRref (S = V = 1/2) when ``history`` is None."""
        need = self.tau_sym if self.delay_unit == "beats" else 0
        need = max(need, self.tau_vag if self.delay_unit == "beats" else 0)
        if history is not None:
            h = getattr(history, "rr", history)
            h = np.asarray(h, dtype=np.float64)
            if h.ndim != 1 or not np.all(np.isfinite(h)) or np.any(h <= 0):
                raise BadInput("history must be a 1-D array (or RRSeries) of positive RR")
            if self.delay_unit == "beats":
                if h.size < need:
                    raise BadInput(f"history has {h.size} intervals; the delays need {need}")
                return h[-need:]
            span = max(self.tau_sym, self.tau_vag)
            back = np.cumsum(h[::-1])
            k = int(np.searchsorted(back, span, side="right")) + 2
            if back[-1] - h[0] <= span:
                raise BadInput(f"history lasts {back[-1]:.3f} s; the delays need > {span} s")
            return h[-k:]
        lam = np.array([np.mean(p["sym"]) / 2, np.mean(p["lam_int"]), np.mean(p["parasym"]) / 2])
        T = np.array([np.mean(p[k]) for k in ("T_sym", "T_int", "T_vag")])
        x0 = (1.0 + lam @ T) / lam.sum()
        if self.delay_unit == "beats":
            return np.full(need, x0)
        return np.full(int(np.ceil(max(self.tau_sym, self.tau_vag) / x0)) + 2, x0)

    def simulate(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """Simulate ``n`` RR intervals after ``history``.

        Parameters
        ----------
        theta : array_like (ndim,) or (m, ndim), or dict
        n : int
        rng : None, int or Generator
        history : RR array or RRSeries, optional
            Observed intervals to continue from (posterior-predictive runs). Without it the run
            starts from constant intervals of the mean RR [30] at sensed RR = RRref; discard a
            burn-in if stationarity matters.
        resolution : float, optional
            Round the beat times to multiples of it (as sample-index annotations are); the
            model itself senses the exact intervals.

        Returns
        -------
        RRSeries for one theta row; a list of RRSeries for a 2-D theta (as ConstantRates).
        :meth:`simulate_array` gives the (..., n) array directly.
        """
        from ..records import RRSeries

        arr = self.as_theta(theta)
        if arr.ndim > 2:
            raise BadInput(f"simulate takes theta of shape (ndim,) or (m, ndim), got {arr.shape}")
        rr = self.simulate_array(arr, n, rng=rng, history=history, resolution=resolution)
        meta = {"simulated": self.config()}
        if rr.ndim == 1:
            return RRSeries.from_rr(rr, resolution=resolution, meta=meta)
        return [RRSeries.from_rr(x, resolution=resolution, meta=meta) for x in rr]

    def simulate_array(self, theta, n: int, *, rng=None, history=None, resolution=None):
        """As :meth:`simulate`, for any batch of theta rows at once, returning an array
        (..., n); the Python loop runs over beats only."""
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise BadInput(f"n={n!r} must be a positive integer")
        batch, p, ok = self._rows(theta)
        if not ok.all():
            raise BadInput(
                f"simulate: theta row(s) {np.flatnonzero(~ok).tolist()} are outside the support"
            )
        rng = as_rng(rng)
        hist = self._start_history(p, history)
        B, H = ok.size, hist.size
        buf = np.empty((B, H + n))
        buf[:, :H] = hist
        E = rng.standard_exponential((B, n))
        U = rng.random((B, n))
        T = self._T(p, 0)
        shape = self._shape(p, 0)
        rows = np.arange(B)
        if self.delay_unit == "beats":
            for k in range(n):
                j = H + k
                lam = self._lam(p, buf[:, j - self.tau_sym], buf[:, j - self.tau_vag], 0)
                buf[:, j] = self._draw(lam, E[:, k], U[:, k], T, rows, shape, rng)
        else:
            times = np.zeros((B, H + n))
            times[:, :H] = np.cumsum(hist)
            m0 = [
                np.full(B, np.searchsorted(times[0, :H], times[0, H - 1] - tau, "right") - 1)
                for tau in (self.tau_sym, self.tau_vag)
            ]
            for k in range(n):
                j = H + k
                s = times[:, j - 1]
                bps = []
                for c, tau in enumerate((self.tau_sym, self.tau_vag)):
                    while True:
                        adv = times[rows, m0[c] + 1] <= s - tau
                        if not adv.any():
                            break
                        m0[c] = m0[c] + adv
                    kk = np.arange(int(np.max(j - 1 - m0[c])))
                    idx = m0[c][:, None] + 1 + kk
                    bp = times[rows[:, None], np.minimum(idx, j - 1)] + tau - s[:, None]
                    bps.append(np.where(idx <= j - 1, bp, np.inf))
                starts, idx_s, idx_v = _pieces.merge_breakpoints(bps[0], m0[0], bps[1], m0[1])
                r2 = rows[:, None]
                lam = self._lam(p, buf[r2, idx_s], buf[r2, idx_v], 1)
                w, q = _pieces.invert(E[:, k], starts, lam)
                buf[:, j] = w + self._threshold(lam[rows, q], U[:, k], T, rows, shape, rng)
                times[:, j] = s + buf[:, j]
        out = buf[:, H:]
        if resolution is not None:
            if not resolution > 0:
                raise BadInput(f"resolution={resolution!r} must be > 0 seconds")
            beats = np.round(np.cumsum(out, axis=1) / resolution)
            out = np.diff(beats, axis=1, prepend=0.0) * resolution
            if np.any(out <= 0):
                raise BadInput(f"resolution={resolution} s merges beats; use a finer one")
        return out.reshape(*batch, n)

    @classmethod
    def _draw(cls, lam, E, U, T, rows, shape, rng):
        """One Eq. 16 interval per row: first spike at Exp(Lam), plus the threshold time."""
        return E / lam.sum(-1) + cls._threshold(lam, U, T, rows, shape, rng)

    @staticmethod
    def _threshold(lam, U, T, rows, shape, rng):
        """The winner's threshold time per row: origin i w.p. lam_i / Lam (rates at the first
        spike, from U ~ U(0, 1)), then fixed T_i or IG(T_i, kappa_i) drawn afresh."""
        ch = np.sum(U[:, None] * lam.sum(-1)[:, None] > np.cumsum(lam, -1)[:, :2], -1)
        return T[rows, ch] if shape is None else rng.wald(T[rows, ch], shape[rows, ch])
