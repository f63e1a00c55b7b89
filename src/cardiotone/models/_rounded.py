"""The exact likelihood of rounded beat times: a forward recursion over each beat's offset
inside its sample (MODELS.md, "Rounded beat times").

An annotator records beat k at sample s_k; the true time is t_k = (s_k + o_k) d with the offset
o_k in (-1/2, 1/2) and d the resolution. The recorded interval is R_k = (s_k - s_{k-1}) d and
the exact one X_k = R_k + (o_k - o_{k-1}) d, so neighbouring intervals share an offset. The
likelihood of a contiguous run of beats 0..n is

    P(s_1..s_n | s_0) = int do_0 ... do_n  prod_k d p_k(R_k + (o_k - o_{k-1}) d),   o_0 ~ U,

with p_k the model's conditional density of the exact interval k. It is evaluated forward:
with a_{k-1} the law of o_{k-1} given s_0..s_{k-1},

    c_k = P(s_k | s_0..s_{k-1})
        = int a_{k-1}(o) [F_k(R_k + (1/2 - o) d) - F_k(R_k - (1/2 + o) d)] do,

and log L = sum_k log c_k (the pointwise terms, one per interval). A cleaning gap restarts the
chain: the interval after a gap starts at a beat whose offset is again uniform.

Discretisation
--------------
The sample is cut into M cells of width h = 1/M (``cells``); a_k is kept as the mass of each
cell, and within the recursion the mass of source cell j sits at its centre c_j. The mass
moved from cell j to cell j' is then an exact CDF difference,

    T_m = F_k(R_k + (m + 1/2) h d) - F_k(R_k + (m - 1/2) h d),   m = j' - j,

so one interval needs the 2M - 1 bin probabilities of a grid of width h d around R_k (a
Toeplitz M x M transition) and M^2 operations per theta row. M = 1 is the ``censored``
likelihood (each interval's own bin, no coupling); M -> inf is the exact likelihood.

Error bound. Moving an offset by at most h/2 inside its cell moves the exact interval by at
most h d / 2, so every transition row changes in total (over its target cells) by at most
(h d / 2) V_k, where V_k is the total variation of p_k over [R_k - d, R_k + d]. Hence each
step's conditional probability has relative error at most

    eps_k = (h d / 2) V_k / min_o P(s_k | o_{k-1} = o),

a first-order bound (:func:`error_bound` evaluates its ingredients for a model on a grid). The
midpoint placement is symmetric, so the error is in fact of second order, O(h^2): measured on
300 simulated Case I intervals at 128 Hz with thresholds inside the data, the log-likelihood
error is 0.38 nat at M = 1 (censored), 0.025 at M = 4, 1.5e-3 at M = 16 and 2e-4 at M = 32
(tests/test_rounded.py checks the convergence against a brute-force nested quadrature).

The model supplies its law through ``log_bin_prob(lo, hi)``: log(F_k(hi) - F_k(lo)) for every
theta row and transition class k (the differences, not F itself, so that models evaluate
them without cancellation in the tails, as the censored kernels already do).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import BadInput

__all__ = [
    "CELLS",
    "bin_edges",
    "error_bound",
    "forward",
    "forward_numpy",
    "log_likelihood",
    "predictive_parts",
    "transitions",
]

CELLS = 8
"""Default number of offset cells per sample: log-likelihood error 3e-3 nat on 300 intervals
with thresholds inside the data (1e-5 per interval), far below a posterior's scale (1 nat)."""

_CHUNK = 1 << 21  # elements of the largest temporary in a transition evaluation


def _check_cells(cells) -> int:
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)) or cells < 1:
        raise BadInput(f"cells={cells!r} must be a positive integer")
    return int(cells)


def bin_edges(values, resolution: float, cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The 2M - 1 fine bins of each recorded interval: (lo, hi), each (K, 2M - 1), with
    lo = R + (m - 1/2) h d and hi = R + (m + 1/2) h d for m = -(M - 1) .. M - 1."""
    cells = _check_cells(cells)
    m = np.arange(-(cells - 1), cells, dtype=np.float64)
    H = resolution / cells
    v = np.asarray(values, dtype=np.float64)[:, None]
    return v + (m - 0.5) * H, v + (m + 0.5) * H


def transitions(
    log_bin_prob: Callable[[np.ndarray, np.ndarray], np.ndarray],
    values,
    resolution: float,
    *,
    cells: int = CELLS,
) -> tuple[np.ndarray, np.ndarray]:
    """Scaled Toeplitz transitions of every transition class.

    Parameters
    ----------
    log_bin_prob : callable
        ``log_bin_prob(lo, hi)`` with ``lo``, ``hi`` of shape (K, S) returns (B, K, S):
        log(F_k(hi) - F_k(lo)) for each of B theta rows and each class k (the row k of
        ``values``), where F_k is the CDF of the exact interval of class k.
    values : array (K,)
        Recorded interval of each class (s).
    resolution : float
        Sample width d (s).
    cells : int
        M, the offset cells per sample.

    Returns
    -------
    T : ndarray (B, K, 2M - 1)
        exp(log T_m - s_k): the transition entries scaled by their largest one per row and
        class (0 where the interval is impossible).
    scale : ndarray (B, K)
        s_k, the log of that largest entry (-inf where every entry is 0).
    """
    lo, hi = bin_edges(values, resolution, cells)
    logt = np.asarray(log_bin_prob(lo, hi), dtype=np.float64)
    scale = np.max(logt, axis=-1)
    safe = np.where(np.isfinite(scale), scale, 0.0)
    return np.exp(logt - safe[..., None]), scale


def forward(T: np.ndarray, scale: np.ndarray, index, restart) -> np.ndarray:
    """The forward recursion: log c_k for every theta row and interval, by the compiled
    kernel (numba; :func:`forward_numpy` is its numpy twin, tested equal to 1e-12).

    Parameters and result as :func:`forward_numpy`.
    """
    index = np.ascontiguousarray(index, dtype=np.int64)
    restart = np.ascontiguousarray(restart, dtype=np.bool_)
    T = np.ascontiguousarray(T, dtype=np.float64)
    scale = np.ascontiguousarray(scale, dtype=np.float64)
    if index.shape != restart.shape:
        raise BadInput(f"index {index.shape} and restart {restart.shape} differ in shape")
    out = np.empty((T.shape[0], index.size))
    _compiled()(T, scale, _geometric(T), index, restart, out)
    return out


def _geometric(T: np.ndarray) -> np.ndarray:
    """(B, K) True where the transition entries are geometric in m to 1e-13 relative: the
    exact-interval density is exponential across the whole window (no threshold within a
    sample of the recorded RR), so the transition has rank one and the kernel takes its
    O(M) form (the state after it no longer depends on the past)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        logt = np.log(T)
        m = np.arange(T.shape[-1])
        line = logt[..., :1] + m * (logt[..., 1:2] - logt[..., :1])
        return np.all(np.abs(logt - line) <= 1e-13, axis=-1)


def _forward_loops(T, scale, geometric, index, restart, out):
    """The recursion of :func:`forward_numpy` as plain loops, for numba to compile; a
    geometric (rank-one) transition t[jt + i] = t[jt] t[i] / t[0] costs O(M)."""
    B, _, width = T.shape
    M = (width + 1) // 2
    rev = np.empty(M)  # the state in reverse order: new[jt] = sum_i rev[i] T[jt + i]
    new = np.empty(M)
    for b in range(B):
        for k in range(index.size):
            if k == 0 or restart[k]:
                rev[:] = 1.0 / M
            t = T[b, index[k]]
            c = 0.0
            if geometric[b, index[k]]:
                acc = 0.0
                for i in range(M):
                    acc += rev[i] * t[i]
                acc /= t[0]
                for jt in range(M):
                    new[jt] = t[jt] * acc
                    c += new[jt]
            else:
                for jt in range(M):
                    acc = 0.0
                    for i in range(M):
                        acc += rev[i] * t[jt + i]
                    new[jt] = acc
                    c += acc
            if c > 0.0:
                out[b, k] = np.log(c) + scale[b, index[k]]
                for j in range(M):
                    rev[M - 1 - j] = new[j] / c
            else:
                out[b, k] = -np.inf
                rev[:] = 1.0 / M


_KERNEL = []


def _compiled():
    """The numba-compiled :func:`_forward_loops` (compiled on first use, cached on disk)."""
    if not _KERNEL:
        import numba

        _KERNEL.append(numba.njit(cache=True, nogil=True, fastmath=True)(_forward_loops))
    return _KERNEL[0]


def forward_numpy(T: np.ndarray, scale: np.ndarray, index, restart) -> np.ndarray:
    """The forward recursion (numpy): log c_k for every theta row and interval.

    Parameters
    ----------
    T, scale : from :func:`transitions`, (B, K, 2M - 1) and (B, K)
    index : int array (N,)
        Transition class of each interval.
    restart : bool array (N,)
        True where the interval starts at a beat whose offset is uniform in its sample (the
        first interval and every interval after a cleaning gap).

    Returns
    -------
    ndarray (B, N): log P(s_k | earlier beats of its contiguous run); -inf where impossible.
    """
    index = np.asarray(index)
    restart = np.asarray(restart, dtype=bool)
    B, _, width = T.shape
    M = (width + 1) // 2
    j = np.arange(M)
    toeplitz = j[None, :] - j[:, None] + (M - 1)  # [source j, target j'] -> m + M - 1
    out = np.empty((B, index.size))
    a = np.full((B, M), 1.0 / M)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (cls, fresh) in enumerate(zip(index.tolist(), restart.tolist(), strict=True)):
            if fresh:
                a[:] = 1.0 / M
            P = T[:, cls][:, toeplitz]  # (B, M, M)
            new = np.einsum("bj,bjk->bk", a, P)
            c = new.sum(axis=1)
            out[:, k] = np.log(c) + scale[:, cls]
            a = new / c[:, None]
            a[~(c > 0)] = 1.0 / M  # an impossible interval: -inf already, keep a valid state
    return out


def predictive_parts(T, scale, F0, index, restart) -> tuple[np.ndarray, np.ndarray]:
    """The one-step predictive law of each recorded interval given the beats before it, as
    the parts of a randomised PIT (numpy; the recursion of :func:`forward_numpy`).

    With a_{k-1} the filtered law of the start beat's offset (mass a_j at cell centre c_j),
    the recorded interval is below R_k with probability

        lower_k = sum_j a_j F_k(R_k - (1/2 + c_j) d) = sum_j a_j F_k(R_k - (j + 1/2) h d),

    the lower edges of the fine bins of :func:`bin_edges` (F there is F0 plus the bins below),
    and equal to R_k with probability mass_k = c_k; u_k = lower_k + V mass_k, V ~ U(0, 1), is
    then uniform and independent across k when the model holds (the discrete PIT of the
    recorded sample indices).

    Parameters
    ----------
    T, scale : from :func:`transitions`, (B, K, 2M - 1) and (B, K)
    F0 : ndarray (B, K)
        F_k at the lowest fine edge, R_k - (M - 1/2) h d.
    index, restart : as :func:`forward_numpy`

    Returns
    -------
    lower, mass : ndarray (B, N)
    """
    index = np.asarray(index)
    restart = np.asarray(restart, dtype=bool)
    B, _, width = T.shape
    M = (width + 1) // 2
    j = np.arange(M)
    toeplitz = j[None, :] - j[:, None] + (M - 1)
    lower, mass = np.empty((B, index.size)), np.empty((B, index.size))
    a = np.full((B, M), 1.0 / M)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        w = np.exp(np.where(np.isfinite(scale), scale, -np.inf))
        for k, (cls, fresh) in enumerate(zip(index.tolist(), restart.tolist(), strict=True)):
            if fresh:
                a[:] = 1.0 / M
            t = T[:, cls]
            # F at fine edges 0..M-1; source cell j sees edge M-1-j as its lower edge
            edges = F0[:, cls, None] + w[:, cls, None] * np.concatenate(
                [np.zeros((B, 1)), np.cumsum(t[:, : M - 1], axis=1)], axis=1
            )
            lower[:, k] = np.einsum("bj,bj->b", a, edges[:, ::-1])
            new = np.einsum("bj,bjk->bk", a, t[:, toeplitz])
            c = new.sum(axis=1)
            mass[:, k] = c * w[:, cls]
            a = new / c[:, None]
            a[~(c > 0)] = 1.0 / M
    return np.clip(lower, 0.0, 1.0), mass


def log_likelihood(
    log_bin_prob, values, index, restart, resolution: float, *, cells: int = CELLS
) -> np.ndarray:
    """Pointwise log-likelihood (B, N) of rounded beat times: :func:`transitions` of the
    classes ``values`` then :func:`forward` over the intervals (``index`` maps each interval
    to its class; ``restart`` marks the intervals starting after a gap, and the first)."""
    if not resolution > 0:
        raise BadInput(f"the rounded likelihood needs a resolution > 0, got {resolution!r}")
    T, scale = transitions(log_bin_prob, values, resolution, cells=cells)
    return forward(T, scale, index, restart)


def error_bound(pdf, values, resolution: float, *, cells: int = CELLS, points: int = 2001):
    """Ingredients of the first-order error bound eps_k of the module docstring, per class.

    ``pdf(x)`` with x (K, S) returns p_k(x) (B, K, S). Returns eps (B, K): (h d / 2) V_k /
    min_o P(s_k | o), with V_k the total variation of p_k on a grid of ``points`` over
    [R_k - d, R_k + d] (a lower estimate of V_k when p_k jumps between grid points) and the
    minimum over o on the same grid of the exact bin probability, by the trapezoid rule.
    """
    cells = _check_cells(cells)
    v = np.asarray(values, dtype=np.float64)[:, None]
    u = np.linspace(-1.0, 1.0, points)
    p = np.asarray(pdf(v + u * resolution), dtype=np.float64)  # (B, K, S)
    tv = np.sum(np.abs(np.diff(p, axis=-1)), axis=-1)
    # P(s_k | o) = d * int_{-1/2}^{1/2} p(R + (o' - o) d) do' for o on the grid of u
    du = u[1] - u[0]
    half = (points - 1) // 4  # grid steps in half a sample
    cum = np.concatenate(
        [np.zeros(p.shape[:-1] + (1,)), np.cumsum(0.5 * (p[..., 1:] + p[..., :-1]) * du, -1)],
        axis=-1,
    )
    centres = np.arange(half, points - half)
    prob = resolution * (cum[..., centres + half] - cum[..., centres - half])
    with np.errstate(divide="ignore", invalid="ignore"):
        return 0.5 * resolution / cells * tv / prob.min(axis=-1)
