"""A2G and A2S channel models, batched (Sec. II-B).

Generating a channel is separate from using it (link layer: :mod:`sagin.phy.link`).

A2G (GBS/ABS -> UAV MA array, and GBS -> Eve; any number of each)
    ``H = sqrt(beta(d, theta)) sum_l alpha_l a_r(R_u, u_{r,l}) a_t^H(u_{t,l})`` (eq. H^A2G).
    Path 1 is the direct path; paths 2..L bounce once off static scatterers of the scenario,
    so every path's direction and length is a deterministic function of the UAV position
    (the quasi-static world the CKM maps, Sec. III-A). The complex gain of path ``l`` is
    ``alpha_l = sqrt(p_l) exp(-j 2 pi d_l / lambda) f_l``: a power fraction ``p_l`` (the direct
    path carries ``P_LoS(theta)``, the scattered paths share ``1 - P_LoS`` equally, so
    ``sum_l p_l = 1`` and ``beta`` keeps the paper's average path loss), the propagation phase of
    the path length ``d_l``, and a per-path Rician fast-fading factor ``f_l`` with
    ``E|f_l|^2 = 1`` drawn per realization (``docs/MODEL.md``).

A2S (LEO -> UAV upper ULA)
    ``H = sqrt(beta) exp(-j 2 pi d / lambda) a_u(u) a_s^H(u)`` (eq. H^A2S), a far-field single
    LoS path, identical across fast-fading realizations.

Shapes are batch-first: ``R`` realizations, ``U`` UAVs, ``L`` paths, ``M`` receive elements,
``K`` transmit elements. Channel matrices map transmit to receive: ``y = H x``.
"""

from __future__ import annotations

import functools
from typing import NamedTuple, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import CHANNEL_MODEL_NAMES, ChannelConfig, ConfigError
from sagin.phy import arrays, kernels, linalg
from sagin.phy.scenario import GBS, Scenario
from sagin.phy.units import db_to_linear

__all__ = [
    "A2GPaths",
    "FastFading",
    "LowRankChannels",
    "PathGeometry",
    "a2g_channel",
    "a2g_channels",
    "a2g_channels_from_paths",
    "a2g_factors",
    "a2g_factors_from_paths",
    "a2g_path_geometry",
    "a2g_path_loss_db",
    "a2g_paths",
    "a2s_channel",
    "a2s_channels",
    "a2s_factors",
    "a2s_gain",
    "a2s_path_loss_db",
    "draw_fast_fading",
    "elevation_angle_deg",
    "eve_channel",
    "eve_channels",
    "free_space_path_loss_db",
    "large_scale_gain",
    "los_probability",
    "path_power_fractions",
    "rician_fading",
    "static_channel_gain",
    "static_path_gains",
]


# --------------------------------------------------------------------------------------
# Large scale (Sec. II-B1)
# --------------------------------------------------------------------------------------


def elevation_angle_deg(rx_positions_m: ArrayLike, tx_position_m: ArrayLike) -> NDArray[np.float64]:
    """Elevation ``theta_deg = (180/pi) arctan(|H_U - H_B| / d_h)`` of a link [deg].

    ``arctan2`` keeps it finite (90 deg) when the UAV is directly above the BS. The absolute
    height difference makes the GBS -> Eve link (Eve below the GBS) use the same model.

    :param rx_positions_m: (..., 3) receiver positions [m].
    :param tx_position_m: (..., 3) transmitter positions [m], broadcast.
    :return: (...,) float64 in [0, 90].
    """
    d = np.asarray(rx_positions_m, np.float64) - np.asarray(tx_position_m, np.float64)
    d_h = np.hypot(d[..., 0], d[..., 1])
    return np.degrees(np.arctan2(np.abs(d[..., 2]), d_h))


def los_probability(elevation_deg: ArrayLike, a: float, b: float) -> NDArray[np.float64]:
    """LoS probability ``P_LoS = 1 / (1 + a exp(-b (theta_deg - a)))`` (Sec. II-B1).

    :param elevation_deg: (...,) elevation [deg].
    :return: (...,) float64 in (0, 1), increasing in elevation.
    """
    theta = np.asarray(elevation_deg, dtype=np.float64)
    return 1.0 / (1.0 + a * np.exp(-b * (theta - a)))


def free_space_path_loss_db(distance_m: ArrayLike, wavelength_m: ArrayLike) -> NDArray[np.float64]:
    """Free-space path loss ``20 log10(4 pi d / lambda)`` [dB]."""
    d = np.asarray(distance_m, dtype=np.float64)
    return 20.0 * np.log10(4.0 * np.pi * d / np.asarray(wavelength_m, dtype=np.float64))


def a2g_path_loss_db(
    distance_m: ArrayLike, elevation_deg: ArrayLike, wavelength_m: float, ch: ChannelConfig
) -> NDArray[np.float64]:
    """Average A2G path loss ``PL(d, theta) = FSPL + P_LoS eta_LoS + P_NLoS eta_NLoS`` [dB]."""
    p_los = los_probability(elevation_deg, ch.los_a, ch.los_b)
    return (
        free_space_path_loss_db(distance_m, wavelength_m)
        + p_los * ch.eta_los_db
        + (1.0 - p_los) * ch.eta_nlos_db
    )


def a2s_path_loss_db(
    distance_m: ArrayLike, wavelength_m: float, eta_los_db: float
) -> NDArray[np.float64]:
    """A2S path loss ``PL = 20 log10(4 pi d / lambda) + eta_LoS`` [dB] (Sec. II-B2)."""
    return free_space_path_loss_db(distance_m, wavelength_m) + eta_los_db


def large_scale_gain(path_loss_db: ArrayLike) -> NDArray[np.float64]:
    """Large-scale channel power gain ``beta = 10^(-PL/10)`` (linear)."""
    return db_to_linear(-np.asarray(path_loss_db, dtype=np.float64))


# --------------------------------------------------------------------------------------
# Geometric multipath (Sec. II-B1)
# --------------------------------------------------------------------------------------


class PathGeometry(NamedTuple):
    """Geometry of the ``L`` paths of an A2G link (batch dims ``...``)."""

    distance_m: NDArray[np.float64]
    """(...,) direct distance d [m]."""
    elevation_deg: NDArray[np.float64]
    """(...,) link elevation [deg]."""
    path_length_m: NDArray[np.float64]
    """(..., L) total length of each path [m]."""
    tx_directions: NDArray[np.float64]
    """(..., L, 3) departure directions u_{t,l} at the BS (unit)."""
    rx_directions: NDArray[np.float64]
    """(..., L, 3) arrival propagation directions u_{r,l} at the receiver (unit)."""


def a2g_path_geometry(
    rx_positions_m: ArrayLike, tx_position_m: ArrayLike, scatterers_m: ArrayLike
) -> PathGeometry:
    """Directions and lengths of the direct path and the single-bounce scattered paths.

    :param rx_positions_m: (..., 3) receiver positions (UAVs or Eve) [m].
    :param tx_position_m: (3,) BS array reference point [m].
    :param scatterers_m: (L-1, 3) static scatterers of this BS [m].
    """
    rx = np.asarray(rx_positions_m, dtype=np.float64)
    tx = np.asarray(tx_position_m, dtype=np.float64)
    sc = np.asarray(scatterers_m, dtype=np.float64).reshape(-1, 3)
    direct = rx - tx  # (..., 3)
    d = np.linalg.norm(direct, axis=-1)
    to_sc = sc - tx  # (L-1, 3) BS -> scatterer
    d1 = np.linalg.norm(to_sc, axis=-1)  # (L-1,)
    from_sc = rx[..., None, :] - sc  # (..., L-1, 3) scatterer -> rx
    d2 = np.linalg.norm(from_sc, axis=-1)
    tx_dirs = np.concatenate(
        [
            (direct / d[..., None])[..., None, :],
            np.broadcast_to(to_sc / d1[:, None], from_sc.shape),
        ],
        axis=-2,
    )
    rx_dirs = np.concatenate([(direct / d[..., None])[..., None, :], from_sc / d2[..., None]], -2)
    lengths = np.concatenate([d[..., None], d1 + d2], axis=-1)
    return PathGeometry(d, elevation_angle_deg(rx, tx), lengths, tx_dirs, rx_dirs)


def path_power_fractions(elevation_deg: ArrayLike, ch: ChannelConfig) -> NDArray[np.float64]:
    """Power fractions ``p_l`` of the L paths: ``P_LoS`` on the direct path, the rest split.

    :return: (..., L) float64 summing to 1 over the last axis.
    """
    p_los = los_probability(elevation_deg, ch.los_a, ch.los_b)
    if ch.num_paths == 1:
        return np.ones((*p_los.shape, 1))
    rest = np.repeat(((1.0 - p_los) / (ch.num_paths - 1))[..., None], ch.num_paths - 1, -1)
    return np.concatenate([p_los[..., None], rest], axis=-1)


def static_path_gains(
    geometry: PathGeometry, wavelength_m: float, ch: ChannelConfig
) -> NDArray[np.complex128]:
    """Static part of ``alpha_l``: ``sqrt(p_l) exp(-j 2 pi d_l / lambda)``; (..., L) complex."""
    p = path_power_fractions(geometry.elevation_deg, ch)
    return np.sqrt(p) * np.exp(-2j * np.pi / wavelength_m * geometry.path_length_m)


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


# --------------------------------------------------------------------------------------
# Scenario-level channels
# --------------------------------------------------------------------------------------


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


class A2GPaths(NamedTuple):
    """Parameters of the ``L`` paths of A2G links: all a channel needs besides the MA positions.

    This is what the channel knowledge map stores (:mod:`sagin.ckm`): the channel follows
    analytically for any MA configuration.
    """

    power: NDArray[np.float64]
    """(..., L) path power ``beta p_l`` (linear)."""
    phase_length_m: NDArray[np.float64]
    """(..., L) length that sets each path's phase ``exp(-j 2 pi d_l / lambda)`` [m]; a common
    offset across paths (e.g. excess lengths ``d_l - d_1``) changes no rate."""
    tx_directions: NDArray[np.float64]
    """(..., L, 3) departure directions u_{t,l} at the BS (unit)."""
    rx_directions: NDArray[np.float64]
    """(..., L, 3) arrival directions u_{r,l}; only the horizontal components act on the MA."""


def a2g_paths(scenario: Scenario, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
    """True path parameters of the links from A2G BS ``bs`` to UAVs at ``uav_positions_m``.

    :param uav_positions_m: (..., 2) horizontal UAV positions [m].
    """
    _check_a2g(scenario, bs)
    rx = scenario.uav_positions_3d(np.asarray(uav_positions_m))
    return channel_model(scenario).a2g_paths(scenario, bs, rx)


# --------------------------------------------------------------------------------------
# Channel models: the propagation model behind one small interface
# --------------------------------------------------------------------------------------


class ChannelModel(Protocol):
    """What the simulator asks of an A2G propagation model (``scenario.channel.model``).

    Everything else follows from these two answers: the MA and BS steering vectors, the path
    form of the channels, the link layer, the channel knowledge map (which Kriges the path
    parameters the model gives at its measurement points) and Eve's channel (the paths at her
    position). A model must be deterministic in the positions (a map of it must exist) and
    keep ``L = scenario.config.channel.num_paths`` paths.
    """

    def a2g_paths(
        self, scenario: Scenario, bs: int, rx_positions_m: NDArray[np.float64]
    ) -> A2GPaths:
        """The ``L`` paths from A2G BS ``bs`` to receivers at ``rx_positions_m`` (..., 3) [m]:
        powers ``beta p_l`` (linear, their sum the large-scale gain), phase lengths [m], and
        unit departure and arrival directions (..., L, 3)."""
        ...

    def fast_fading(
        self, rng: np.random.Generator, shape: tuple[int, ...], scenario: Scenario
    ) -> NDArray[np.complex128]:
        """Per-path fast-fading factors of ``shape`` (..., L) with ``E|f|^2 = 1``."""
        ...


class PaperChannel:
    """The paper's model (Sec. II-B): one direct and ``L - 1`` single-bounce paths via static
    scatterers, the urban LoS-probability path loss (eq. pathloss_A2G) split over the paths by
    elevation, and Rician fast fading per path (``channel.rician_k_db``)."""

    def a2g_paths(
        self, scenario: Scenario, bs: int, rx_positions_m: NDArray[np.float64]
    ) -> A2GPaths:
        ch = scenario.config.channel
        wl = float(scenario.wavelength_m[bs])
        geo = a2g_path_geometry(
            rx_positions_m, scenario.a2g_positions_m[bs], scenario.scatterers_m[bs]
        )
        beta = large_scale_gain(a2g_path_loss_db(geo.distance_m, geo.elevation_deg, wl, ch))
        power = beta[..., None] * path_power_fractions(geo.elevation_deg, ch)
        return A2GPaths(power, geo.path_length_m, geo.tx_directions, geo.rx_directions)

    def fast_fading(
        self, rng: np.random.Generator, shape: tuple[int, ...], scenario: Scenario
    ) -> NDArray[np.complex128]:
        return rician_fading(rng, shape, scenario.config.channel.rician_k_db)


CHANNEL_MODELS: dict[str, ChannelModel] = {"paper": PaperChannel()}
"""``scenario.channel.model`` -> the model; :func:`register_channel_model` adds one."""


def register_channel_model(name: str, model: ChannelModel) -> None:
    """Make ``model`` available as ``scenario.channel.model: <name>`` (e.g. from a plugin,
    :mod:`sagin.plugins`; ``examples/rayleigh_channel.py`` is one).

    :raises ValueError: ``name`` is taken.
    """
    if name in CHANNEL_MODELS:
        raise ValueError(f"channel model {name!r} is already registered")
    CHANNEL_MODELS[name] = model
    CHANNEL_MODEL_NAMES.add(name)


def channel_model(scenario: Scenario) -> ChannelModel:
    """The model ``scenario.channel.model`` names.

    :raises ConfigError: an unknown name (naming the key and the registered models).
    """
    name = scenario.config.channel.model
    try:
        return CHANNEL_MODELS[name]
    except KeyError:
        raise ConfigError(
            f"scenario.channel.model: unknown channel model {name!r}; registered: "
            f"{', '.join(sorted(CHANNEL_MODELS))} (a plugin registers others)"
        ) from None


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
