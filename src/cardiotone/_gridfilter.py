"""The point-mass grid filter of :func:`cardiotone.track`: the state grid, the walk as
diffusion on it, compiled forward filtering and backward smoothing, and posterior quantiles.

The forward and backward recursions run per interval over a (n1, n2, n3) grid (unit axes for
fewer tracked parameters; the walk is one matrix product per axis); they are compiled with
numba (a per-step numpy loop spent ~45 us per interval in interpreter overhead on a 20 x 20
grid, which the marginal-likelihood search repeats hundreds of times). Tests hold them equal to
enumeration over all state paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .errors import BadInput
from .trackresult import QUANTILES

__all__ = ["Grid", "axis_scales", "backward", "edge_mass", "forward", "initial_law", "make_grid",
           "quantiles", "walk_kernels"]  # fmt: skip


@dataclass
class Grid:
    """The state grid: axes (log values) of the tracked parameters and the theta rows."""

    axes: list  # per tracked parameter, (n,) log values
    rows: np.ndarray  # (G, ndim) theta at every grid point (C order over the axes)
    derived: dict  # name -> (G,) values at the grid points

    @property
    def shape(self) -> tuple:
        return tuple(a.size for a in self.axes) + (1,) * (3 - len(self.axes))


def walk_kernels(axes, sigma):
    """Column-stochastic walk matrices K[i, i'] = P(z_i | z_i') on each axis: the Gaussian
    walk of variance sigma^2 per beat as diffusion on the grid, K = expm(sigma^2 / 2 * D2)
    with D2 the second-difference operator (spacing h, reflecting ends). It keeps the
    variance sigma^2 per step however small sigma is against h (a sampled Gaussian kernel
    would round a walk narrower than a cell to standing still). Identity padding to three
    axes."""
    out = []
    for ax, s in zip(axes, sigma, strict=True):
        n = ax.size
        h = (ax[-1] - ax[0]) / (n - 1)
        D2 = (np.diag(np.full(n - 1, 1.0), 1) + np.diag(np.full(n - 1, 1.0), -1)
              - 2.0 * np.eye(n))  # fmt: skip
        D2[0, 0] = D2[-1, -1] = -1.0
        lam, V = np.linalg.eigh(D2 / h**2)
        K = (V * np.exp(0.5 * s**2 * lam)) @ V.T
        K = np.clip(K, 0.0, None)
        out.append(K / K.sum(axis=0, keepdims=True))
    while len(out) < 3:
        out.append(np.ones((1, 1)))
    return out


@numba.njit(cache=True, nogil=True)
def _walk(a, A1, A2, A2T, A3T):
    """new[i, j, l] = sum A1[i, i'] A2[j, j'] A3[l, l'] a[i', j', l'] on the (n1, n2, n3) grid
    (``a`` flat; A2T, A3T the transposes): one matrix product per axis, none on a unit axis."""
    n1, n2, n3 = A1.shape[0], A2.shape[0], A3T.shape[0]
    t = A1 @ a.reshape(n1, n2 * n3)
    if n3 == 1:
        return (t @ A2T).ravel()
    t = t.reshape(n1, n2, n3)
    out = np.empty((n1, n2, n3))
    for i in range(n1):
        out[i] = A2 @ np.ascontiguousarray(t[i])
    return (out.reshape(n1 * n2, n3) @ A3T).ravel()


@numba.njit(cache=True, nogil=True)
def _forward_nb(alpha, Lt, K1, K2, K2T, K3T):
    n, G = Lt.shape
    pred = np.empty((n, G))
    filt = np.empty((n, G))
    a = alpha.copy()
    logml = 0.0
    for k in range(n):
        pf = _walk(a, K1, K2, K2T, K3T)
        m = -np.inf
        for g in range(G):
            m = max(m, Lt[k, g])
        if m == -np.inf:
            return pred, filt, -np.inf
        tot = 0.0
        for g in range(G):
            pred[k, g] = pf[g]
            w = pf[g] * np.exp(Lt[k, g] - m)
            filt[k, g] = w
            tot += w
        if not tot > 0.0:
            return pred, filt, -np.inf
        logml += m + np.log(tot)
        for g in range(G):
            filt[k, g] /= tot
        a = filt[k].copy()
    return pred, filt, logml


def _contiguous(*arrays):
    return tuple(np.ascontiguousarray(x, dtype=np.float64) for x in arrays)


def forward(alpha, L, K):
    """Filter through a block: alpha (G,) the filtered law before the block, L (G, n) the
    log-likelihood terms (0 where conditioned on), K the three walk matrices of
    :func:`walk_kernels`. Returns the predictive laws (n, G), the filtered laws (n, G) and the
    block's log marginal likelihood (-inf, with the laws left partly unset, once an interval
    has probability 0 at every grid point)."""
    K1, K2, K3 = K
    return _forward_nb(*_contiguous(alpha, L.T, K1, K2, K2.T, K3.T))


@numba.njit(cache=True, nogil=True)
def _backward_nb(beta, Lt, filt, K1T, K2T, K2, K3):
    n, G = Lt.shape
    gamma = np.empty((n, G))
    b = beta.copy()
    w = np.empty(G)
    for k in range(n - 1, -1, -1):
        tot = 0.0
        for g in range(G):
            gamma[k, g] = filt[k, g] * b[g]
            tot += gamma[k, g]
        for g in range(G):
            gamma[k, g] /= tot
        m = -np.inf
        for g in range(G):
            m = max(m, Lt[k, g])
        for g in range(G):
            w[g] = np.exp(Lt[k, g] - m) * b[g]
        bb = _walk(w, K1T, K2T, K2, K3)
        b = bb / bb.max()
    return gamma, b


def backward(beta, L, filt, K):
    """Smooth a block backwards: beta (G,) the backward message after the block's last
    interval, L (G, n), filt (n, G) from :func:`forward`, K as there. Returns the smoothed
    laws (n, G) and the message before the block."""
    K1, K2, K3 = K
    return _backward_nb(*_contiguous(beta, L.T, filt, K1.T, K2.T, K2, K3))


def quantiles(gamma, grid: Grid, names):
    """(len(names), n, 3) posterior quantiles from the smoothed laws gamma (n, G)."""
    n = gamma.shape[0]
    out = np.empty((len(names), n, len(QUANTILES)))
    qs = np.asarray(QUANTILES)
    for j, name in enumerate(names):
        if j < len(grid.axes):  # a tracked axis: interpolate the marginal CDF between cells
            ax = grid.axes[j]
            others = tuple(1 + i for i in range(3) if i != j)
            marg = gamma.reshape(n, *grid.shape).sum(axis=others)
            h = np.diff(ax).mean() if ax.size > 1 else 1.0
            edges = np.concatenate([[ax[0] - h / 2], ax + h / 2])
            cdf = np.concatenate([np.zeros((n, 1)), np.cumsum(marg, axis=1)], axis=1)
            for i, q in enumerate(qs):
                pos = np.clip((cdf < q).sum(axis=1) - 1, 0, ax.size - 1)
                lo, hi = cdf[np.arange(n), pos], cdf[np.arange(n), pos + 1]
                frac = np.where(hi > lo, (q - lo) / np.where(hi > lo, hi - lo, 1.0), 0.5)
                z = edges[pos] + np.clip(frac, 0, 1) * h
                out[j, :, i] = np.exp(np.clip(z, ax[0], ax[-1]))  # inside the grid's range
        else:  # a derived function of the grid point
            f = grid.derived[name]
            order = np.argsort(f, kind="stable")
            cum = np.cumsum(gamma[:, order], axis=1)
            for i, q in enumerate(qs):
                idx = np.minimum((cum < q).sum(axis=1), f.size - 1)
                out[j, :, i] = f[order][idx]
    return out


#: Points per tracked axis on which the model's support is searched (see make_grid).
SUPPORT_PROBES = 2001


def _support_cut(model, static, c, a, b):
    """[a, b] (log values of parameter column c) cut to the run around the static value where
    theta, the other parameters static, is in the model's support (e.g. HistoryRates'
    jitter < T_sym / 6)."""
    z = np.linspace(a, b, SUPPORT_PROBES)
    rows = np.tile(static, (z.size, 1))
    rows[:, c] = np.exp(z)
    ok = np.asarray(model.support(rows), dtype=bool)
    i = int(np.argmin(np.abs(z - np.log(static[c]))))
    if not ok[i]:
        raise BadInput(f"the static estimate of {model.param_names[c]} is outside the support")
    bad = np.flatnonzero(~ok)
    below, above = bad[bad < i], bad[bad > i]
    return z[below[-1] + 1 if below.size else 0], z[above[0] - 1 if above.size else -1]


#: Times the axes of :func:`make_grid` are narrowed together before a grid is refused.
NARROWINGS = 10
#: Step in log units of the second differences of :func:`axis_scales`.
SCALE_STEP = 0.01


def axis_scales(model, data, static, cols) -> np.ndarray:
    """Width scale of each tracked axis: min(1, s_j), with s_j = 1 / sqrt(I_j) the sd of
    log theta_j that one interval tells apart (I_j the observed Fisher information of log
    theta_j per modelled interval of ``data`` at ``static``, by a central second difference).

    Why: a grid must be fine against what one interval resolves, since the one-step
    predictive law is a mixture over the grid points. A rate's log is barely resolved by one
    interval (s_j >= 1: the axis keeps +-span log units), a threshold's to about jitter / T
    (nsr001: 0.02, so +-2.5 log units would put the points 30 ms apart against a 16 ms jitter
    and leave the threshold's movement between two of them). A parameter whose second
    difference is not finite or not negative keeps scale 1."""
    n = max(int(np.sum(model.modelled(data))), 1)
    out = np.ones(len(cols))
    for j, c in enumerate(cols):
        rows = np.tile(static, (3, 1))
        rows[:, c] = static[c] * np.exp(np.array([-SCALE_STEP, 0.0, SCALE_STEP]))
        if not np.all(model.support(rows)):
            continue
        ll = np.asarray(model.log_likelihood(rows, data), dtype=np.float64)
        info = -(ll[0] - 2 * ll[1] + ll[2]) / SCALE_STEP**2 / n
        if np.isfinite(info) and info > 1.0:
            out[j] = 1.0 / np.sqrt(info)
    return out


def make_grid(model, pri, static, cols, tracked, n, span, scales=None) -> Grid:
    """The grid: per tracked parameter, ``n`` log-spaced points over +-``span`` times its
    axis scale (:func:`axis_scales`; None: 1) around its static value, cut to its prior's
    support and to the model's support along that axis (the other parameters static). Where
    the cut axes still leave grid points outside the support (tracked parameters constraining
    each other: HistoryRates' jitter < T_sym / 6 with T_sym and the jitter both tracked), all
    axes are narrowed together towards the static values, by factors of 0.8, until every
    point is inside (at most NARROWINGS times, then refused)."""
    bounds = []
    scales = np.ones(len(cols)) if scales is None else scales
    for c, name, w in zip(cols, tracked, scales, strict=True):
        lo, hi = (float(v) for v in pri[name].support())
        centre = np.log(static[c])
        a = max(centre - span * w, np.log(max(lo, 1e-12)))
        b = min(centre + span * w, np.log(hi) if np.isfinite(hi) else np.inf)
        bounds.append((centre, *_support_cut(model, static, c, a, b)))
    for k in range(NARROWINGS + 1):
        f = 0.8**k
        axes = [np.linspace(m + f * (a - m), m + f * (b - m), n) for m, a, b in bounds]
        mesh = np.meshgrid(*axes, indexing="ij")
        rows = np.tile(static, (mesh[0].size, 1))
        for c, m in zip(cols, mesh, strict=True):
            rows[:, c] = np.exp(m.ravel())
        if np.all(model.support(rows)):
            break
    else:
        raise BadInput(
            f"the grid of {' x '.join(tracked)} leaves the model's support where they move "
            "together; track fewer of them, or a narrower span"
        )
    der = {}
    for name, val in model.derived(rows).items():
        val = np.asarray(val, dtype=np.float64)
        if val.shape == (rows.shape[0],) and np.ptp(val) > 1e-12 * max(1, np.abs(val).max()):
            der[name] = val
    return Grid(axes, rows, der)


def initial_law(g: Grid, static, cols) -> np.ndarray:
    """The filter's law at a segment start: N(log phi, 1) per tracked axis on the grid."""
    w = np.ones(g.rows.shape[0])
    for c in cols:
        w *= np.exp(-0.5 * (np.log(g.rows[:, c]) - np.log(static[c])) ** 2)
    return w / w.sum()


def edge_mass(state, g: Grid, tracked) -> dict:
    """Share of tracked intervals whose q05 or q95 sits in the outermost grid cell of each
    tracked axis (a trajectory pressed against the grid or prior edge)."""
    out = {}
    for j, ax in enumerate(g.axes):
        q = state.q[j]
        ok = np.isfinite(q[:, 1])
        h = np.diff(ax).mean() if ax.size > 1 else 0.0
        low = np.log(q[ok, 0]) < ax[0] + h / 2
        high = np.log(q[ok, 2]) > ax[-1] - h / 2
        out[tracked[j]] = {"low": float(np.mean(low)), "high": float(np.mean(high))}
    return out
