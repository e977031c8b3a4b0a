"""Per-slot upper bound of the link and MA decisions, with perfect CSI, along a trajectory.

    python -m sagin.baselines.bound --profile quick --episodes 10 --along greedy-ckm

A reference point for every method ("what is possible"): a policy flies its
missions; at every slot of them the bound replaces that policy's link and MA decisions by the
best ones for the positions it flew, on the true channel:

- **links: exhaustive.** Every assignment of the U UAVs to the B base stations or to none
  that respects the capacities and the satellites' visibility, ``(B + 1)^U`` of them; the
  value of an assignment is the sum of its served sets' ergodic secrecy rates, each served
  set evaluated by the link layer (:func:`sagin.phy.link.slot_secrecy_rates`; RZF, MMSE, Eve),
  so each of the ``B 2^U`` sets is evaluated once and the assignments are sums of table
  entries;
- **MA: per UAV and BS**, the rigid-body shift of largest static beamforming gain toward
  that BS (the shift is searched jointly with the link only through this choice, the
  "where tractable" part; interference is suppressed by the precoder, so a UAV's
  shift matters mostly to itself).

The energy of a slot is fixed by the positions, so the slot's best swarm SEE is the best sum
of rates. The mission's bound is ``sum of the slots' best bits / the flown energy``. Its
fading is its own draw from the mission seed (the same statistics as the environment's, not
the same sample). Exhaustive search is tractable for small swarms only (U <= 8; the quick
profile's 5 UAVs: 3125 assignments and at most 4 x 31 link-layer evaluations per slot).

**Relaxation bound (any U, the 20-UAV profile).** :func:`relaxed_slot_bound` drops what can
only lower a rate, and is then solved exactly:

- *no interference and no eavesdropper*: with unit-norm precoder ``w`` and power ``P_b / n``
  the MMSE SINR ``(P_b/n) w^H H^H (Q + sigma^2 I)^-1 H w`` (``Q`` the interference
  covariance, positive semidefinite) is at most ``(P_b / n) sigma_max^2(H) / sigma^2``, the
  single-user rate at the equal power split; the secrecy rate ``[r - r_Eve]^+`` is at most
  ``r``;
- *the best shift per UAV and BS*: ``max_s`` of the ergodic single-user rate over the 9
  rigid-body shifts (at least the rate of the shift actually chosen).

So ``v[u, b, n] = max_s mean_r log2(1 + P_b sigma_max^2(H_{u,b,s,r}) / (n sigma^2))`` bounds
UAV ``u``'s ergodic secrecy rate on BS ``b`` serving ``n`` UAVs, whatever the precoder, the
combiner and the shift. For a fixed load vector ``(n_b)`` the best assignment is a linear
assignment problem (``scipy.optimize.linear_sum_assignment``, ``n_b`` copies of BS ``b`` with
value ``v[:, b, n_b]``); the load vectors are enumerated (at most ``prod (cap_b + 1)``, 6561
at 8/8/8/8) in decreasing order of an optimistic value (each BS's ``n_b`` best UAVs, ignoring
that a UAV has one link), stopping when no remaining one can beat the best found. The result
is the exact maximum of the relaxed problem, an upper bound on the exhaustive bound above
(tested).
"""

from sagin.baselines.bound.missions import (
    METHODS,
    BoundResult,
    mission_bound,
    run_bound,
    summary_table,
    write_bound_evaluation,
)
from sagin.baselines.bound.slots import (
    MAX_UAVS,
    SlotBound,
    achieved_rate_sum,
    local_search_slot,
    relaxed_slot_bound,
    single_user_rate_table,
    slot_bound,
)

__all__ = [
    "MAX_UAVS",
    "METHODS",
    "BoundResult",
    "SlotBound",
    "achieved_rate_sum",
    "local_search_slot",
    "mission_bound",
    "relaxed_slot_bound",
    "run_bound",
    "single_user_rate_table",
    "slot_bound",
    "summary_table",
    "write_bound_evaluation",
]
