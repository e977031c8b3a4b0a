"""Eve's SINR and the rates (Sec. II-C): ``log2(1 + gamma)``, and on eavesdropped links the
secrecy rate ``[log2(1+gamma) - log2(1+gamma_e)]^+`` (eq. r_sec,G), per realization.

Rates are spectral efficiencies in bit/s/Hz; multiply by the bandwidth for bit/s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["achievable_rate", "eve_sinr", "secrecy_rate", "strongest_eve_sinr"]


def eve_sinr(
    g_eve: ArrayLike, w: ArrayLike, power_w: ArrayLike, noise_w: float
) -> NDArray[np.float64]:
    """Eve's SINR for each served UAV's message (eq. for gamma_{e,u,b}).

    ``gamma_e,u = P_u |g_e w_u|^2 / (sum_{k != u} P_k |g_e w_k|^2 + sigma_e^2)``.

    :param g_eve: (..., K) row channel to Eve. :param w: (..., K, n).
    :return: (..., n) float64.
    """
    y = (np.asarray(g_eve)[..., None, :] @ np.asarray(w))[..., 0, :]  # g_e w_n (matmul: BLAS)
    rx = y.real**2 + y.imag**2
    rx = rx * np.asarray(power_w, dtype=np.float64)  # (..., n)
    n = rx.shape[-1]
    others = np.einsum("...k,uk->...u", rx, 1.0 - np.eye(n))  # sum over k != u, no cancellation
    return rx / (others + noise_w)


def strongest_eve_sinr(
    g_eves: ArrayLike, w: ArrayLike, power_w: ArrayLike, noise_w: float | ArrayLike
) -> NDArray[np.float64]:
    """The largest of several Eves' SINRs for each served UAV's message: non-colluding Eves,
    so the secrecy rate ``[log2(1 + gamma) - max_e log2(1 + gamma_e)]^+`` is against the
    strongest (the standard multi-eavesdropper extension of eq. r_sec,G; the paper has one Eve).

    :param g_eves: (E, ..., K) row channels to the E Eves. :param w: (..., K, n).
    :param noise_w: sigma_e^2, a float or (E,) per Eve [W].
    :return: (..., n) float64.
    """
    g = np.asarray(g_eves)
    noise = np.asarray(noise_w, dtype=np.float64).reshape((-1,) + (1,) * (g.ndim - 1))
    per_eve = eve_sinr(g, w, power_w, noise)  # type: ignore[arg-type]  # (E, ..., n)
    return np.max(per_eve, axis=0)


def achievable_rate(sinr: ArrayLike) -> NDArray[np.float64]:
    """``log2(1 + gamma)`` [bit/s/Hz]."""
    return np.log2(1.0 + np.asarray(sinr, dtype=np.float64))


def secrecy_rate(sinr: ArrayLike, sinr_eve: ArrayLike) -> NDArray[np.float64]:
    """``[log2(1 + gamma) - log2(1 + gamma_e)]^+`` (eq. r_sec,G) [bit/s/Hz]."""
    return np.maximum(achievable_rate(sinr) - achievable_rate(sinr_eve), 0.0)
