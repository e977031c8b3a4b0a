"""Fast fading (Sec. II-B1): the per-path Rician factors of the paper's model, and the factors
of one slot that every candidate evaluated in that slot shares.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.phy.units import db_to_linear

__all__ = ["FastFading", "rician_fading"]


def rician_fading(
    rng: np.random.Generator, shape: tuple[int, ...], k_factor_db: float
) -> NDArray[np.complex128]:
    """Per-path Rician fast fading ``f = sqrt(K/(K+1)) + sqrt(1/(K+1)) g``, ``g ~ CN(0, 1)``.

    :return: ``shape`` complex128 with ``E|f|^2 = 1``.
    """
    k = float(db_to_linear(k_factor_db))
    re, im = rng.standard_normal(shape), rng.standard_normal(shape)  # g = (re + j im) / sqrt 2
    out = np.empty(shape, np.complex128)
    scale = np.sqrt(0.5 / (k + 1.0))
    np.multiply(re, scale, out=out.real)  # written in place: no complex temporaries
    out.real += np.sqrt(k / (k + 1.0))
    np.multiply(im, scale, out=out.imag)
    return out


class FastFading(NamedTuple):
    """Fast-fading factors of one slot, shared by every candidate evaluated in that slot."""

    uav: NDArray[np.complex128]
    """(A, R, U, L) Rician factors of every A2G station's links to every UAV."""
    eve: NDArray[np.complex128]
    """(E, G, R, L) Rician factors of the links from each eavesdropped BS
    (:attr:`Scenario.eavesdropped <sagin.phy.scenario.Scenario.eavesdropped>`, the GBSs) to
    each Eve."""

    @property
    def num_realizations(self) -> int:
        """R."""
        return self.uav.shape[1]
