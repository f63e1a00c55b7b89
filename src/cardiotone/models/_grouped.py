"""Fast Eq. 16 log-likelihood summed over intervals that share their rates in groups.

In Case III with delays in beats, interval k has Eq. 16 with rates set by its sensed pair
(RR_{k-tau_S}, RR_{k-tau_V}); quantised records have a few thousand distinct pairs ("groups").
Within a group the sufficient statistics of [26] apply: with f_i = lam_i exp(Lam (T_i - T_3))
and c_k = f_1 + ... + f_k, an RR in [T_k, T_{k+1}) contributes log c_k - Lam (r - T_3)
(density), and a sampling bin [r - h, r + h] lying inside [T_k, T_{k+1}] contributes
log c_k - log Lam - Lam (r - h - T_3) + log(1 - exp(-2 h Lam)) (censored). Counts and sums of
r per group and region come from cumulative tables over the distinct RR values, so the cost
per theta row is O(#groups), not O(N). Bins that straddle a threshold (at most a few values)
are evaluated by the ``_eq16`` kernels. Exact: agrees with per-interval evaluation to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _eq16

__all__ = ["GroupTables"]

MAX_TABLE = 5_000_000  # groups x distinct values above which the per-interval path is used


@dataclass(frozen=True)
class GroupTables:
    """Cumulative count and sum tables of RR values per group (data-only)."""

    values: np.ndarray  # (D,) distinct RR, ascending
    counts: np.ndarray  # (G, D) multiplicities
    cc: np.ndarray  # (G, D + 1) counts of values below index d
    cs: np.ndarray  # (G, D + 1) sums of values below index d
    half: float  # half bin width (0 for the density)
    by_value: tuple  # (indptr, groups, counts): per distinct value the groups holding it

    @classmethod
    def build(cls, r, group, n_groups: int, half: float) -> GroupTables | None:
        """Tables for RR ``r`` with group labels ``group``; None if they would be too big."""
        values, d = np.unique(r, return_inverse=True)
        if n_groups * (values.size + 1) > MAX_TABLE:
            return None
        counts = np.bincount(group * values.size + d, minlength=n_groups * values.size)
        counts = counts.reshape(n_groups, values.size).astype(np.float64)
        cc = np.zeros((n_groups, values.size + 1))
        cs = np.zeros((n_groups, values.size + 1))
        np.cumsum(counts, axis=1, out=cc[:, 1:])
        np.cumsum(counts * values, axis=1, out=cs[:, 1:])
        dd, gg = np.nonzero(counts.T)
        ptr = np.zeros(values.size + 1, dtype=np.intp)
        np.cumsum(np.bincount(dd, minlength=values.size), out=ptr[1:])
        return cls(values, counts, cc, cs, float(half), (ptr, gg, counts[gg, dd]))

    def log_likelihood(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """Sum of log-likelihoods over all intervals, shape (B,), for the group rates
        ``lam_s``, ``lam_v`` (B, G) and ``lam_i`` (B, 1), thresholds ``T`` (B, 3) with
        0 < T_1 < T_2 < T_3. (Channels are separate 2-D arrays: reductions over a trailing
        axis of 3 are slow in numpy.)"""
        v, h = self.values, self.half
        B = T.shape[0]
        T1, T2, T3 = (T[:, k : k + 1] for k in range(3))
        Lam = lam_s + lam_i + lam_v  # (B, G)
        c1 = lam_s * np.exp(Lam * (T1 - T3))
        c2 = c1 + lam_i * np.exp(Lam * (T2 - T3))
        c3 = c2 + lam_v
        D = v.size
        if h > 0:
            lower = np.searchsorted(v, T + h, side="left")
            upper = np.searchsorted(v, T[:, 1:] - h, side="right")
            below = np.searchsorted(v, T[:, 0] - h, side="right")
        else:
            lower = np.searchsorted(v, T, side="left")
            upper = lower[:, 1:]
            below = lower[:, 0]
        upper = np.maximum(np.column_stack([upper, np.full(B, D)]), lower)
        cc_t, cs_t = self.cc.T, self.cs.T  # (D + 1, G): rows gathered per theta row
        with np.errstate(divide="ignore", invalid="ignore"):
            # per-count constant of a censored bin; 0 for the density
            per = (np.log(-np.expm1(-2.0 * h * Lam)) - np.log(Lam) + Lam * h) if h > 0 else 0.0
            total = np.zeros((B, Lam.shape[1]))
            for k, c in enumerate((c1, c2, c3)):
                n = cc_t[upper[:, k]] - cc_t[lower[:, k]]
                sv = cs_t[upper[:, k]] - cs_t[lower[:, k]] - n * T3
                total += np.where(n > 0, n * (np.log(c) + per), 0.0) - Lam * sv
        total = total.sum(axis=1)
        total[np.any(cc_t[below] > 0, axis=-1)] = -np.inf
        if h > 0:
            total += self._straddling(lam_s, lam_i, lam_v, T)
        return total

    def _straddling(self, lam_s, lam_i, lam_v, T) -> np.ndarray:
        """Bins [v - h, v + h] that contain a threshold, by the Eq. 16 kernels."""
        v, h = self.values, self.half
        inside = (v[None, :, None] > T[:, None, :] - h) & (v[None, :, None] < T[:, None, :] + h)
        b_idx, d_idx = np.nonzero(np.any(inside, axis=-1))  # (row, value): a few per row
        out = np.zeros(T.shape[0])
        ptr, groups, cnts = self.by_value
        length = ptr[d_idx + 1] - ptr[d_idx]
        total = int(length.sum())
        if total == 0:
            return out
        first = np.repeat(ptr[d_idx], length)
        offset = np.arange(total) - np.repeat(np.cumsum(length) - length, length)
        pos = first + offset
        g, c = groups[pos], cnts[pos]
        b, d = np.repeat(b_idx, length), np.repeat(d_idx, length)
        lam = np.column_stack([lam_s[b, g], lam_i[b, 0], lam_v[b, g]])
        lp = _eq16.log_bin_prob(np.maximum(v[d] - h, 0.0), v[d] + h, lam, T[b])
        np.add.at(out, b, c * lp)
        return out
