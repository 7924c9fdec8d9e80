"""Truncated Fourier series of periodic vector signals (Paper IV Eqs. (15)-(17)).

u(t) = r_0 + sum_k r_k cos(k W t) + s_k sin(k W t), W = 2 pi / T, is held as complex
coefficients U_0 = r_0 and U_k = r_k - j s_k (Eqs. (16)-(17)): an array (N + 1, m).
"""

from __future__ import annotations

import numpy as np


def analyse(t: np.ndarray, y: np.ndarray, period: float, order: int) -> np.ndarray:
    """Coefficients (order + 1, m) of the signal y (n, m) sampled at times t (n,) in one period:
    each sample weighs half the gap to each periodic neighbour (the rectangle rule), so irregular
    sampling (dropped estimates) does not bias the result.

    Y_0 = (1/T) int y dt, Y_k = (2/T) int y exp(-j k W t) dt.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    if len(t) < 2 * order + 2:
        raise ValueError(f"{len(t)} samples cannot resolve order {order} (need {2 * order + 2})")
    order_idx = np.argsort(t)
    t, y = t[order_idx], y[order_idx]
    before = np.concatenate([[t[-1] - period], t[:-1]])  # periodic neighbours
    after = np.concatenate([t[1:], [t[0] + period]])
    weights = (after - before) / 2
    weights *= period / weights.sum()  # the samples stand for the whole period
    w = 2 * np.pi / period
    k = np.arange(order + 1)
    basis = np.exp(-1j * np.outer(k, w * t)) * weights  # (N + 1, n)
    coeffs = basis @ y * (2.0 / period)
    coeffs[0] /= 2.0
    return coeffs


def synthesise(coeffs: np.ndarray, t, period: float) -> np.ndarray:
    """u(t) (n, m) from coefficients (N + 1, m): Re(U_0) + sum_k Re(U_k exp(j k W t))."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = 2 * np.pi / period
    k = np.arange(coeffs.shape[0])
    phasors = np.exp(1j * np.outer(w * t, k))  # (n, N + 1)
    return np.real(phasors @ coeffs)
