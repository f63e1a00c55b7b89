"""Fast Eq. 16 log-likelihood summed over intervals that share their rates in groups.

In Case III with delays in beats, interval k has Eq. 16 with rates set by its sensed pair
(RR_{k-tau_S}, RR_{k-tau_V}); quantised records have ~100 distinct sensed values per channel
and a few thousand distinct pairs ("groups"). Within a group the sufficient statistics of [26]
apply: with f_i = lam_i exp(Lam (T_i - T_3)) and c_k = f_1 + ... + f_k, an RR in
[T_k, T_{k+1}) contributes log c_k - Lam (r - T_3) (density), and a sampling bin [r - h, r + h]
lying inside [T_k, T_{k+1}] contributes log c_k - log Lam - Lam (r - h - T_3)
+ log(1 - exp(-2 h Lam)) (censored). Counts and sums of r per group and region come from
cumulative tables over the distinct RR values, so the cost per theta row is O(#groups), not
O(N). Since Lam = lam_S(a) + lam_I + lam_V(b) for the group of sensed values (a, b), every
exponential factorises into per-value factors (computed on the ~100 values, then gathered),
and log c_1 = log lam_S + Lam (T_1 - T_3) needs no logarithm per group. Bins that straddle a
threshold (at most a few values) are evaluated by the ``_eq16`` kernels. Exact: agrees with
per-interval evaluation to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _eq16

__all__ = ["GroupTables"]

MAX_TABLE = 5_000_000  # groups x distinct values above which the per-interval path is used
CHUNK = 2**15  # elements of the (rows, G) temporaries evaluated at once (memory-bound)


@dataclass(frozen=True)
class GroupTables:
    """Cumulative count and sum tables of RR values per group (data-only)."""

    values: np.ndarray  # (D,) distinct RR, ascending
    ga: np.ndarray  # (G,) sensed sympathetic value of each group (label in 0..A-1)
    gb: np.ndarray  # (G,) sensed vagal value of each group (label in 0..V-1)
    cc: np.ndarray  # (D + 1, G) counts of values below index d
    cs: np.ndarray  # (D + 1, G) sums of values below index d
    half: float  # half bin width (0 for the density)
    by_value: tuple  # (indptr, groups, counts): per distinct value the groups holding it

    @property
    def n_groups(self) -> int:
        return self.ga.size

    @classmethod
    def build(cls, r, a, b, half: float) -> GroupTables | None:
        """Tables for RR ``r`` whose sensed values have labels ``a`` (sympathetic) and ``b``
        (vagal), non-negative integers; None if the tables would be too big."""
        values, d = np.unique(r, return_inverse=True)
        pairs, group = np.unique(np.stack([a, b], axis=1), axis=0, return_inverse=True)
        n_groups = len(pairs)
        if n_groups * (values.size + 1) > MAX_TABLE:
            return None
        counts = np.bincount(group.ravel() * values.size + d, minlength=n_groups * values.size)
        counts = counts.reshape(n_groups, values.size).astype(np.float64)
        cc = np.zeros((values.size + 1, n_groups))
        cs = np.zeros((values.size + 1, n_groups))
        np.cumsum(counts.T, axis=0, out=cc[1:])
        np.cumsum(counts.T * values[:, None], axis=0, out=cs[1:])
        dd, gg = np.nonzero(counts.T)
        ptr = np.zeros(values.size + 1, dtype=np.intp)
        np.cumsum(np.bincount(dd, minlength=values.size), out=ptr[1:])
        return cls(values, pairs[:, 0], pairs[:, 1], cc, cs, float(half), (ptr, gg, counts[gg, dd]))

    def log_likelihood(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """Sum of log-likelihoods over all intervals, shape (B,), for the rates ``lam_s``
        (B, A) and ``lam_v`` (B, V) at the distinct sensed values, ``lam_i`` (B, 1) and
        thresholds ``T`` (B, 3). Rows must satisfy 0 < T_1 < T_2 < T_3, lam_s, lam_v >= 0 and
        lam_i > 0; other rows give meaningless values (the caller masks them).

        Per group, with n_k, N = n_1 + n_2 + n_3 the counts and S the sum of RR in the three
        regions, the terms of the module docstring add up to
        n_1 log lam_S + n_2 log c_2 + n_3 log c_3 + Lam (n_1 (T_1 - T_3) + N T_3 - S)
        (+ N (log(1 - exp(-2 h Lam)) - log Lam + h Lam) when censored)."""
        rows = max(1, CHUNK // self.n_groups)  # a row block's (rows, G) arrays stay in cache
        total = np.concatenate(
            [
                self._regions(
                    lam_s[i : i + rows], lam_i[i : i + rows], lam_v[i : i + rows], T[i : i + rows]
                )
                for i in range(0, T.shape[0], rows)
            ]
        )
        if self.half > 0:
            total += self._straddling(lam_s, lam_i, lam_v, T)
        return total

    def _regions(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """:meth:`log_likelihood` without the straddling bins, for one block of rows."""
        v, h, ga, gb = self.values, self.half, self.ga, self.gb
        B, D = T.shape[0], v.size
        T1, T2, T3 = (T[:, k : k + 1] for k in range(3))
        if h > 0:
            lower = np.searchsorted(v, T + h, side="left")
            upper = np.searchsorted(v, T[:, 1:] - h, side="right")
            below = np.searchsorted(v, T[:, 0] - h, side="right")
        else:
            lower = np.searchsorted(v, T, side="left")
            upper = lower[:, 1:]
            below = lower[:, 0]
        upper = np.maximum(np.column_stack([upper, np.full(B, D)]), lower)
        cc, cs = self.cc, self.cs
        n1, n2, n3 = (cc[upper[:, k]] - cc[lower[:, k]] for k in range(3))  # (B, G) each
        N = n1 + n2
        N += n3
        lin = cs[lower[:, 0]]  # becomes n_1 (T_1 - T_3) + N T_3 - S
        for k in range(3):
            lin -= cs[upper[:, k]]
            if k:
                lin += cs[lower[:, k]]
        lin += N * T3
        lin += n1 * (T1 - T3)
        # exp(Lam (T_k - T_3)) factorises into per-value factors of lam_S, lam_I + lam_V;
        # np.take keeps the (B, G) arrays C-ordered (x[:, idx] returns them F-ordered)
        lam_vi = lam_v + lam_i
        lv = np.take(lam_v, gb, axis=1)
        Lam = np.take(lam_s, ga, axis=1) + np.take(lam_vi, gb, axis=1)
        c2 = np.take(lam_s * np.exp(lam_s * (T1 - T3)), ga, axis=1)  # c_1, then c_2
        c2 *= np.take(np.exp(lam_vi * (T1 - T3)), gb, axis=1)
        f2 = np.take(np.exp(lam_s * (T2 - T3)), ga, axis=1)
        f2 *= np.take(lam_i * np.exp(lam_vi * (T2 - T3)), gb, axis=1)
        c2 += f2
        zero = lam_s == 0  # denervated: log lam_S = -inf, allowed where n_1 = 0
        with np.errstate(divide="ignore", invalid="ignore"):
            total = lin
            total *= Lam
            total += n1 * np.take(np.log(np.where(zero, 1.0, lam_s)), ga, axis=1)
            total += n2 * np.log(c2)
            c2 += lv  # c_3
            total += n3 * np.log(c2)
            if h > 0:  # per-count constant of a censored bin
                per = np.log(-np.expm1(-2.0 * h * Lam) / Lam)
                per += h * Lam
                total += N * per
        total = total.sum(axis=1)
        if zero.any():
            total[np.any((n1 > 0) & np.take(zero, ga, axis=1), axis=1)] = -np.inf
        total[below > 0] = -np.inf  # some RR lies below T_1 (every value is in some group)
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
