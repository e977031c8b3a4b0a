"""The channels of a scenario, batched (Sec. II-B): its propagation model applied to positions
and MA configurations.

Generating a channel is separate from using it (link layer: :mod:`sagin.phy.link`), and the
propagation model is separate from both (:mod:`sagin.phy.channel_models`: the paths and their
fast fading; the paper's model is built from :mod:`sagin.phy.pathloss`,
:mod:`sagin.phy.multipath` and :mod:`sagin.phy.fading`).

A2G (GBS/ABS -> UAV MA array, and GBS -> Eve; any number of each)
    ``H = sqrt(beta(d, theta)) sum_l alpha_l a_r(R_u, u_{r,l}) a_t^H(u_{t,l})`` (eq. H^A2G),
    from the model's ``L`` paths (:class:`~sagin.phy.channel_models.A2GPaths`) at the
    receiver's position: the complex gain of path ``l`` is
    ``alpha_l = sqrt(p_l) exp(-j 2 pi d_l / lambda) f_l`` with a fast-fading factor ``f_l``,
    ``E|f_l|^2 = 1``, drawn per realization (``docs/MODEL.md``).

A2S (LEO -> UAV upper ULA)
    ``H = sqrt(beta) exp(-j 2 pi d / lambda) a_u(u) a_s^H(u)`` (eq. H^A2S), a far-field single
    LoS path, identical across fast-fading realizations.

Shapes are batch-first: ``R`` realizations, ``U`` UAVs, ``L`` paths, ``M`` receive elements,
``K`` transmit elements. Channel matrices map transmit to receive: ``y = H x``.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy import arrays, kernels, linalg
from sagin.phy.blockage import direct_path_power_factor
from sagin.phy.channel_models import A2GPaths, PaperChannel, channel_model
from sagin.phy.fading import FastFading
from sagin.phy.lowrank import LowRankChannels
from sagin.phy.multipath import a2g_path_geometry, static_path_gains
from sagin.phy.pathloss import a2g_path_loss_db, a2s_path_loss_db, large_scale_gain
from sagin.phy.scenario import GBS, Scenario

__all__ = [
    "a2g_channel",
    "a2g_channels",
    "a2g_channels_from_paths",
    "a2g_factors",
    "a2g_factors_from_paths",
    "a2g_paths",
    "a2s_channel",
    "a2s_channels",
    "a2s_factors",
    "a2s_gain",
    "draw_fast_fading",
    "eve_channel",
    "eve_channels",
    "static_channel_gain",
]


def a2g_channel(
    beta: ArrayLike, path_gains: ArrayLike, a_r: ArrayLike, a_t: ArrayLike
) -> NDArray[np.complex128]:
    """MA-enabled A2G channel ``H = sqrt(beta) sum_l alpha_l a_r,l a_t,l^H`` (eq. H^A2G).

    :param beta: (...,) large-scale gain.
    :param path_gains: (..., L) complex ``alpha_l``.
    :param a_r: (..., L, M) receive (MA) steering vectors.
    :param a_t: (..., L, K) transmit steering vectors.
    :return: (..., M, K) complex128.
    """
    alpha = np.asarray(path_gains)
    h = np.einsum("...l,...lm,...lk->...mk", alpha, np.asarray(a_r), np.conj(np.asarray(a_t)))
    return np.sqrt(np.asarray(beta, dtype=np.float64))[..., None, None] * h


def a2s_channel(
    sat_position_m: ArrayLike,
    sat_elements_m: ArrayLike,
    uav_positions_m: ArrayLike,
    uav_elements_m: ArrayLike,
    wavelength_m: float,
    eta_los_db: float,
) -> NDArray[np.complex128]:
    """A2S channel ``sqrt(beta) exp(-j 2 pi d/lambda) a_u(u) a_s^H(u)`` (eq. H^A2S).

    :param sat_position_m: (3,) satellite position [m].
    :param sat_elements_m: (K_s, 3) satellite UPA element offsets [m].
    :param uav_positions_m: (U, 3) UAV positions [m].
    :param uav_elements_m: (K_u, 3) UAV ULA element offsets [m].
    :return: (U, K_u, K_s) complex128.
    """
    f = _a2s_factors(
        sat_position_m, sat_elements_m, uav_positions_m, uav_elements_m, wavelength_m, eta_los_db
    )
    return f.dense()[0]


def _a2s_factors(
    sat_position_m: ArrayLike,
    sat_elements_m: ArrayLike,
    uav_positions_m: ArrayLike,
    uav_elements_m: ArrayLike,
    wavelength_m: float,
    eta_los_db: float,
) -> LowRankChannels:
    """:func:`a2s_channel` as one path: gains (1, U, 1), a_u (U, 1, K_u), a_s (U, 1, K_s)."""
    diff = np.asarray(uav_positions_m, np.float64) - np.asarray(sat_position_m, np.float64)
    d = np.linalg.norm(diff, axis=-1)
    u = diff / d[..., None]
    beta = large_scale_gain(a2s_path_loss_db(d, wavelength_m, eta_los_db))
    a_s = arrays.steering_vector(u, sat_elements_m, wavelength_m)  # (U, K_s)
    a_u = arrays.steering_vector(u, uav_elements_m, wavelength_m)  # (U, K_u)
    gain = np.sqrt(beta) * np.exp(-2j * np.pi * d / wavelength_m)
    return LowRankChannels(a_u[:, None, :], gain[None, :, None], a_s[:, None, :])


def draw_fast_fading(
    rng: np.random.Generator, scenario: Scenario, num_realizations: int | None = None
) -> FastFading:
    """Draw one slot's fast fading for all UAVs and Eve (``R = N_ff`` by default)."""
    r = scenario.config.channel.num_realizations if num_realizations is None else num_realizations
    ch = scenario.config.channel
    u, L = scenario.num_uavs, ch.num_paths
    model = channel_model(scenario)
    e, g = scenario.num_eves, len(scenario.eavesdropped)
    return FastFading(
        uav=model.fast_fading(rng, (scenario.num_a2g, r, u, L), scenario),
        eve=model.fast_fading(rng, (e, g, r, L), scenario),
    )


def a2g_paths(scenario: Scenario, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
    """True path parameters of the links from A2G BS ``bs`` to UAVs at ``uav_positions_m``.

    :param uav_positions_m: (..., 2) horizontal UAV positions [m].
    """
    _check_a2g(scenario, bs)
    rx = scenario.uav_positions_3d(np.asarray(uav_positions_m))
    return channel_model(scenario).a2g_paths(scenario, bs, rx)


def _steering_from_paths(
    paths: A2GPaths, ma_positions_m: ArrayLike, tx_elements_m: ArrayLike, wavelength_m: float
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """a_r (..., [S,] L, M) and a_t (..., L, K); ``ma_positions_m`` is (..., [S,] M, 2)."""
    a_t = arrays.steering_vector(paths.tx_directions, tx_elements_m, wavelength_m)
    return _ma_steering_from_paths(paths, ma_positions_m, wavelength_m), a_t


def _ma_steering_from_paths(
    paths: A2GPaths, ma_positions_m: ArrayLike, wavelength_m: float
) -> NDArray[np.complex128]:
    """a_r (..., [S,] L, M) of ``ma_positions_m`` (..., [S,] M, 2)."""
    ma = np.asarray(ma_positions_m, dtype=np.float64)
    extra = ma.ndim - 2 - (paths.rx_directions.ndim - 2)  # candidate axes, e.g. shifts
    rx = paths.rx_directions.reshape(
        paths.rx_directions.shape[:-2] + (1,) * extra + paths.rx_directions.shape[-2:]
    )
    return arrays.ma_steering_vector(rx, ma[..., None, :, :], wavelength_m)


def a2g_channels_from_paths(
    paths: A2GPaths,
    ma_positions_m: ArrayLike,
    tx_elements_m: ArrayLike,
    wavelength_m: float,
    fading: ArrayLike,
) -> NDArray[np.complex128]:
    """A2G channels (eq. H^A2G) from path parameters, MA positions and fast fading.

    :param paths: parameters with batch shape (n,).
    :param ma_positions_m: (n, M, 2) MA positions [m].
    :param tx_elements_m: (K, 3) BS element offsets [m].
    :param fading: (R, n, L) fast-fading factors.
    :return: (R, n, M, K) complex128.
    """
    factors = a2g_factors_from_paths(paths, ma_positions_m, tx_elements_m, wavelength_m, fading)
    return factors.dense()


def a2g_factors_from_paths(
    paths: A2GPaths,
    ma_positions_m: ArrayLike,
    tx_elements_m: ArrayLike,
    wavelength_m: float,
    fading: ArrayLike,
) -> LowRankChannels:
    """:func:`a2g_channels_from_paths` in path form (eq. H^A2G before the sum over paths).

    :return: a_r (n, L, M), gains ``alpha_l`` (R, n, L), a_t (n, L, K).
    """
    a_r, a_t = _steering_from_paths(paths, ma_positions_m, tx_elements_m, wavelength_m)
    static = np.sqrt(paths.power) * np.exp(-2j * np.pi / wavelength_m * paths.phase_length_m)
    return LowRankChannels(a_r, static * np.asarray(fading), a_t)


def static_channel_gain(
    paths: A2GPaths, ma_positions_m: ArrayLike, tx_elements_m: ArrayLike, wavelength_m: float
) -> NDArray[np.float64]:
    """Beamforming gain ``sigma_max^2`` of the static channel (fast fading set to 1).

    The per-candidate channel feature of the observations: what the best transmit and receive
    beams would get from the quasi-static multipath for each MA configuration.

    :param paths: parameters with batch shape (n,).
    :param ma_positions_m: (n, S, M, 2) candidate MA configurations [m].
    :return: (n, S) float64 (linear power gain).
    """
    ma = np.asarray(ma_positions_m, dtype=np.float64)
    a_t = arrays.steering_vector(paths.tx_directions, tx_elements_m, wavelength_m)
    static = np.sqrt(paths.power) * np.exp(-2j * np.pi / wavelength_m * paths.phase_length_m)
    # Path form (LowRankChannels.compressed): H = A_r diag(alpha) R^H Q^H with A_t = Q R, so
    # sigma_max(H) = sigma_max(A_r diag(alpha) R^H), an (M x L) matrix per candidate.
    r = np.linalg.qr(np.swapaxes(a_t, -1, -2), mode="r")  # (n, q, L)
    x = static[:, :, None] * np.conj(np.swapaxes(r, -1, -2))  # (n, L, q)
    if kernels.ENABLED and kernels.static_gains_apply(paths.rx_directions, ma, x):
        # The compiled twin of the rest (sagin.phy.kernels); NaN where its closed form declines.
        fast = kernels.static_gains(paths.rx_directions, ma, wavelength_m, x)
        bad = np.isnan(fast)
        if bad.any():
            fast[bad] = _static_gains_numpy(paths, ma, wavelength_m, x)[bad]
        return fast
    return _static_gains_numpy(paths, ma, wavelength_m, x)


def _static_gains_numpy(
    paths: A2GPaths,
    ma_positions_m: NDArray[np.float64],
    wavelength_m: float,
    x: NDArray[np.complex128],
) -> NDArray[np.float64]:
    """:func:`static_channel_gain` from ``x = diag(alpha) R^H`` (n, L, q), in NumPy."""
    a_r = _ma_steering_from_paths(paths, ma_positions_m, wavelength_m)
    e = a_r[:, :, 0, :, None] * x[:, None, 0, None, :]  # sum over paths: (n, S, M, q)
    for p in range(1, x.shape[1]):
        e += a_r[:, :, p, :, None] * x[:, None, p, None, :]
    return linalg.largest_singular_values_squared(e)


def a2g_channels(
    scenario: Scenario,
    bs: int,
    uav_positions_m: ArrayLike,
    ma_positions_m: ArrayLike,
    fading: ArrayLike,
) -> NDArray[np.complex128]:
    """True A2G channels from BS ``bs`` (GBS or ABS) to UAVs with MA arrays.

    :param uav_positions_m: (n, 2) horizontal UAV positions [m].
    :param ma_positions_m: (n, M, 2) MA positions of those UAVs [m].
    :param fading: (R, n, L) fast-fading factors of those UAVs for this BS.
    :return: (R, n, M, K_b) complex128.
    """
    return a2g_factors(scenario, bs, uav_positions_m, ma_positions_m, fading).dense()


def a2g_factors(
    scenario: Scenario,
    bs: int,
    uav_positions_m: ArrayLike,
    ma_positions_m: ArrayLike,
    fading: ArrayLike,
) -> LowRankChannels:
    """:func:`a2g_channels` in path form (:class:`LowRankChannels`)."""
    paths = a2g_paths(scenario, bs, uav_positions_m)
    return a2g_factors_from_paths(
        paths, ma_positions_m, scenario.a2g_elements_m[bs], float(scenario.wavelength_m[bs]), fading
    )


def _check_a2g(scenario: Scenario, bs: int) -> None:
    if not 0 <= bs < scenario.num_a2g:
        raise ValueError(
            f"bs={bs} is not an A2G base station (those are 0..{scenario.num_a2g - 1}: "
            f"{', '.join(scenario.names[: scenario.num_a2g])})"
        )


def eve_channel(
    scenario: Scenario, fading: ArrayLike, bs: int = GBS, eve: int = 0
) -> NDArray[np.complex128]:
    """BS ``bs`` -> Eve ``eve`` channel as the row ``g_e = h_{e,b}^H`` (single antenna; Sec.
    II-C; the paper's one GBS and one Eve by default).

    Eve's received signal is ``g_e x``; the same A2G model with Eve's single antenna at her
    position (its steering vector is 1).

    :param fading: (R, L) fast-fading factors of this Eve link (one entry of
        :attr:`FastFading.eve`).
    :return: (R, K_b) complex128.
    """
    static, a_t_conj = _eve_static(scenario, bs, eve)
    return (static * np.asarray(fading)) @ a_t_conj


def eve_channels(scenario: Scenario, bs: int, fading: ArrayLike) -> NDArray[np.complex128]:
    """Every Eve's channel from the eavesdropped BS ``bs`` (:func:`eve_channel` of each).

    :param fading: (E, G, R, L) the slot's :attr:`FastFading.eve`.
    :return: (E, R, K_b) complex128.
    """
    g = scenario.eavesdropped.index(bs)
    f = np.asarray(fading)
    return np.stack([eve_channel(scenario, f[e, g], bs, e) for e in range(scenario.num_eves)])


@functools.lru_cache(maxsize=64)
def _eve_static(
    scenario: Scenario, bs: int = GBS, eve: int = 0
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """The fixed part of an Eve's channel: ``sqrt(beta) alpha_l`` (L,) and ``conj(a_t)`` (L, K).

    Eves and A2G stations do not move, so this is computed once per scenario, station and Eve
    (scenarios are frozen and hashed by identity).
    """
    _check_a2g(scenario, bs)
    ch = scenario.config.channel
    wl = float(scenario.wavelength_m[bs])
    model = channel_model(scenario)
    position = scenario.eve_positions_m[eve]
    if isinstance(model, PaperChannel):
        # The paper's model as it always was computed (bit for bit): sqrt(beta) sqrt(p_l) e^..
        geo = a2g_path_geometry(position, scenario.a2g_positions_m[bs], scenario.scatterers_m[bs])
        beta = large_scale_gain(a2g_path_loss_db(geo.distance_m, geo.elevation_deg, wl, ch))
        static = np.sqrt(beta) * static_path_gains(geo, wl, ch)  # (L,)
        if len(scenario.blockers_m):  # a new building between the GBS and Eve (world_change)
            static[0] *= np.sqrt(
                direct_path_power_factor(
                    position,
                    scenario.a2g_positions_m[bs],
                    scenario.blockers_m,
                    scenario.config.world_change.blockage_loss_db,
                )
            )
        tx_dirs = geo.tx_directions
    else:  # any model: its paths at Eve's position (single antenna: a_r = 1)
        paths = model.a2g_paths(scenario, bs, np.asarray(position, np.float64))
        static = np.sqrt(paths.power) * np.exp(-2j * np.pi / wl * paths.phase_length_m)
        tx_dirs = paths.tx_directions
    a_t = arrays.steering_vector(tx_dirs, scenario.a2g_elements_m[bs], wl)  # (L, K)
    static.setflags(write=False)
    a_t_conj = np.ascontiguousarray(np.conj(a_t))
    a_t_conj.setflags(write=False)
    return static, a_t_conj


def a2s_gain(
    scenario: Scenario, bs: int, slot: int, uav_positions_m: ArrayLike
) -> NDArray[np.float64]:
    """``||H^A2S||_F^2 = beta K_u K_s`` of satellite ``bs`` at slot ``slot``; (n,) linear."""
    s = bs - scenario.first_satellite
    rx = scenario.uav_positions_3d(np.asarray(uav_positions_m))
    d = np.linalg.norm(rx - scenario.sat_positions_m[s, slot], axis=-1)
    beta = large_scale_gain(
        a2s_path_loss_db(d, float(scenario.wavelength_m[bs]), scenario.config.channel.eta_los_db)
    )
    return beta * scenario.uav_ula_m.shape[0] * scenario.sat_elements_m.shape[2]


def a2s_channels(
    scenario: Scenario, bs: int, slot: int, uav_positions_m: ArrayLike
) -> NDArray[np.complex128]:
    """True A2S channels from satellite ``bs`` (index >= ``first_satellite``) at slot ``slot``.

    :param uav_positions_m: (n, 2) horizontal UAV positions [m].
    :return: (1, n, K_u, K_s) complex128; the leading 1 broadcasts over realizations.
    """
    return a2s_factors(scenario, bs, slot, uav_positions_m).dense()


def a2s_factors(
    scenario: Scenario, bs: int, slot: int, uav_positions_m: ArrayLike
) -> LowRankChannels:
    """:func:`a2s_channels` in path form: one path, gains (1, n, 1)."""
    s = bs - scenario.first_satellite
    if not 0 <= s < scenario.sat_positions_m.shape[0]:
        raise ValueError(
            f"bs={bs} is not a satellite (satellites are "
            f"{scenario.first_satellite}..{scenario.num_bs - 1})"
        )
    if not 0 <= slot < scenario.sat_positions_m.shape[1]:
        raise ValueError(
            f"slot={slot} outside the mission (0..{scenario.sat_positions_m.shape[1] - 1})"
        )
    return _a2s_factors(
        scenario.sat_positions_m[s, slot],
        scenario.sat_elements_m[s, slot],
        scenario.uav_positions_3d(np.asarray(uav_positions_m)),
        scenario.uav_ula_m,
        float(scenario.wavelength_m[bs]),
        scenario.config.channel.eta_los_db,
    )
