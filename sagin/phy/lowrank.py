"""Channels in path form: the sum of rank-one path terms before it is expanded into matrices.

Every channel of the simulator is such a sum (eq. H^A2G with its ``L`` paths, eq. H^A2S with
one), and only the path gains change across fast-fading realizations, so the link layer
(:mod:`sagin.phy.link`) works in the ``L``-dimensional path domain.
"""

from __future__ import annotations

from typing import NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LowRankChannels"]


class LowRankChannels(NamedTuple):
    """Channels in their path (factored) form, ``H[r, u] = sum_l g[r,u,l] a_r[u,l] a_t[u,l]^H``.

    Every channel of the model is a sum of ``L`` rank-one path terms (eq. H^A2G with its
    ``L`` paths, eq. H^A2S with one): this is that sum before it is expanded. The steering
    vectors do not change across fast-fading realizations, only the path gains do, so the link
    layer can work in the ``L``-dimensional path domain (:func:`sagin.phy.link.serve_users`)
    instead of on the (M x K) matrices, with the same result to rounding.
    """

    rx: NDArray[np.complex128]
    """(n, L, M) receive steering vectors ``a_r`` of each UAV's paths."""
    gains: NDArray[np.complex128]
    """(R, n, L) complex path gains (large scale, path phase and fast fading); ``R`` may be 1
    (no fast fading, e.g. A2S)."""
    tx: NDArray[np.complex128]
    """(n, L, K) transmit steering vectors ``a_t`` of each UAV's paths."""

    @property
    def num_realizations(self) -> int:
        """R (1 broadcasts over realizations)."""
        return self.gains.shape[0]

    def dense(self) -> NDArray[np.complex128]:
        """(R, n, M, K) channel matrices."""
        return np.einsum("rnl,nlm,nlk->rnmk", self.gains, self.rx, np.conj(self.tx))

    def compressed(self) -> NDArray[np.complex128]:
        """(R, n, M, q) matrices ``E`` with ``H = E Q^H``, ``Q`` (K x q) orthonormal, ``q <= L``.

        ``E = A_r diag(g) R^H`` from the thin QR ``A_t = Q R`` of each UAV's transmit steering
        matrix (which fading does not change). ``E`` has ``H``'s left singular vectors and
        singular values at a fraction of the size (q = 3 instead of K = 16 for A2G, 1 for A2S).
        """
        r = np.linalg.qr(np.swapaxes(self.tx, -1, -2), mode="r")  # (n, q, L)
        x = self.gains[..., :, None] * np.conj(np.swapaxes(r, -1, -2))  # (R, n, L, q)
        # E = sum over the L paths of a_r,l x_l (a broadcast matmul would leave BLAS)
        e = self.rx[:, 0, :, None] * x[:, :, 0, None, :]
        for p in range(1, self.rx.shape[1]):
            e += self.rx[:, p, :, None] * x[:, :, p, None, :]
        return e  # (R, n, M, q)

    def receive_views(self, w: ArrayLike) -> NDArray[np.complex128]:
        """Every precoder as each UAV's receiver sees it, in an orthonormal basis of its
        receive subspace: (R, n, q, n') with ``H_u w_k = Q_u y[:, u, :, k]``, ``q = min(M, L)``.

        ``A_r = Q_u R_u`` (thin QR, static across realizations) gives
        ``H_u w_k = Q_u R_u diag(g) (A_t^H w_k)``. Everything the MMSE receiver computes is
        invariant under the isometry ``Q_u``, so its SINR follows from the ``q``-dimensional
        ``y`` (3 instead of M = 4 for A2G, 1 instead of 64 for A2S).

        :param w: (R, K, n') precoders.
        """
        n, paths, k = self.tx.shape
        w = np.asarray(w)
        x = (np.conj(self.tx).reshape(n * paths, k) @ w).reshape(w.shape[0], n, paths, -1)
        x = x * self.gains[..., None]  # (R, n, L, n'): diag(g) A_t^H w
        # (n, q, L); the cast: numpy's stubs give qr a QRResult whatever the mode
        r = cast(NDArray[np.complex128], np.linalg.qr(np.swapaxes(self.rx, -1, -2), mode="r"))
        y = r[:, :, 0, None] * x[:, :, None, 0, :]  # sum over the L paths: (R, n, q, n')
        for p in range(1, paths):
            y += r[:, :, p, None] * x[:, :, None, p, :]
        return y

    def take(self, index: ArrayLike) -> LowRankChannels:
        """The channels of the UAVs ``index`` (along the ``n`` axis)."""
        i = np.asarray(index)
        return LowRankChannels(self.rx[i], self.gains[:, i], self.tx[i])
