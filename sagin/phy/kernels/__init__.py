"""Compiled (numba) kernels of the A2G link layer's hot path (Sec. II-C, Sec. V-E).

:func:`static_gains`: the observations' candidate gains ``sigma_max^2`` of every MA
configuration (:func:`sagin.phy.channel.static_channel_gain`), with the MA steering vectors.

:func:`serve_paths` computes what :func:`sagin.phy.link.serve_users` computes for one base
station serving ``n`` UAVs over multipath channels in path form
(:class:`~sagin.phy.lowrank.LowRankChannels`), one fast-fading realization at a time, with
every intermediate in a few registers-sized buffers:

1. ``E = A_r diag(g) R_t^H`` (``A_t = Q_t R_t``, :meth:`LowRankChannels.compressed`), the top
   eigenvector ``y`` of its (q x q, q <= 3) Gram in closed form (the trigonometric solution of
   the characteristic cubic, Smith 1961, and a cross product, residual-checked), and the
   dominant left singular vector ``v0 = E y / ||E y||`` (the SVD step). With more than 3
   effective paths the smaller of the two Grams, ``E E^H`` (M x M, whose top eigenvector is
   ``v0``) where M < q: in closed form up to 3 x 3, by cyclic Jacobi rotations beyond (Golub
   and Van Loan, Sec. 8.5; residual- and gap-checked);
2. the effective channel ``h_u = v0^H H_u`` (eq. received signal after combining);
3. RZF/MMSE precoders ``W = Heff^H (Heff Heff^H + alpha I)^-1`` with unit-norm columns, by a
   Cholesky factorization of the (Hermitian positive definite) regularized Gram;
4. the SINR (eq. received_sinr) with MMSE combining in each UAV's q-dimensional receive
   subspace (``A_r = Q_r R_r``, :meth:`LowRankChannels.receive_views`),
   ``gamma_u = t_u^H (I + sum_{k != u} t_k t_k^H)^-1 t_u``, or with ``v0`` (SVD combining);
5. Eve's SINR for every message (eq. for gamma_e).

One module per quantity: :mod:`~sagin.phy.kernels.serve` (the link kernel, its steps named
after the link layer's functions, so the two can be compared function by function),
:mod:`~sagin.phy.kernels.static` (the candidate gains), :mod:`~sagin.phy.kernels.hermitian`
(the eigenpairs and Cholesky factors of the small Hermitian matrices both use) and
:mod:`~sagin.phy.kernels.jit` (how they are compiled). The NumPy side
(:mod:`sagin.phy.link` on :mod:`sagin.phy.linalg`) is the plain dense formulation on LAPACK,
batched over realizations: the oracle the tests compare the kernel with (to rounding, and both
with the expanded matrices and a 40-digit reference), and the answer for the rare realization
where a closed form here is ill-conditioned (near-equal top singular values, a Gram that is not
numerically positive definite): :func:`serve_paths` reports those realizations as unsolved and
:func:`sagin.phy.link.serve_users` recomputes them. Which one runs is decided in one place per
kernel (:func:`sagin.phy.link.serve_users`, :func:`sagin.phy.channel.static_channel_gain`):
:data:`ENABLED` and the shapes the kernel covers (:func:`serve_applies`,
:func:`static_gains_apply`). ``SAGIN_NUMBA=0`` in the environment (or :data:`ENABLED` set to
False) turns the kernels off. Speed: ``docs/PERFORMANCE.md``.
"""

from __future__ import annotations

import os

from sagin.phy.kernels.jit import numba
from sagin.phy.kernels.serve import serve_applies, serve_paths
from sagin.phy.kernels.static import static_gains, static_gains_apply

__all__ = ["ENABLED", "serve_applies", "serve_paths", "static_gains", "static_gains_apply"]

ENABLED = numba is not None and os.environ.get("SAGIN_NUMBA", "1") != "0"
"""Whether the link layer uses the compiled kernels (read at every dispatch, so tests can
switch it)."""
