"""Fast Eq. 16 log-likelihood summed over intervals that share their rates in groups.

In Case III with delays in beats, interval k has Eq. 16 with rates set by its sensed pair
(RR_{k-tau_S}, RR_{k-tau_V}); quantised records have ~100 distinct sensed values per channel
and a few thousand distinct pairs ("groups"). Within a group the sufficient statistics of [26]
apply: with f_i = lam_i exp(Lam (T_i - T_3)) and c_k = f_1 + ... + f_k, an RR in
[T_k, T_{k+1}) contributes log c_k - Lam (r - T_3) (density), and a sampling bin [r - h, r + h]
lying inside [T_k, T_{k+1}] contributes log c_k - log Lam - Lam (r - h - T_3)
+ log(1 - exp(-2 h Lam)) (censored). So an RR r in region k of group g contributes
L_k[g] - Lam[g] r, where L_k depends on the rates and thresholds only. Since
Lam = lam_S(a) + lam_I + lam_V(b) for the group of sensed values (a, b), every exponential
factorises into per-value factors (computed on the ~100 values, then gathered), and
log c_1 = log lam_S + Lam (T_1 - T_3) needs no logarithm per group.

The counts and sums of r per group and region come in one of two forms:

dense
    cumulative tables over the distinct RR values, shape (#values + 1, #groups), so the cost
    per theta row is O(#groups), not O(N). Used while the tables have at most ``MAX_TABLE``
    cells: the real records' concentrated RR values give a few thousand groups.
sparse
    the nonzero (value, group) cells ("entries") with their counts, sorted by value: the
    entries of one region are a contiguous range, summed by two dot products of length
    #entries per region. Memory is O(#entries) and the cost per theta row
    O(#groups + #entries). Used when the dense tables would be too big, as on the widely
    spread simulated series of ``benchmarks/bench_scaling.py`` (2e4 groups x 340 values at
    N = 1e5, nearly one entry per interval).

Bins that straddle a threshold (at most a few values) are evaluated by the ``_eq16`` kernels.
Exact: agrees with per-interval evaluation to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _eq16

__all__ = ["GroupTables"]

MAX_TABLE = 5_000_000  # cells of a dense table, (distinct values + 1) x groups, at most
CHUNK = 2**15  # elements of the (rows, G) temporaries evaluated at once (memory-bound)


@dataclass(frozen=True)
class GroupTables:
    """Counts and sums of RR values per group, in the dense or the sparse form (data-only)."""

    values: np.ndarray  # (D,) distinct RR, ascending
    ga: np.ndarray  # (G,) sensed sympathetic value of each group (label in 0..A-1)
    gb: np.ndarray  # (G,) sensed vagal value of each group (label in 0..V-1)
    half: float  # half bin width (0 for the density)
    by_value: tuple  # (ptr, groups, counts): entries sorted by value, value d at ptr[d]:ptr[d+1]
    sums: np.ndarray  # (E,) count x value of each entry
    cc: np.ndarray | None  # dense: (D + 1, G) counts of values below index d; sparse: None
    cs: np.ndarray | None  # dense: (D + 1, G) sums of values below index d; sparse: None

    @property
    def n_groups(self) -> int:
        return self.ga.size

    @property
    def sparse(self) -> bool:
        """True when the dense tables would have more than MAX_TABLE cells."""
        return self.cc is None

    @classmethod
    def build(cls, r, a, b, half: float) -> GroupTables:
        """Tables for RR ``r`` whose sensed values have labels ``a`` (sympathetic) and ``b``
        (vagal), non-negative integers: the entries always, the dense tables if they fit."""
        values, d = np.unique(r, return_inverse=True)
        pairs, group = np.unique(np.stack([a, b], axis=1), axis=0, return_inverse=True)
        n_groups = len(pairs)
        keys, counts = np.unique(d.ravel() * n_groups + group.ravel(), return_counts=True)
        dd, gg = np.divmod(keys, n_groups)
        counts = counts.astype(np.float64)
        sums = counts * values[dd]
        ptr = np.zeros(values.size + 1, dtype=np.intp)
        np.cumsum(np.bincount(dd, minlength=values.size), out=ptr[1:])
        cc = cs = None
        if n_groups * (values.size + 1) <= MAX_TABLE:
            cc, cs = (_cumulative(x, dd, gg, values.size, n_groups) for x in (counts, sums))
        return cls(values, pairs[:, 0], pairs[:, 1], float(half), (ptr, gg, counts), sums, cc, cs)

    def log_likelihood(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """Sum of log-likelihoods over all intervals, shape (B,), for the rates ``lam_s``
        (B, A) and ``lam_v`` (B, V) at the distinct sensed values, ``lam_i`` (B, 1) and
        thresholds ``T`` (B, 3). Rows must satisfy 0 < T_1 < T_2 < T_3, lam_s, lam_v >= 0 and
        lam_i > 0; other rows give meaningless values (the caller masks them).

        Per group, with n_k, N = n_1 + n_2 + n_3 the counts and S the sum of RR in the three
        regions, the terms of the module docstring add up to
        n_1 L_1 + n_2 L_2 + n_3 L_3 - Lam S
        = n_1 log lam_S + n_2 log c_2 + n_3 log c_3 + Lam (n_1 (T_1 - T_3) + N T_3 - S)
        (+ N (log(1 - exp(-2 h Lam)) - log Lam + h Lam) when censored), with L_k of
        :meth:`_group_terms`; the dense form sums this over groups, the sparse form sums
        c_e (L_k[g_e] - Lam[g_e] r_e) over the entries of each region."""
        lower, upper, below = self._bounds(T)
        regions = self._sparse if self.sparse else self._dense
        rows = max(1, CHUNK // self.n_groups)  # a row block's (rows, G) arrays stay in cache
        blocks = [slice(i, i + rows) for i in range(0, T.shape[0], rows)]
        total = np.concatenate(
            [
                regions(*self._group_terms(lam_s[s], lam_i[s], lam_v[s], T[s]), lower[s], upper[s])
                for s in blocks
            ]
        )
        if self.half > 0:
            total += self._straddling(lam_s, lam_i, lam_v, T)
        total[below] = -np.inf  # some RR lies below T_1 (every value is in some group)
        return total

    def _bounds(self, T):
        """Value-index bounds ``lower``, ``upper`` (B, 3) of the RR of each region (bins that
        straddle a threshold left out) and whether some RR lies below T_1 (B,)."""
        v, h = self.values, self.half
        if h > 0:
            lower = np.searchsorted(v, T + h, side="left")
            upper = np.searchsorted(v, T[:, 1:] - h, side="right")
            below = np.searchsorted(v, T[:, 0] - h, side="right")
        else:
            lower = np.searchsorted(v, T, side="left")
            upper = lower[:, 1:]
            below = lower[:, 0]
        upper = np.maximum(np.column_stack([upper, np.full(T.shape[0], v.size)]), lower)
        return lower, upper, below > 0

    def _group_terms(self, lam_s, lam_i, lam_v, T):
        """Lam and (L_1, L_2, L_3) per group, (B, G) each: an RR r in region k of group g
        contributes L_k[g] - Lam[g] r, with L_1 = log lam_S + Lam T_1 + per and
        L_k = log c_k + Lam T_3 + per (k = 2, 3), where per = log((1 - exp(-2 h Lam)) / Lam)
        + h Lam when censored and 0 for the density. L_1 = -inf where lam_S = 0 (denervated)."""
        ga, gb = self.ga, self.gb
        T1, T2, T3 = (T[:, k : k + 1] for k in range(3))
        # exp(Lam (T_k - T_3)) factorises into per-value factors of lam_S, lam_I + lam_V;
        # np.take keeps the (B, G) arrays C-ordered (x[:, idx] returns them F-ordered)
        lam_vi = lam_v + lam_i
        Lam = np.take(lam_s, ga, axis=1) + np.take(lam_vi, gb, axis=1)
        # c_2 = exp(Lam (T_2 - T_3)) (lam_I + lam_S exp(Lam (T_1 - T_2))): the bracket is
        # >= lam_I > 0, so log c_2 stays finite where the exponential factor underflows (rates
        # of ~1e4 /s, which wide priors reach)
        inner = np.take(lam_s * np.exp(lam_s * (T1 - T2)), ga, axis=1)
        inner *= np.take(np.exp(lam_vi * (T1 - T2)), gb, axis=1)
        inner += lam_i
        base = Lam * T3  # Lam T_3 + per
        if self.half > 0:
            per = np.log(-np.expm1(-2.0 * self.half * Lam) / Lam)
            per += self.half * Lam
            base += per
        with np.errstate(divide="ignore"):
            L1 = np.take(np.log(lam_s), ga, axis=1)
        L1 += Lam * (T1 - T3)
        L1 += base
        L2 = np.log(inner)
        L2 += Lam * (T2 - T3)
        L2 += base
        c3 = np.take(np.exp(lam_s * (T2 - T3)), ga, axis=1)
        c3 *= np.take(np.exp(lam_vi * (T2 - T3)), gb, axis=1)
        c3 *= inner
        c3 += np.take(lam_v, gb, axis=1)
        with np.errstate(divide="ignore"):
            L3 = np.log(c3, out=c3)
        L3 += base
        # c_3 = 0 only where lam_V = 0 and c_2 underflowed: then c_3 = c_2
        L3 = np.where(np.isfinite(L3), L3, L2)
        return Lam, (L1, L2, L3)

    def _dense(self, Lam, L, lower, upper) -> np.ndarray:
        """Sum over groups of n_1 L_1 + n_2 L_2 + n_3 L_3 - Lam S from the cumulative tables."""
        cc, cs = self.cc, self.cs
        S = cs[upper[:, 0]] - cs[lower[:, 0]]
        for k in (1, 2):
            S += cs[upper[:, k]]
            S -= cs[lower[:, k]]
        total = np.multiply(S, Lam, out=S)
        np.negative(total, out=total)
        n1 = cc[upper[:, 0]] - cc[lower[:, 0]]
        L1 = L[0]
        dead = np.isneginf(L1)  # denervated (lam_S = 0): a -inf term only where n_1 > 0
        if dead.any():
            L1 = np.where(dead & (n1 == 0), 0.0, L1)
        total += n1 * L1
        for k in (1, 2):
            total += (cc[upper[:, k]] - cc[lower[:, k]]) * L[k]
        return total.sum(axis=1)

    def _sparse(self, Lam, L, lower, upper) -> np.ndarray:
        """Sum over the entries e of c_e L_k[g_e] - Lam[g_e] c_e r_e: sorted by value, the
        entries of region k are one contiguous range. c_e > 0, so L_1 = -inf (denervated)
        makes exactly the rows with region-1 entries -inf."""
        ptr, groups, counts = self.by_value
        start, stop = ptr[lower], ptr[upper]
        total = np.zeros(Lam.shape[0])
        for i in range(Lam.shape[0]):
            for k in range(3):
                sl = slice(start[i, k], stop[i, k])
                g = groups[sl]
                total[i] += counts[sl] @ np.take(L[k][i], g) - self.sums[sl] @ np.take(Lam[i], g)
        return total

    def _straddling(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """Bins [v - h, v + h] that contain a threshold, by the Eq. 16 kernels."""
        v, h = self.values, self.half
        inside = (v[None, :, None] > T[:, None, :] - h) & (v[None, :, None] < T[:, None, :] + h)
        b_idx, d_idx = np.nonzero(np.any(inside, axis=-1))  # (row, value): a few per row
        ptr, groups, cnts = self.by_value
        length = ptr[d_idx + 1] - ptr[d_idx]
        total = int(length.sum())
        if total == 0:
            return np.zeros(T.shape[0])
        first = np.repeat(ptr[d_idx], length)
        offset = np.arange(total) - np.repeat(np.cumsum(length) - length, length)
        pos = first + offset
        g, c = groups[pos], cnts[pos]
        b, d = np.repeat(b_idx, length), np.repeat(d_idx, length)
        lam = np.column_stack([lam_s[b, self.ga[g]], lam_i[b, 0], lam_v[b, self.gb[g]]])
        lp = _eq16.log_bin_prob(np.maximum(v[d] - h, 0.0), v[d] + h, lam, T[b])
        return np.bincount(b, weights=c * lp, minlength=T.shape[0])


def _cumulative(x, dd, gg, n_values: int, n_groups: int) -> np.ndarray:
    """(n_values + 1, n_groups) table: row d sums ``x`` over the entries (dd, gg) with value
    index below d."""
    table = np.zeros((n_values + 1, n_groups))
    table[dd + 1, gg] = x
    return np.cumsum(table, axis=0)
