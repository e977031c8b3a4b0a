"""Link layer: receive combining, RZF/MMSE precoding, SINR, Eve's SINR, secrecy rate (Sec. II-C).

Per base station ``b`` serving the set ``U_b`` of ``n`` UAVs with channels ``H_u`` (M x K):

1. Each UAV's *effective channel* ``h_u = v0_u^H H_u`` uses the dominant left singular vector
   ``v0_u`` (the SVD step of the paper's complexity analysis, Sec. V-E).
2. The BS precodes with RZF over the effective channels, ``W = Heff^H (Heff Heff^H + alpha I)^-1``
   with ``alpha = n sigma^2 / P_b`` (the MMSE precoder) and unit-norm columns, and splits its
   power equally, ``P_{b,u} = P_b / n`` (``docs/MODEL.md``).
3. Each UAV combines with the MMSE receiver given all precoders (Sec. V-B: MMSE transmit and
   receive processing), or with ``v0_u`` (``combining: svd``).
4. SINR (eq. received_sinr), Eve's SINR (eq. for gamma_e), rate ``log2(1 + gamma)`` and, on GBS
   links, secrecy rate ``[log2(1+gamma) - log2(1+gamma_e)]^+`` (eq. r_sec,G), per realization;
   ergodic values are means over realizations.

The steps are :mod:`sagin.phy.beamforming` (1-3) and :mod:`sagin.phy.secrecy` (4); this module
composes them, per base station (:func:`serve_users`, the one place that chooses between the
compiled kernel, :mod:`sagin.phy.kernels`, and the NumPy steps) and per slot for the whole
swarm (:func:`slot_secrecy_rates`). Rates are spectral efficiencies in bit/s/Hz; multiply by
the bandwidth for bit/s. Shapes are batch-first: ``...`` (typically realizations ``R``), ``n``
served UAVs.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import LinkConfig
from sagin.phy import kernels, linalg
from sagin.phy.beamforming import (
    beamformed_channels,
    dominant_left_singular_vectors,
    effective_channels,
    mmse_sinr,
    received_sinr,
    rzf_precoders,
    rzf_regularization,
)
from sagin.phy.fading import FastFading
from sagin.phy.lowrank import LowRankChannels
from sagin.phy.scenario import Scenario
from sagin.phy.secrecy import achievable_rate, eve_sinr, secrecy_rate, strongest_eve_sinr

__all__ = [
    "BSLinkResult",
    "ChannelSource",
    "SlotRates",
    "satellite_elevations_deg",
    "satellite_interference_w",
    "serve_users",
    "slot_secrecy_rates",
    "visible_links",
]


class ChannelSource(Protocol):
    """Anything that supplies channels to the link layer (see :mod:`sagin.ckm.csi`)."""

    def a2g_factors(
        self, bs: int, uav_positions_m: ArrayLike, ma_positions_m: ArrayLike, fading: ArrayLike
    ) -> LowRankChannels: ...

    def a2s_factors(self, bs: int, slot: int, uav_positions_m: ArrayLike) -> LowRankChannels: ...

    def eve_channels(self, bs: int, fading: FastFading) -> NDArray[np.complex128]: ...


class BSLinkResult(NamedTuple):
    """One base station's downlink to its served UAVs, per realization."""

    sinr: NDArray[np.float64]
    """(R, n) legitimate SINR."""
    eve_sinr: NDArray[np.float64] | None
    """(R, n) Eve's SINR, or None on links without an eavesdropper."""
    rate: NDArray[np.float64]
    """(R, n) secrecy rate (GBS) or rate (ABS, LEO) [bit/s/Hz]."""


def serve_users(
    h: ArrayLike | LowRankChannels,
    total_power_w: float,
    noise_w: float,
    link: LinkConfig,
    g_eve: ArrayLike | None = None,
    eve_noise_w: float | ArrayLike | None = None,
    interference_w: ArrayLike | None = None,
) -> BSLinkResult:
    """Precoding, combining and rates of one BS serving ``n`` UAVs with equal power split.

    The one dispatch point of the link layer: channels in multipath path form go to the
    compiled kernel (:func:`sagin.phy.kernels.serve_paths`) when :data:`kernels.ENABLED
    <sagin.phy.kernels.ENABLED>` and it covers them; everything else, and the realizations the
    kernel reports ill-conditioned, to the NumPy reference (:func:`_serve_numpy`).

    :param h: (R, n, M, K) channels of the served UAVs (R may be 1 and broadcasts), or the
        same channels in path form (:class:`~sagin.phy.lowrank.LowRankChannels`; the same result
        to rounding, and faster: ``docs/PERFORMANCE.md``).
    :param g_eve: (R, K) row channel to Eve, or (E, R, K) to each of E Eves (the secrecy rate
        is then against the strongest, non-colluding Eves; :func:`strongest_eve_sinr`), or None
        if the link has no eavesdropper.
    :param eve_noise_w: Eve's noise power [W]: a float, or (E,) with several Eves.
    :param interference_w: (n,) or (R, n) power of other transmitters at each UAV after its
        combiner [W], added to the noise of its SINR (not known to the precoder); single-path
        (A2S) channels only (:func:`satellite_interference_w`).
    """
    if g_eve is not None and eve_noise_w is None:
        raise ValueError("eve_noise_w is required with g_eve")
    several_eves = False
    if g_eve is None:
        eve_noise_w = None  # a link without an eavesdropper ignores it
    elif np.ndim(g_eve) == 3 and np.shape(g_eve)[0] > 1:
        several_eves = True
    else:  # one Eve, as (R, K) or as (1, R, K): the paper's case
        g_eve = np.asarray(g_eve).reshape(np.shape(g_eve)[-2:])
        eve_noise_w = float(np.asarray(eve_noise_w, dtype=np.float64).reshape(-1)[0])
    if isinstance(h, LowRankChannels) and h.rx.shape[1] == 1:
        return _serve_one_path(h, total_power_w, noise_w, link, g_eve, eve_noise_w, interference_w)
    if interference_w is not None:
        raise ValueError("interference_w: only single-path (A2S) channels take it")
    if (
        kernels.ENABLED
        and not several_eves  # the kernel computes one Eve's SINR; several take NumPy
        and isinstance(h, LowRankChannels)
        and kernels.serve_applies(h.rx, h.gains, h.tx, g_eve)
    ):
        n = h.rx.shape[0]
        alpha = rzf_regularization(n, noise_w, total_power_w, link.rzf_regularization)
        sinr, esinr, solved = kernels.serve_paths(
            h.rx,
            h.gains,
            h.tx,
            total_power_w,
            noise_w,
            alpha,
            link.combining,
            g_eve,
            eve_noise_w,  # type: ignore[arg-type]  # a float (or None) here
        )
        if not solved.all():
            # The rare ill-conditioned realization: the reference answers for it.
            bad = ~solved
            ref = _serve_numpy(
                LowRankChannels(h.rx, h.gains[bad], h.tx),
                total_power_w,
                noise_w,
                link,
                None if g_eve is None else np.asarray(g_eve)[bad],
                eve_noise_w,
            )
            sinr[bad] = ref.sinr
            if esinr is not None:
                assert ref.eve_sinr is not None
                esinr[bad] = ref.eve_sinr
        if esinr is None:
            return BSLinkResult(sinr, None, achievable_rate(sinr))
        return BSLinkResult(sinr, esinr, secrecy_rate(sinr, esinr))
    return _serve_numpy(h, total_power_w, noise_w, link, g_eve, eve_noise_w)


def _serve_one_path(
    h: LowRankChannels,
    total_power_w: float,
    noise_w: float,
    link: LinkConfig,
    g_eve: ArrayLike | None,
    eve_noise_w: float | ArrayLike | None,
    interference_w: ArrayLike | None = None,
) -> BSLinkResult:
    """:func:`serve_users` for single-path channels (A2S), in closed form.

    ``H_u = g a_r a_t^H``, so ``v0 = a_r / ||a_r||``, ``h_eff = g ||a_r|| a_t^H``, and every
    precoder reaches UAV u along ``a_r``: MMSE and SVD combining both reduce to matched
    filtering, ``gamma_u`` from ``h_eff,u w_k`` alone.
    """
    n = h.rx.shape[0]
    power = np.full(n, total_power_w / n)
    h_eff, w = _one_path_precoders(h, total_power_w, noise_w, link)
    views = (h_eff @ w)[..., :, None, :]  # (R, n, 1, n)
    noise = noise_w if interference_w is None else noise_w + np.asarray(interference_w, float)
    sinr = received_sinr(views, np.ones(views.shape[:-1]), power, noise)
    return _with_eve(sinr, w, power, g_eve, eve_noise_w)


def _one_path_precoders(
    h: LowRankChannels, total_power_w: float, noise_w: float, link: LinkConfig
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Effective channels ``h_eff = g ||a_r|| a_t^H`` (R, n, K) and RZF precoders (R, K, n) of
    single-path channels."""
    scale = h.gains[..., 0] * linalg.norms(h.rx[:, 0, :])  # (R, n)
    h_eff = scale[..., None] * np.conj(h.tx[:, 0, :])  # (R, n, K)
    return h_eff, rzf_precoders(h_eff, noise_w, total_power_w, link.rzf_regularization)


def satellite_interference_w(
    scenario: Scenario,
    source: ChannelSource,
    slot: int,
    uav_positions_m: NDArray[np.float64],
    links: NDArray[np.int64],
    elevations_deg: NDArray[np.float64],
) -> dict[int, NDArray[np.float64]]:
    """Co-channel interference of the satellites' downlinks at every LEO-served UAV [W].

    UAV ``u`` served by satellite ``b`` combines with ``v_u = a_r,b / ||a_r,b||`` (matched to its
    own satellite); satellite ``b'`` on the same carrier, serving ``S'`` with RZF precoders
    ``w'_k`` and power ``P' / |S'|`` each, reaches it along its own one path ``g' a_r' a_t'^H``:
    ``I_u = sum_{b' != b} sum_{k in S'} P'/|S'| |g'|^2 |v_u^H a_r'|^2 |a_t'^H w'_k|^2``, zero where
    ``b'`` is below the UAV's horizon (the Earth blocks it).

    :param links: (U,) serving BS per UAV. :param elevations_deg: (S, U) from
        :func:`satellite_elevations_deg`.
    :return: satellite -> (n_b,) interference of its served UAVs, in the order of
        ``flatnonzero(links == b)``.
    """
    cfg = scenario.config
    first = scenario.first_satellite
    sats = [b for b in range(first, scenario.num_bs) if np.any(links == b)]
    served = {b: np.flatnonzero(links == b) for b in sats}
    own = {b: source.a2s_factors(b, slot, uav_positions_m[served[b]]) for b in sats}
    precoders = {
        b: _one_path_precoders(
            own[b], float(scenario.tx_power_w[b]), scenario.uav_noise_w, cfg.link
        )[1][0]  # (K_s, n_b): the A2S channel has one realization
        for b in sats
    }
    out: dict[int, NDArray[np.float64]] = {}
    for b in sats:
        v = own[b].rx[:, 0, :] / linalg.norms(own[b].rx[:, 0, :], keepdims=True)  # (n_b, K_u)
        total = np.zeros(served[b].size)
        for b2 in sats:
            if b2 == b or not np.isclose(scenario.wavelength_m[b2], scenario.wavelength_m[b]):
                continue
            cross = source.a2s_factors(b2, slot, uav_positions_m[served[b]])  # b2 -> b's UAVs
            rx_gain = np.abs(np.sum(np.conj(v) * cross.rx[:, 0, :], axis=-1)) ** 2  # (n_b,)
            beams = np.abs(np.conj(cross.tx[:, 0, :]) @ precoders[b2]) ** 2  # (n_b, n_b2)
            p2 = float(scenario.tx_power_w[b2]) / served[b2].size
            visible = elevations_deg[b2 - first, served[b]] > 0.0
            total += visible * np.abs(cross.gains[0, :, 0]) ** 2 * rx_gain * p2 * beams.sum(-1)
        out[b] = total
    return out


def _serve_numpy(
    h: ArrayLike | LowRankChannels,
    total_power_w: float,
    noise_w: float,
    link: LinkConfig,
    g_eve: ArrayLike | None,
    eve_noise_w: float | ArrayLike | None,
) -> BSLinkResult:
    """:func:`serve_users` in NumPy, batched over realizations: the reference formulation
    (dominant singular vectors, RZF, MMSE or SVD combining, Eve), function by function."""
    if isinstance(h, LowRankChannels):
        n = h.rx.shape[0]
    else:
        h = np.ascontiguousarray(h)  # see sagin.phy.linalg.dominant_left_singular_vectors
        n = h.shape[-3]
    power = np.full(n, total_power_w / n)
    v0 = dominant_left_singular_vectors(h)
    h_eff = effective_channels(h, v0)
    w = rzf_precoders(h_eff, noise_w, total_power_w, link.rzf_regularization)
    if link.combining == "mmse":
        # Path form: the MMSE SINR in each UAV's q = min(M, L) dimensional receive subspace.
        t = h.receive_views(w) if isinstance(h, LowRankChannels) else beamformed_channels(h, w)
        sinr = mmse_sinr(t, power, noise_w)
    else:
        # v0^H H_u w_k = h_eff,u w_k: the combined views need no M-dimensional products.
        views = (h_eff @ w)[..., :, None, :]  # (R, n, 1, n): [u, 0, k] = h_eff,u w_k
        sinr = received_sinr(views, np.ones(views.shape[:-1]), power, noise_w)
    return _with_eve(sinr, w, power, g_eve, eve_noise_w)


def _with_eve(
    sinr: NDArray[np.float64],
    w: NDArray[np.complex128],
    power: NDArray[np.float64],
    g_eve: ArrayLike | None,
    eve_noise_w: float | ArrayLike | None,
) -> BSLinkResult:
    """Rates from the legitimate SINR, and Eve's SINR and the secrecy rate where she listens
    (the strongest Eve's where several do)."""
    if g_eve is None:
        return BSLinkResult(sinr, None, achievable_rate(sinr))
    if eve_noise_w is None:
        raise ValueError("eve_noise_w is required with g_eve")
    if np.ndim(g_eve) == 3:
        ge = strongest_eve_sinr(g_eve, w, power, eve_noise_w)
    else:
        ge = eve_sinr(g_eve, w, power, float(eve_noise_w))  # type: ignore[arg-type]
    return BSLinkResult(sinr, ge, secrecy_rate(sinr, ge))


class SlotRates(NamedTuple):
    """Rates of the whole swarm in one slot, per realization (zeros where unserved)."""

    rate: NDArray[np.float64]
    """(R, U) achieved secrecy rate R_u^sec (eq. actual_secrecy_rate) [bit/s/Hz]."""
    sinr: NDArray[np.float64]
    """(R, U) legitimate SINR (0 where unserved)."""
    eve_sinr: NDArray[np.float64]
    """(R, U) Eve's SINR on GBS links (0 elsewhere)."""

    def ergodic_rate(self) -> NDArray[np.float64]:
        """(U,) mean secrecy rate over realizations [bit/s/Hz]."""
        return self.rate.mean(axis=0)


def satellite_elevations_deg(
    scenario: Scenario, slot: int, uav_positions_m: ArrayLike
) -> NDArray[np.float64]:
    """(S, U) elevation of each satellite seen from each UAV at slot instant ``slot`` [deg]."""
    rx = scenario.uav_positions_3d(np.asarray(uav_positions_m))
    d = scenario.sat_positions_m[:, slot, None, :] - rx[None]
    return np.degrees(np.arcsin(d[..., 2] / np.linalg.norm(d, axis=-1)))


def visible_links(
    scenario: Scenario, uav_positions_m: ArrayLike, slot: int, min_elevation_deg: float
) -> NDArray[np.bool_]:
    """(U, B) bool: the BSs that can serve UAVs at ``uav_positions_m`` (U, 2) [m] at slot
    instant ``slot``: every A2G BS, and each satellite at least ``min_elevation_deg`` above the
    UAV's horizon (the visibility part of eq. mask_link)."""
    pos = np.asarray(uav_positions_m)
    vis = np.ones((len(pos), scenario.num_bs), bool)
    vis[:, scenario.first_satellite :] = (
        satellite_elevations_deg(scenario, slot, pos) >= min_elevation_deg
    ).T
    return vis


def slot_secrecy_rates(
    scenario: Scenario,
    uav_positions_m: ArrayLike,
    links: ArrayLike,
    ma_positions_m: ArrayLike,
    slot: int,
    fading: FastFading,
    source: ChannelSource,
) -> SlotRates:
    """Every UAV's achieved secrecy rate in one slot (eq. actual_secrecy_rate).

    Loops over the ``B`` base stations only; everything per UAV and realization is batched.

    :param uav_positions_m: (U, 2) horizontal positions [m].
    :param links: (U,) int serving BS per UAV, ``-1`` for none.
    :param ma_positions_m: (U, M, 2) MA positions [m].
    :param slot: slot instant index (satellite positions).
    :param fading: this slot's :class:`~sagin.phy.fading.FastFading`.
    :param source: where the channels come from: a :class:`~sagin.ckm.csi.CSISource`
        (``PerfectCSI`` for the true channel, ``CKMCSI`` for the map's), the one route to every
        channel.
    :raises ValueError: a link index out of range or a BS over its capacity (the environment's
        resolver must prevent both).
    """
    pos = np.asarray(uav_positions_m, dtype=np.float64)
    ma = np.asarray(ma_positions_m, dtype=np.float64)
    u = pos.shape[0]
    links = _checked_links(scenario, links, u)
    r = fading.num_realizations
    rate = np.zeros((r, u))
    sinr = np.zeros((r, u))
    esinr = np.zeros((r, u))
    first_sat = scenario.first_satellite
    satellites = np.unique(links)
    satellites = satellites[satellites >= first_sat]
    elev = satellite_elevations_deg(scenario, slot, pos) if satellites.size else None
    leo_interference: dict[int, NDArray[np.float64]] = {}
    if scenario.config.link.leo_interference and satellites.size > 1:
        assert elev is not None
        leo_interference = satellite_interference_w(scenario, source, slot, pos, links, elev)
    for b in range(scenario.num_bs):
        served = np.flatnonzero(links == b)
        if served.size == 0:
            continue
        res = _serve_station(
            scenario, source, b, served, pos, ma, slot, fading, leo_interference.get(b)
        )
        out_rate = np.broadcast_to(res.rate, (r, served.size))
        out_sinr = np.broadcast_to(res.sinr, (r, served.size))
        if b >= first_sat:
            # Below the horizon the Earth blocks the satellite: no service (docs/MODEL.md).
            assert elev is not None
            visible = elev[b - first_sat, served] > 0.0
            out_rate, out_sinr = out_rate * visible, out_sinr * visible
        rate[:, served] = out_rate
        sinr[:, served] = out_sinr
        if res.eve_sinr is not None:
            esinr[:, served] = res.eve_sinr
    return SlotRates(rate, sinr, esinr)


def _checked_links(scenario: Scenario, links: ArrayLike, u: int) -> NDArray[np.int64]:
    """``links`` as a (U,) integer array of BS indices or -1, or ValueError."""
    out = np.asarray(links)
    if out.shape != (u,) or not np.issubdtype(out.dtype, np.integer):
        raise ValueError(f"links must be an integer array of shape ({u},), got {out.shape}")
    if np.any((out < -1) | (out >= scenario.num_bs)):
        raise ValueError(f"link indices must be in -1..{scenario.num_bs - 1}, got {out}")
    return out


def _serve_station(
    scenario: Scenario,
    source: ChannelSource,
    b: int,
    served: NDArray[np.intp],
    pos: NDArray[np.float64],
    ma: NDArray[np.float64],
    slot: int,
    fading: FastFading,
    interference_w: NDArray[np.float64] | None,
) -> BSLinkResult:
    """BS ``b``'s downlink to the UAVs ``served`` (:func:`serve_users` on the source's channels),
    or ValueError where they exceed its capacity."""
    if served.size > scenario.capacity[b]:
        raise ValueError(
            f"{scenario.names[b]} serves {served.size} UAVs, over its capacity "
            f"{scenario.capacity[b]} (eq. association_capacity)"
        )
    # Channels in path form: serve_users works on the L paths, not the M x K matrices.
    if b < scenario.first_satellite:
        # The whole swarm's paths, then the served UAVs': a CSI source asked at the same
        # positions in the same slot (candidate gains) answers from its memo.
        h = source.a2g_factors(b, pos, ma, fading.uav[b]).take(served)
    else:
        h = source.a2s_factors(b, slot, pos[served])
    g_eve = source.eve_channels(b, fading) if b in scenario.eavesdropped else None
    return serve_users(
        h,
        float(scenario.tx_power_w[b]),
        scenario.uav_noise_w,
        scenario.config.link,
        g_eve,
        scenario.eve_noises_w,
        interference_w,
    )
