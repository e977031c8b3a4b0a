"""Hybrid actions and the per-UAV masks (Sec. IV-B3).

Action of UAV ``u`` (eq. joint_action), as a MultiDiscrete vector:

* ``shift`` MA mode (MAPPO-RB...): ``[heading, link, shift]`` with ``nvec = [K_dir, B, N_sh]``
  (eq. ma_shift_action);
* ``antenna`` MA mode (MAPPO-HR, the "full" actors): ``[heading, link, g_1, ..., g_M]`` with
  each ``g_m`` one of the ``n x n`` candidate grid points, ``nvec = [K_dir, B, G, ..., G]``.

Masks (eqs. mask_dir, mask_link, mask_ma) are what one UAV can know alone, in sb3-contrib's
flattened MultiDiscrete form (the per-dimension masks concatenated); no dimension's mask is
ever all false:

* heading ``k`` is allowed iff the move stays in the area and the goal stays reachable at the
  constant speed with a small reserve, ``||q + s h_k - q_fin|| <= (N - n - 1) s - r``
  (``s = v delta_D``, reserve ``r = 2 m + d_min``). The slack ``(N - n) s - ||q - q_fin||`` can
  only shrink, so the reserve is what lets the resolver steer around a collision late in the
  mission (a 40 deg turn costs 5 m of slack at s = 20 m). If no discrete heading qualifies,
  the heading nearest the goal direction is allowed and the resolver flies the exact goal
  direction, which always qualifies (the area is convex). In the last slot the move lands on
  the goal (only the nearest heading is allowed; the flight is shorter than ``s`` when the UAV
  is closer than ``s``);
* link ``b`` is allowed iff the BS is visible (satellites above ``leo.min_elevation_deg``) and
  it was not full in the previous slot, or the UAV was already served by it (incumbents keep
  their place; the paper's eq. mask_link would evict them). If every visible BS is full, all
  visible BSs are allowed and the capacity resolver decides;
* MA shift ``i`` is allowed iff every shifted antenna lies in the region (eq. mask_ma); grid
  points likewise in ``antenna`` mode.

What needs all UAVs at once (collisions, capacity, MA spacing) is the joint resolver's,
:mod:`sagin.env.resolver`; :mod:`sagin.env.dynamics` applies both to a slot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "TOL_M",
    "ActionLayout",
    "InvalidActionError",
    "goal_directions",
    "heading_masks",
    "heading_vectors",
    "inside_area",
    "link_masks",
    "nearest_heading",
    "random_masked_actions",
    "slack_reserve_m",
]

TOL_M = 1e-6
"""Geometric tolerance of the constraint checks [m]."""


def slack_reserve_m(min_separation_m: float) -> float:
    """Slack the heading masks keep for the collision resolver: ``2 m + d_min`` [m].

    Turning by theta costs ``s (1 - cos theta)`` of slack; with 2 m + d_min a UAV late in the
    mission can still swing at least ``d_min`` sideways around a crossing neighbour.
    """
    return 2.0 + min_separation_m


class InvalidActionError(ValueError):
    """An action outside the action space or forbidden by the current mask."""


@dataclass(frozen=True)
class ActionLayout:
    """Sizes of the hybrid action of one UAV."""

    num_headings: int
    num_links: int
    ma_mode: str
    """``shift`` or ``antenna``."""
    num_shifts: int
    num_grid_points: int
    num_antennas: int

    @property
    def nvec(self) -> NDArray[np.int64]:
        """MultiDiscrete sizes."""
        if self.ma_mode == "shift":
            return np.array([self.num_headings, self.num_links, self.num_shifts], np.int64)
        return np.array(
            [self.num_headings, self.num_links] + [self.num_grid_points] * self.num_antennas,
            np.int64,
        )

    @property
    def offsets(self) -> NDArray[np.int64]:
        """Start of each dimension's segment in the flattened mask."""
        return np.concatenate([[0], np.cumsum(self.nvec)[:-1]]).astype(np.int64)

    @property
    def mask_width(self) -> int:
        """Length of the flattened mask, ``sum(nvec)``."""
        return int(self.nvec.sum())

    def check(self, actions: ArrayLike, num_agents: int) -> NDArray[np.int64]:
        """Validate (U, len(nvec)) integer actions, or raise :class:`InvalidActionError`.

        Integral floats are accepted; NaN, non-integral, complex or non-numeric values are not,
        and the range is checked before any cast.
        """
        try:
            a = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise InvalidActionError(f"actions are not an array: {exc}") from None
        nvec = self.nvec
        if a.shape != (num_agents, nvec.size):
            raise InvalidActionError(
                f"actions must have shape ({num_agents}, {nvec.size}), got {a.shape}"
            )
        if a.dtype.kind not in "iuf":
            raise InvalidActionError(f"actions must be integers, got dtype {a.dtype}")
        if a.dtype.kind == "f" and (not np.all(np.isfinite(a)) or np.any(a != np.round(a))):
            raise InvalidActionError("actions must be integers (no NaN or fractions)")
        bad = (a < 0) | (a >= nvec)
        if np.any(bad):
            u, d = np.argwhere(bad)[0]
            raise InvalidActionError(f"UAV {u}: action[{d}] = {a[u, d]} outside 0..{nvec[d] - 1}")
        return a.astype(np.int64)


def random_masked_actions(
    masks: NDArray[np.bool_], nvec: NDArray[np.int64], rng: np.random.Generator
) -> NDArray[np.int64]:
    """(U, len(nvec)) actions uniform among the allowed values of every dimension.

    The random masked policy of the evaluations; ``masks`` in the flattened layout.
    """
    out = np.empty((masks.shape[0], len(nvec)), np.int64)
    off = 0
    for d, n in enumerate(nvec):
        seg = masks[:, off : off + n]
        out[:, d] = np.argmax(rng.random(seg.shape) * seg, axis=1)  # max of U(0,1) over allowed
        off += n
    return out


def heading_vectors(num_headings: int) -> NDArray[np.float64]:
    """(K, 2) unit headings ``theta_k = 2 pi k / K`` (k = 0 is east, counter-clockwise)."""
    theta = 2 * np.pi * np.arange(num_headings) / num_headings
    return np.stack([np.cos(theta), np.sin(theta)], -1)


def inside_area(
    p: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """(...) whether each point of ``p`` (..., 2) lies in the box ``[lo, hi]`` (within TOL_M)."""
    return np.all((p >= lo - TOL_M) & (p <= hi + TOL_M), axis=-1)


def nearest_heading(directions: NDArray[np.float64], vec: NDArray[np.float64]) -> NDArray[np.int64]:
    """Index of the heading closest in angle to each (U, 2) vector (0 for a zero vector)."""
    return np.argmax(vec @ directions.T, axis=-1)


def heading_masks(
    positions_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    slot: int,
    num_slots: int,
    step_m: float,
    area_lo: NDArray[np.float64],
    area_hi: NDArray[np.float64],
    directions: NDArray[np.float64],
    reserve_m: float = 2.0,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Heading masks (eq. mask_dir) for the move from slot ``slot`` to ``slot + 1``.

    :param reserve_m: slack kept for the collision resolver [m] (:func:`slack_reserve_m`).

    :return: ``(mask (U, K), fallback (U,))``; ``fallback`` marks UAVs whose only allowed
        heading stands for the exact goal direction (or the landing).
    """
    to_goal = goals_m - positions_m
    nearest = nearest_heading(directions, to_goal)
    u = positions_m.shape[0]
    if slot + 1 >= num_slots:  # last move: land on the goal
        mask = np.zeros((u, directions.shape[0]), bool)
        mask[np.arange(u), nearest] = True
        return mask, np.ones(u, bool)
    nxt = positions_m[:, None, :] + step_m * directions[None]  # (U, K, 2)
    reach = (num_slots - slot - 1) * step_m
    ok = inside_area(nxt, area_lo, area_hi)
    ok &= np.linalg.norm(nxt - goals_m[:, None, :], axis=-1) <= reach - reserve_m + TOL_M
    fallback = cast(NDArray[np.bool_], ~ok.any(axis=1))  # numpy's stubs allow a scalar here
    ok[fallback, nearest[fallback]] = True
    return ok, fallback


def link_masks(
    prev_links: NDArray[np.int64],
    prev_load: NDArray[np.int64],
    capacity: NDArray[np.int64],
    visible: NDArray[np.bool_],
) -> NDArray[np.bool_]:
    """Link masks (eq. mask_link, with incumbents kept); (U, B) bool."""
    b = np.arange(capacity.size)
    room = (prev_load < capacity)[None, :] | (prev_links[:, None] == b[None, :])
    mask = visible & room
    empty = ~mask.any(axis=1)
    mask[empty] = visible[empty]
    return mask


def goal_directions(
    positions_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    line_dirs: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(..., 2) unit direction of the forced move: toward the goal, or along the start-goal
    line (``line_dirs``) on the goal itself, where the goal direction is undefined.

    A UAV closer to its goal than one step flies through it and turns back (the constant
    speed has no hover), so a UAV that arrives early oscillates on its line through the goal.
    """
    to_goal = goals_m - positions_m
    dist = np.sqrt(np.sum(to_goal * to_goal, axis=-1, keepdims=True))
    return np.where(dist > TOL_M, to_goal / np.maximum(dist, 1e-300), line_dirs)
