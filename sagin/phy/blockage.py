"""New blockers: buildings put up after the channel knowledge map was measured (not in the
paper; ``scenario.world_change.new_blockers``, MODEL.md "A map that ages").

A blocker is a vertical cylinder standing on the ground, ``(x, y, radius, height)``. An A2G
BS's direct path to a receiver is blocked when the segment between them passes through one
(:func:`direct_path_blocked`); it then loses ``blockage_loss_db`` of its power
(:func:`direct_path_power_factor`). The paper's path loss already averages LoS and NLoS over
a statistical blockage (``P_LoS(theta)``, eq. pathloss_A2G); a new blocker is a deterministic
change on top of it, which the map, measured before it stood, does not know.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import ScenarioConfig

__all__ = ["direct_path_blocked", "direct_path_power_factor", "new_blockers_m", "shadowed_share"]

_CLEARANCE_M = 1.0
"""A blocker stands at least this far (plus its radius) from every A2G BS and fixed Eve."""


def new_blockers_m(cfg: ScenarioConfig) -> NDArray[np.float64]:
    """The ``(n, 4)`` blockers ``(x, y, radius, height)`` [m] of ``cfg.world_change``: centres
    uniform over the area, each at least its radius + 1 m (horizontally) from every A2G BS
    and every fixed Eve (a BS or an Eve inside a building is not what the option models),
    seeded by the world's seed and the change's own. Empty ``(0, 4)`` when there are none.

    :raises ValueError: the area leaves no room for a blocker clear of the stations.
    """
    wc = cfg.world_change
    out = np.zeros((wc.new_blockers, 4))
    if wc.new_blockers == 0:
        return out
    a = cfg.area
    keep_clear = [bs.position_m[:2] for _k, bs in cfg.a2g_stations()]
    keep_clear += [e.position_m[:2] for _k, e in cfg.eavesdroppers()]
    clear = np.array(keep_clear, np.float64)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0xB10C, wc.seed]))
    r = wc.blocker_radius_m
    placed = 0
    for _ in range(1000 * wc.new_blockers):  # rejection sampling; a draw is rarely rejected
        xy = rng.uniform([a.x_min_m, a.y_min_m], [a.x_max_m, a.y_max_m])
        if np.all(np.hypot(*(clear - xy).T) > r + _CLEARANCE_M):
            out[placed] = (xy[0], xy[1], r, wc.blocker_height_m)
            placed += 1
            if placed == wc.new_blockers:
                return out
    raise ValueError(
        f"scenario.world_change.blocker_radius_m: no room in the area for "
        f"{wc.new_blockers} blockers of radius {r:g} m clear of the BSs and Eves"
    )


def direct_path_blocked(
    rx_positions_m: ArrayLike, tx_position_m: ArrayLike, blockers_m: ArrayLike
) -> NDArray[np.bool_]:
    """Whether the segment from ``tx_position_m`` (3,) to each receiver (..., 3) passes
    through any of ``blockers_m`` (n, 4) ``(x, y, radius, height)``: its horizontal
    projection enters the blocker's disc over some interval ``[t_0, t_1]`` of the segment's
    parameter, and the segment's height, linear in ``t``, is below the blocker's height at
    an end of that interval. Touching the cylinder's surface counts as passing.

    :return: (...,) bool.
    """
    rx = np.asarray(rx_positions_m, np.float64)
    tx = np.asarray(tx_position_m, np.float64)
    b = np.asarray(blockers_m, np.float64).reshape(-1, 4)
    if len(b) == 0:
        return np.zeros(rx.shape[:-1], bool)
    d = rx - tx  # (..., 3)
    dh = d[..., None, :2]  # (..., 1, 2)
    w = tx[:2] - b[:, :2]  # (n, 2): the BS relative to each blocker's axis
    qa = np.sum(dh * dh, -1)  # |d_h|^2, (..., 1)
    qb = 2.0 * np.sum(dh * w, -1)  # (..., n)
    qc = np.sum(w * w, -1) - b[:, 2] ** 2  # (n,)
    disc = qb * qb - 4.0 * qa * qc
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        t0 = np.clip((-qb - root) / (2.0 * qa), 0.0, 1.0)
        t1 = np.clip((-qb + root) / (2.0 * qa), 0.0, 1.0)
    enters = (disc >= 0) & (qa > 0) & ((-qb + root) >= 0) & ((-qb - root) <= 2.0 * qa)
    # a receiver straight above the BS: the segment is vertical, inside a disc all along if
    # the BS stands in it (new_blockers_m keeps them apart; another caller may not)
    vertical = (qa == 0) & (qc <= 0)
    t0, t1 = np.where(vertical, 0.0, t0), np.where(vertical, 1.0, t1)
    z0 = tx[2] + t0 * d[..., None, 2]
    z1 = tx[2] + t1 * d[..., None, 2]
    under = np.minimum(z0, z1) <= b[:, 3]
    return np.any((enters | vertical) & under, axis=-1)


def direct_path_power_factor(
    rx_positions_m: ArrayLike, tx_position_m: ArrayLike, blockers_m: ArrayLike, loss_db: float
) -> NDArray[np.float64]:
    """The factor on the direct path's power: ``10^(-loss_db / 10)`` where it is blocked
    (:func:`direct_path_blocked`), 1 elsewhere; (...,)."""
    blocked = direct_path_blocked(rx_positions_m, tx_position_m, blockers_m)
    return np.where(blocked, 10.0 ** (-loss_db / 10.0), 1.0)


def shadowed_share(
    cfg: ScenarioConfig, grid_points: int = 101, blockers_m: ArrayLike | None = None
) -> NDArray[np.float64]:
    """The share of the service area, at the UAVs' flight altitude, where each A2G BS's direct
    path is blocked by ``cfg.world_change``'s new blockers (:func:`direct_path_blocked`;
    ``blockers_m`` (n, 4) instead, where given), in
    BS-index order (the GBSs, then the ABSs): the size of the change a map that ages sees.
    A ``grid_points`` x ``grid_points`` grid over the area, the midpoint rule; all zeros
    when there are no blockers.

    :return: (num_a2g_bs,) shares in [0, 1].
    """
    a = cfg.area
    step_x = (a.x_max_m - a.x_min_m) / grid_points
    step_y = (a.y_max_m - a.y_min_m) / grid_points
    xs = a.x_min_m + step_x * (np.arange(grid_points) + 0.5)
    ys = a.y_min_m + step_y * (np.arange(grid_points) + 0.5)
    x, y = np.meshgrid(xs, ys)
    rx = np.stack([x, y, np.full_like(x, cfg.uav.altitude_m)], -1)
    blockers = new_blockers_m(cfg) if blockers_m is None else blockers_m
    return np.array(
        [direct_path_blocked(rx, bs.position_m, blockers).mean() for _k, bs in cfg.a2g_stations()]
    )
