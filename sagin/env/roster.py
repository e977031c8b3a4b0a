"""The swarm's roster: which UAVs fly in which slots of a mission (a changing swarm).

Not in the paper, where all ``U`` UAVs fly every slot. With ``scenario.mission.late_joiners``
or ``early_leavers`` above 0 (MODEL.md, "A changing swarm") a mission draws, from its own
seed, which UAVs take off late and which land early, and when:

==================== ===================================================================
UAV ``u`` acts       in the slots ``join[u] <= n < leave[u]`` (slot ``n`` moves it from
                     the slot instant ``n`` to ``n + 1``); 0 and ``N`` for a UAV that flies
                     the whole mission
a late joiner        ``join[u]`` uniform over ``1 .. n_u``, ``n_u`` the last slot from which
                     it reaches its goal at the cruise speed with the heading masks'
                     slack reserve (:func:`latest_join_slots`); it waits at its start
an early leaver      ``leave[u]`` uniform over ``1 .. N - 1``; it lands where it is at
                     that slot instant and owes no arrival
==================== ===================================================================

A UAV that does not act takes no BS slot, spends no energy, keeps no distance from the
others (it is on the ground) and gets no reward: :class:`~sagin.env.swarm.SwarmEnv` reads
:meth:`Roster.active` every slot.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.config import ConfigError
from sagin.config.scenario import MissionConfig
from sagin.env.actions import TOL_M

__all__ = ["Roster", "draw_roster", "full_roster", "latest_join_slots"]


class Roster(NamedTuple):
    """The slots each UAV acts in: ``join[u] <= n < leave[u]``."""

    join: NDArray[np.int64]
    """(U,) first slot UAV ``u`` acts in (0: from the start)."""
    leave: NDArray[np.int64]
    """(U,) slot instant UAV ``u`` lands at (``N``: at its goal, the end of the mission)."""
    num_slots: int
    """``N``, the mission's slots."""

    def active(self, slot: int) -> NDArray[np.bool_]:
        """(U,) bool: the UAVs that act in slot ``slot``."""
        return (self.join <= slot) & (slot < self.leave)

    def landing(self, slot: int) -> NDArray[np.bool_]:
        """(U,) bool: the early leavers whose last slot is ``slot`` (they land at the slot
        instant ``slot + 1``, before the end of the mission)."""
        return (self.leave == slot + 1) & (self.leave < self.num_slots)

    @property
    def changes(self) -> bool:
        """Whether some UAV joins late or lands early."""
        return bool(np.any(self.join > 0) or np.any(self.leave < self.num_slots))


def full_roster(num_agents: int, num_slots: int) -> Roster:
    """Every UAV acts in every slot (the paper's swarm)."""
    return Roster(
        np.zeros(num_agents, np.int64), np.full(num_agents, num_slots, np.int64), num_slots
    )


def latest_join_slots(
    starts_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    num_slots: int,
    step_m: float,
    reserve_m: float,
) -> NDArray[np.int64]:
    """(U,) the last slot ``n_u`` from which UAV ``u``, taking off at its start, reaches its
    goal: ``|goal - start| + reserve <= (N - n) s`` (the heading masks' condition, eq.
    mask_dir, with their slack reserve :func:`sagin.env.actions.slack_reserve_m`); -1 where
    not even slot 0 does."""
    need = (np.linalg.norm(goals_m - starts_m, axis=-1) + reserve_m - TOL_M) / step_m
    return np.floor(num_slots - need + 1e-9).astype(np.int64).clip(-1, num_slots - 1)


def draw_roster(
    rng: np.random.Generator,
    mission: MissionConfig,
    starts_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    step_m: float,
    reserve_m: float,
) -> Roster:
    """A mission's roster (``mission.late_joiners`` and ``mission.early_leavers``), drawn
    from ``rng``: the joiners among the UAVs that can take off at slot 1 or later, then the
    leavers among the others, then each one's slot (module docstring).

    :raises ConfigError: fewer UAVs than ``late_joiners`` can join late in this layout
        (their start-goal lines need the whole mission), naming the key.
    """
    u, n = len(starts_m), mission.num_slots
    roster = full_roster(u, n)
    join, leave = roster.join, roster.leave
    if not mission.changing_swarm:
        return roster
    latest = latest_join_slots(starts_m, goals_m, n, step_m, reserve_m)
    can_join = np.flatnonzero(latest >= 1)
    if len(can_join) < mission.late_joiners:
        raise ConfigError(
            f"scenario.mission.late_joiners: {mission.late_joiners} UAVs should join late, "
            f"but only {len(can_join)} of this mission's start-goal lines leave a slot to wait "
            f"(each needs |goal - start| + {reserve_m:g} m <= (N - 1) v delta_D)"
        )
    joiners = rng.choice(can_join, size=mission.late_joiners, replace=False)
    others = np.setdiff1d(np.arange(u), joiners)
    leavers = rng.choice(others, size=mission.early_leavers, replace=False)
    join[joiners] = rng.integers(1, latest[joiners] + 1)
    leave[leavers] = rng.integers(1, n, size=len(leavers))
    return roster
