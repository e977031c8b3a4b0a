"""The features a channel knowledge map stores (Sec. III-A): each A2G station's paths at a
location as a real vector that Kriging can interpolate, and back.

Features per A2G BS and path ``l`` (``L`` paths):

============== ===================================================== ======
name           meaning                                               unit
============== ===================================================== ======
gain_db        total channel gain ``10 log10(beta sum_l p_l)``       dB
fraction[l]    share ``p_l`` of path ``l`` in the total power        --
excess_m[l]    excess length ``d_l - d_1`` (l >= 2; sets the phases)  m
aod_{x,y,z}[l] departure direction at the BS                         --
aoa_{x,y}[l]   horizontal components of the arrival direction       --
============== ===================================================== ======
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy.channel_models import A2GPaths

__all__ = ["feature_names", "path_features", "paths_from_features"]


def feature_names(num_paths: int) -> tuple[str, ...]:
    """Names of the F features for ``L = num_paths`` (see the module table)."""
    names = ["gain_db"]
    names += [f"fraction[{i}]" for i in range(num_paths)]
    names += [f"excess_m[{i}]" for i in range(1, num_paths)]
    for c in "xyz":
        names += [f"aod_{c}[{i}]" for i in range(num_paths)]
    for c in "xy":
        names += [f"aoa_{c}[{i}]" for i in range(num_paths)]
    return tuple(names)


def path_features(paths: A2GPaths) -> NDArray[np.float64]:
    """Feature vectors of true (or any) path parameters; (..., F) float64."""
    total = paths.power.sum(axis=-1, keepdims=True)
    gain_db = 10.0 * np.log10(total)
    fraction = paths.power / total
    excess = paths.phase_length_m[..., 1:] - paths.phase_length_m[..., :1]
    batch = paths.power.shape[:-1]
    aod = np.moveaxis(paths.tx_directions, -1, -2).reshape((*batch, -1))
    aoa = np.moveaxis(paths.rx_directions[..., :2], -1, -2).reshape((*batch, -1))
    return np.concatenate([gain_db, fraction, excess, aod, aoa], axis=-1)


def paths_from_features(features: ArrayLike, num_paths: int) -> A2GPaths:
    """Inverse of :func:`path_features`, for Kriged (inexact) features.

    Power fractions are projected onto the simplex (negative Kriged values set to 0, then
    renormalized), directions renormalized, phases taken relative to path 1.
    """
    f = np.asarray(features, dtype=np.float64)
    L = num_paths
    frac = np.maximum(f[..., 1 : 1 + L], 0.0)
    frac = frac / np.maximum(frac.sum(axis=-1, keepdims=True), 1e-300)
    power = 10.0 ** (f[..., :1] / 10.0) * frac
    batch = f.shape[:-1]
    o = 1 + L
    length = np.zeros((*batch, L))
    length[..., 1:] = f[..., o : o + L - 1]
    o += L - 1
    # Components are stored component-major (x of every path, then y, then z).
    aod = np.swapaxes(f[..., o : o + 3 * L].reshape(*batch, 3, L), -1, -2)
    aod = aod / np.sqrt(np.sum(aod**2, axis=-1, keepdims=True))
    o += 3 * L
    aoa = np.zeros((*batch, L, 3))
    aoa[..., :2] = np.swapaxes(f[..., o : o + 2 * L].reshape(*batch, 2, L), -1, -2)
    return A2GPaths(power, length, aod, aoa)
