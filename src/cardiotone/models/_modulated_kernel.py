"""Compiled per-interval likelihood kernel of Case II (:class:`.modulated.ModulatedRates`).

Interval k starts at t0_k = t_k - RR_k (t_k its closing beat). Channel i wins at waiting time
u = RR_k - T_i with density lambda_i(t0_k + u) exp(-Lambda(t0_k, u)), where
theta_j = om_j t0_k + phi_j and

    Lambda(t0, u) = sum_j lam_j [u + (a_j / om_j) (cos theta_j - cos(theta_j + om_j u))],
    lambda_i(t0 + u) = lam_i (1 + a_i sin(theta_i + om_i u)).

Every trigonometric value is formed by angle addition from tables, with no sine per (row,
interval): theta_j + om_j u = om_j t_k + (phi_j - om_j T_i) + om_j h x_n for a bin above T_i,
where the first angle depends on the interval only, the second on the theta row and the third on
the Gauss-Legendre node only (the frequencies are common to all rows). cos theta_j comes the
same way from om_j t0_k and phi_j. Lambda is summed as lam_tot u + sum_j (lam_j a_j / om_j) (cos
theta_j - cos(theta_j + om_j u)) over the modulated channels only: an unmodulated one (a_j = 0,
as the intrinsic channel by default) adds lam_j u and needs no trigonometry. A censored bin's
probability is the 3-node Gauss-Legendre rule of ``_log_integral`` (``modulated._BIN_NODES``)
over the part of the bin above T_i; bins straddling T_i (rare: within half a bin of a threshold)
take the sines of their own nodes directly. The terms of every channel and node are summed in
linear space scaled by the least Lambda among them, so no integrated intensity under- or
overflows. Its numpy twin is ``method="direct"`` of :meth:`ModulatedRates.log_likelihood` (sines
per row, node, interval and channel); the tests hold the two equal to 1e-11.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._kernels import as_f64

__all__ = ["modulated_terms"]


@numba.njit(cache=True, nogil=True)
def _log_mix(big_lam, own, n):
    """log sum_q own_q exp(-Lambda_q) over the nodes with own_q > 0 (-inf if none), scaled
    by the least such Lambda so that nothing under- or overflows."""
    m = math.inf
    for q in range(n):
        if own[q] > 0.0 and big_lam[q] < m:
            m = big_lam[q]
    if m == math.inf:
        return -math.inf
    s = 0.0
    for q in range(n):
        if own[q] > 0.0:
            s += own[q] * math.exp(m - big_lam[q])
    return math.log(s) - m


@numba.njit(cache=True, nogil=True)
def _kernel(r, ts, tc, s0, c0, lam, amp, phi, T, om, sB, cB, x, w, sC, cC, half, out):
    B, K, Q = lam.shape[0], r.size, x.size
    mod = np.empty(3, np.int64)  # the channels with a modulation (a_j != 0) in this row
    coef = np.empty(3)  # lam_j a_j / om_j, the weight of cos(.) in Lambda
    s_bin, c_bin = np.empty(3), np.empty(3)  # per modulated channel, at the bin's T_i
    big_lam, own = np.empty(3 * Q), np.empty(3 * Q)  # per (channel, node)
    for b in range(B):
        sphi, cphi = np.sin(phi[b]), np.cos(phi[b])
        lam_tot = lam[b, 0] + lam[b, 1] + lam[b, 2]
        n_mod = 0
        for j in range(3):
            coef[j] = lam[b, j] * amp[b, j] / om[j]
            if amp[b, j] != 0.0:
                mod[n_mod] = j
                n_mod += 1
        for k in range(K):
            # Lambda(t0, u) = lam_tot u + c_k - sum_j coef_j cos(theta_j + om_j u), with
            # c_k = sum_j coef_j cos(theta_j) and theta_j = om_j t0_k + phi_j
            c_k = 0.0
            for m in range(n_mod):
                j = mod[m]
                c_k += coef[j] * (c0[k, j] * cphi[j] - s0[k, j] * sphi[j])
            n = 0
            for i in range(3):
                lo = r[k] - half - T[b, i]
                hi = r[k] + half - T[b, i]
                if (half > 0.0 and hi <= 0.0) or (half == 0.0 and lo < 0.0):
                    continue  # channel i cannot have produced this interval
                if lo >= 0.0:  # the whole bin above T_i (the density: lo = r_k - T_i)
                    for m in range(n_mod):  # sin/cos of om_j t_k + (phi_j - om_j T_i)
                        j = mod[m]
                        s_bin[m] = ts[k, j] * cB[b, i, j] + tc[k, j] * sB[b, i, j]
                        c_bin[m] = tc[k, j] * cB[b, i, j] - ts[k, j] * sB[b, i, j]
                    for q in range(Q):  # ... + om_j h x_q, by angle addition
                        u = r[k] - T[b, i] + half * x[q]
                        cos_sum, s_own = 0.0, 0.0
                        for m in range(n_mod):
                            j = mod[m]
                            cos_sum += coef[j] * (c_bin[m] * cC[q, j] - s_bin[m] * sC[q, j])
                            if j == i:
                                s_own = s_bin[m] * cC[q, j] + c_bin[m] * sC[q, j]
                        big_lam[n] = lam_tot * u + c_k - cos_sum
                        rate = lam[b, i] * (1.0 + amp[b, i] * s_own)
                        own[n] = rate * (w[q] * half if half > 0.0 else 1.0)
                        n += 1
                else:  # straddling T_i: the part of the bin above it, u in [0, hi]
                    for q in range(Q):
                        u = 0.5 * hi * (1.0 + x[q])
                        cos_sum, s_own = 0.0, 0.0
                        for m in range(n_mod):  # om_j t0_k + (om_j u + phi_j)
                            j = mod[m]
                            ang = om[j] * u + phi[b, j]
                            sa, ca = math.sin(ang), math.cos(ang)
                            cos_sum += coef[j] * (c0[k, j] * ca - s0[k, j] * sa)
                            if j == i:
                                s_own = s0[k, j] * ca + c0[k, j] * sa
                        big_lam[n] = lam_tot * u + c_k - cos_sum
                        own[n] = lam[b, i] * (1.0 + amp[b, i] * s_own) * w[q] * 0.5 * hi
                        n += 1
            out[b, k] = _log_mix(big_lam, own, n)


def modulated_terms(r, t, lam, amp, phi, T, omega, half: float, nodes) -> np.ndarray:
    """Per-interval log-likelihood terms (B, K) of Case II with frequencies common to all rows.

    Parameters
    ----------
    r, t : ndarray (K,)
        The intervals and their closing beat times (s).
    lam, amp, phi, T : ndarray (B, 3)
        Rates (1/s), modulation amplitudes, phases (rad) and thresholds (s) per row.
    omega : ndarray (3,)
        Angular frequencies 2 pi f_i (rad/s), the same in every row.
    half : float
        Half the sampling bin (s) for the censored likelihood; 0 for the density.
    nodes : (x, w)
        Gauss-Legendre nodes and weights on [-1, 1] (censored; ignored for the density).

    Returns
    -------
    ndarray (B, K): log P(bin) or log p(RR_k); -inf where no channel can produce it.
    """
    r, t, lam, amp, phi, T, om = as_f64(r, t, lam, amp, phi, T, omega)
    x, w = as_f64(*nodes) if half > 0 else (np.zeros(1), np.ones(1))
    t0 = t - r
    ang_t, ang_0 = t[:, None] * om, t0[:, None] * om  # (K, 3)
    ang_b = phi[:, None, :] - T[:, :, None] * om  # (B, 3 i, 3 j): phi_j - om_j T_i
    ang_c = half * x[:, None] * om  # (Q, 3)
    out = np.empty((lam.shape[0], r.size))
    _kernel(
        r, np.sin(ang_t), np.cos(ang_t), np.sin(ang_0), np.cos(ang_0), lam, amp, phi, T,
        om, np.sin(ang_b), np.cos(ang_b), x, w, np.sin(ang_c), np.cos(ang_c), float(half), out,
    )  # fmt: skip
    return out
