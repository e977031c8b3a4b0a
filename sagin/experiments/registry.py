"""The experiments of the paper's Sec. V as lists of runs.

An :class:`Experiment` is a set of arms (a curve, a bar or a table row: a variant with
overrides); crossed with seeds it gives :class:`RunSpec` s, one run folder each. The lists
follow the paper:

==============  ===============  ============================================================
name            paper            arms
==============  ===============  ============================================================
compare         Fig. fig4        MAPPO-RBHR-CKM/CSI, IPPO-CSI, MADDPG-CSI, AO-Joint/FPA/GN/
                                 Straight-CSI
ablation        Fig. fig6        MAPPO-RBHR-CSI and its HR, RB, NoTra, NoMA, NoLink variants
sweep-lr        Fig. fig5a       MAPPO-RBHR-CKM at four learning rates
sweep-ff        Fig. fig5b       MAPPO-RBHR-CKM at four numbers of fast-fading realizations
sweep-shifts    Fig. fig5c       MAPPO-RBHR-CKM at N_sh = 1, 4, 9, 16, 25 rigid-body shifts
ao-budget       (not a figure)   AO-Joint-CSI and AO-FPA-CSI as restarts R x iterations I_ao
                                 grow, with each budget's per-slot time
sweep-channel   (not a figure)   AO-Joint/FPA-CSI and MAPPO-RBHR-CSI with/without MA over paths
                                 L, Rician K and MA region D, with the static MA gain
sweep-size      (not a figure)   MAPPO-RBHR-CKM trained at the profile's U flown at other swarm
                                 sizes, against a model trained at each size and AO-Joint-CSI
sweep-map-age   (not a figure)   MAPPO-RBHR-CKM/CSI trained in the map's world flown after a share
                                 of the scatterers moved (old map and remapped), AO-Joint-CSI
sweep-churn     (not a figure)   MAPPO-RBHR-CKM trained on the whole swarm flown with UAVs that
                                 join late and land early, a model trained so, AO-Joint-CSI
sweep-load      (not a figure)   MAPPO-RBHR-CSI, its RB variant, IPPO-CSI and AO-Joint-CSI with
                                 every BS capacity at the default and below the swarm's demand
headline        Fig. fig4        MAPPO-RBHR-CKM and the CSI learners against AO-Joint-CSI at its
                                 strongest measured budget, its default and its smallest
training        Fig. fig3        MAPPO-RBHR-CKM: return, SEE and critic loss per episode
complexity      Table            the rows of Table online_complexity: one short run each, whose
                online_complex.  networks and AO loops are counted and timed
overhead        Table            the rows of Table csi_overhead2 from the CSI sources' counters
                csi_overhead2
==============  ===============  ============================================================

Experiment profiles (``--profile``) resolve to a configuration profile plus what every run of
the experiment adds (:data:`PROFILES`).
"""

from __future__ import annotations

import fnmatch
import heapq
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple, cast

import numpy as np
import yaml

from sagin.env.missions import DEV_SEED, MISSION_BLOCKS
from sagin.experiments import age_points, channel_points, churn_points, load_points, size_points

__all__ = [
    "AO_BUDGETS",
    "AO_VARIANTS",
    "EXPERIMENTS",
    "EXTRA_ARMS",
    "PROFILES",
    "STRONGEST_AO",
    "Arm",
    "Experiment",
    "ExperimentProfile",
    "RunSpec",
    "budget_label",
    "eval_seed",
    "expected_cost",
    "get_experiment",
    "register_arm",
]

RunKind = str
"""The kind of a run: the key of the method that runs it (:mod:`sagin.experiments.methods`:
``learned``, ``ao``, ``greedy``, ``bound``, ``probe``, or a plugin's)."""

AO_VARIANTS = ("ao-joint-csi", "ao-fpa-csi", "ao-gn-csi", "ao-straight-csi")

EVAL_SEED = DEV_SEED
"""First mission seed of the final evaluations by default (:data:`sagin.env.missions.DEV_SEED`);
``--missions test`` takes the sealed block instead (:func:`eval_seed`)."""


def eval_seed(spec: RunSpec) -> int:
    """First mission seed of ``spec``'s final evaluation: its block's
    (:data:`sagin.env.missions.MISSION_BLOCKS`)."""
    try:
        return MISSION_BLOCKS[spec.missions]
    except KeyError:
        raise ValueError(
            f"--missions: {spec.missions!r} is not a mission block ({', '.join(MISSION_BLOCKS)})"
        ) from None


COUNTER_SEED = 30_000
"""First mission seed of the counter and timing missions (``complexity``, ``overhead``): apart
from training, model selection and the final evaluations."""


def _costs() -> dict[str, Any]:
    """``costs.yaml`` beside this module: the measured relative costs (package data)."""
    text = (Path(__file__).with_name("costs.yaml")).read_text(encoding="utf-8")
    return cast(dict[str, Any], yaml.safe_load(text))


_COSTS = _costs()

RELATIVE_COST: dict[str, float] = dict(_COSTS["relative_cost"])
"""Wall time of a run relative to a MAPPO-RBHR-CKM run on 2 busy cores, by arm label, variant
or run kind (``costs.yaml``, which says where each was measured): the longest runs are
started first so that the last one does not run alone."""


def projected_wall_s(costs: Sequence[float], cores: int, unit_s: float) -> float:
    """Wall time of runs of these :func:`expected_cost` on ``cores`` (one run per core,
    longest first onto the first free core, as the local and Ray backends start them).

    A projection: each run's cost in MAPPO runs times ``unit_s``; runs on a machine with
    more cores are assumed as fast as on the 2-core one.
    """
    if cores < 1:
        raise ValueError(f"cores must be >= 1, got {cores}")
    free = [0.0] * min(cores, max(1, len(costs)))  # each core's finish time (a heap)
    for c in sorted(costs, reverse=True):
        heapq.heappush(free, heapq.heappop(free) + c * unit_s)
    return max(free)


PROFILE_RELATIVE_COST: dict[str, dict[str, float]] = {
    profile: dict(costs) for profile, costs in _COSTS["profile_relative_cost"].items()
}
"""Where a profile's measured cost departs from :data:`RELATIVE_COST` (by arm, variant or
kind)."""


_BUDGET = re.compile(r"^[a-z-]+:R(\d+)xI(\d+)")


def budget_scale(label: str) -> float:
    """An AO budget arm's time relative to the default budget R x I = 2 x 3: proportional to
    the restarts, and a measured factor for more iterations (``costs.yaml``'s ``ao_budget``;
    most slots stop early). 1 for any other label."""
    m = _BUDGET.match(label)
    if m is None:
        return 1.0
    budget = _COSTS["ao_budget"]
    restarts, iterations = int(m.group(1)), int(m.group(2))
    more = budget["more_iterations_factor"] if iterations > budget["default_iterations"] else 1.0
    return restarts / budget["default_restarts"] * more


def size_scale(label: str) -> float:
    """A ``sweep-size`` arm's time at U UAVs relative to U = 20 (``<method>:U<U>``): the
    measured seconds per training mission at U over those at 20 (``costs.yaml``'s
    ``size_scale``, PERFORMANCE.md's scaling table), linear in U between the measured sizes.
    1 for any other label."""
    m = re.match(r"^[a-z0-9-]+:U(\d+)$", label)
    if m is None:
        return 1.0
    table = {int(u): float(x) for u, x in _COSTS["size_scale"].items()}
    sizes = sorted(table)
    return float(np.interp(int(m.group(1)), sizes, [table[u] for u in sizes]))


def expected_cost(spec: RunSpec) -> float:
    """A run's wall time relative to a MAPPO run of its profile (:data:`PROFILE_RELATIVE_COST`
    of the profile, then :data:`RELATIVE_COST`; by arm, variant, then kind; an AO budget arm
    scaled by :func:`budget_scale`, a swarm-size arm by :func:`size_scale`)."""
    for table in (PROFILE_RELATIVE_COST.get(spec.profile, {}), RELATIVE_COST):
        for key in (spec.label, spec.variant, spec.kind):
            if key in table:
                return table[key] * budget_scale(spec.label) * size_scale(spec.label)
    raise KeyError(f"no relative cost for run kind {spec.kind!r}")


class ExperimentProfile(NamedTuple):
    """What ``--profile`` means for an experiment."""

    config_profile: str
    """The configuration profile of every run (``sagin/configs/<name>.yaml``)."""
    overrides: tuple[str, ...]
    """``key=value`` overrides added to every run."""
    eval_episodes: int
    """Missions of each run's final evaluation on the true channel (one seed each)."""
    mappo_run_s: float
    """Measured wall time of one MAPPO-RBHR-CKM run of this profile with every core of a
    2-core machine busy (the unit of :func:`expected_cost`, for projections)."""


PROFILES: dict[str, ExperimentProfile] = {
    # mappo_run_s: costs.yaml, which says where each was measured.
    "quick": ExperimentProfile("quick", (), 10, float(_COSTS["mappo_run_s"]["quick"])),
    "paper": ExperimentProfile("paper", (), 20, float(_COSTS["mappo_run_s"]["paper"])),
    "swarm20": ExperimentProfile("swarm20", (), 10, float(_COSTS["mappo_run_s"]["swarm20"])),
}


class Arm(NamedTuple):
    """One curve, bar or table row of an experiment."""

    label: str
    """Name in figures and tables, unique in the experiment."""
    variant: str
    """A learned variant (``sagin.variants.VARIANTS``) or an AO variant (:data:`AO_VARIANTS`)."""
    kind: RunKind
    overrides: tuple[str, ...] = ()
    """``key=value`` overrides of this arm (a sweep's value)."""


class RunSpec(NamedTuple):
    """One run: an arm of an experiment on one seed; one run folder."""

    experiment: str
    label: str
    variant: str
    kind: RunKind
    seed: int
    profile: str
    """The configuration profile (``quick``/``paper``)."""
    overrides: tuple[str, ...]
    """Experiment-profile overrides, then the arm's."""
    eval_episodes: int
    train_args: tuple[str, ...] = ()
    """Extra ``train.py`` arguments (e.g. ``--eval-every`` for cost estimates)."""
    missions: str = "dev"
    """The block of the final evaluation's missions (:data:`sagin.env.missions.MISSION_BLOCKS`):
    ``dev`` (the development missions) or ``test`` (the sealed test block)."""

    @property
    def run_name(self) -> str:
        """The run folder's name, ``<label>__s<seed>`` with path-safe characters."""
        return f"{safe_name(self.label)}__s{self.seed}"


def safe_name(text: str) -> str:
    """``text`` with every character outside ``[A-Za-z0-9._-]`` replaced by ``-``."""
    return re.sub(r"[^A-Za-z0-9._-]", "-", text)


@dataclass(frozen=True)
class Experiment:
    """A named list of arms and how its results are shown."""

    name: str
    paper_ref: str
    """The figure or table of the paper it reproduces."""
    title: str
    arms: Callable[[str], tuple[Arm, ...]]
    """The arms for a configuration profile (sweep values can depend on it)."""
    output: Literal[
        "curves",
        "sweep",
        "training",
        "complexity",
        "overhead",
        "budget",
        "channel",
        "size",
        "map_age",
        "load",
        "churn",
    ]
    """What the aggregation draws: SEE curves and final-SEE bars, the training panels of
    Fig. fig3, one of the two tables, an optimizer's SEE against its per-slot time, the
    channel study's MA gains against the channel (:mod:`sagin.experiments.channel`), SEE
    against the swarm size (:mod:`sagin.experiments.size`), against the world's change since
    the map was measured (:mod:`sagin.experiments.map_age`), the reward and critic claims
    against the BS capacities (:mod:`sagin.experiments.load`) or SEE against the UAVs that join
    late and land early (:mod:`sagin.experiments.churn`)."""
    reference: str | None = None
    """The label relative gains are computed against."""
    one_seed: bool = False
    """Tables: one run per arm (seed 0) whatever ``--seeds`` says."""
    serial: bool = False
    """Run one at a time (measured inference times must not share the cores)."""
    run_overrides: tuple[str, ...] = ()
    """Overrides added to every run of this experiment (e.g. a one-mission training for the
    complexity table, whose counts do not depend on trained weights)."""
    paper_notes: dict[str, str] = field(default_factory=dict)
    """What the paper reports for an arm, quoted for the tables."""
    transfers: Callable[[str, str], tuple[tuple[str, tuple[str, ...]], ...]] | None = None
    """Where the learned arms of :attr:`transfer_labels` fly their trained models besides
    their own configuration, per profile and arm label: ``(suffix, overrides)``, each model's
    evaluation
    folder ``evaluation-<suffix>`` (``evaluation-final-<suffix>``, ...) with those
    overrides added (``sweep-size``: the U0 model at every other swarm size)."""
    transfer_labels: tuple[str, ...] = ()
    """The arms whose runs do the :attr:`transfers` evaluations."""
    transfer_from: tuple[str, ...] = ()
    """The evaluation folders whose models fly the :attr:`transfers` (``evaluation-final``:
    the final model only, where the experiment's tables read no other); every model's
    where empty."""

    def transfer_evaluations(
        self, spec: RunSpec, folders: Sequence[str]
    ) -> list[tuple[str, tuple[str, ...]]]:
        """``(folder, overrides)`` of the extra evaluations of ``spec``'s run, one per
        evaluation folder of ``folders`` (its models') and transfer; none for an arm outside
        :attr:`transfer_labels`."""
        if self.transfers is None or spec.label not in self.transfer_labels:
            return []
        return [
            (f"{folder}-{suffix}", sets)
            for suffix, sets in self.transfers(spec.profile, spec.label)
            for folder in folders
            if not self.transfer_from or folder in self.transfer_from
        ]

    def all_arms(self, profile: str) -> tuple[Arm, ...]:
        """The experiment's arms for ``profile``, then those registered by plugins
        (:func:`register_arm`)."""
        return (*self.arms(profile), *EXTRA_ARMS.get(self.name, ()))

    def runs(
        self,
        profile: str,
        seeds: int | None = None,
        only: tuple[str, ...] = (),
        extra_overrides: tuple[str, ...] = (),
        train_args: tuple[str, ...] = (),
        missions: str = "dev",
    ) -> list[RunSpec]:
        """The runs of the experiment at ``profile`` on seeds ``0 .. seeds-1``.

        :param seeds: number of seeds (default: the configuration's ``train.num_seeds``).
        :param only: restrict to these labels or shell patterns of labels (``ao-*``; empty:
            all).
        :param missions: the final evaluations' block, ``dev`` or ``test`` (the sealed one).
        :raises ValueError: an unknown arm or mission block.
        """
        if missions not in MISSION_BLOCKS:
            raise ValueError(
                f"--missions: {missions!r} is not a mission block ({', '.join(MISSION_BLOCKS)})"
            )
        prof = PROFILES[profile]
        if seeds is None:
            from sagin.config import load_config

            seeds = load_config(prof.config_profile).train.num_seeds
        n_seeds = 1 if self.one_seed else seeds
        arms = self.all_arms(prof.config_profile)
        labels = [a.label for a in arms]
        unknown = {o for o in only if o not in labels and not fnmatch.filter(labels, o)}
        if unknown:
            raise ValueError(f"{self.name}: no arm {sorted(unknown)} (arms: {labels})")
        picked = {lab for o in only for lab in ([o] if o in labels else fnmatch.filter(labels, o))}
        base = (*prof.overrides, *self.run_overrides, *extra_overrides)
        return [
            RunSpec(
                self.name,
                arm.label,
                arm.variant,
                arm.kind,
                seed,
                prof.config_profile,
                (*base, *arm.overrides),
                1 if self.one_seed else prof.eval_episodes,
                train_args,
                missions,
            )
            for arm in arms
            if not only or arm.label in picked
            for seed in range(n_seeds)
        ]


def _fixed(*arms: Arm) -> Callable[[str], tuple[Arm, ...]]:
    return lambda profile: arms


def _learned(*names: str) -> tuple[Arm, ...]:
    return tuple(Arm(n, n, "learned") for n in names)


def _ao(*names: str) -> tuple[Arm, ...]:
    return tuple(Arm(n, n, "ao") for n in names)


def _sweep(key: str, short: str, values: dict[str, list[str]]) -> Callable[[str], tuple[Arm, ...]]:
    def arms(profile: str) -> tuple[Arm, ...]:
        return tuple(
            Arm(f"{short}={v}", "mappo-rbhr-ckm", "learned", (f"{key}={v}",))
            for v in values[profile]
        )

    return arms


AO_BUDGETS: tuple[tuple[int, int], ...] = (
    (1, 1), (2, 3), (4, 3), (2, 10), (8, 10), (16, 10), (32, 10), (64, 10), (120, 10),
)  # fmt: skip
"""(R restarts, I_ao iterations) of the AO budget curve, cheapest first. ``(2, 3)`` is the
default (``config.ao``); R = 120 with ~5.5 allowed headings per slot is the paper's
R n_dir = 660 CSI acquisitions per UAV and slot (Table csi_overhead2)."""


STRONGEST_AO: tuple[int, int] = (8, 10)
"""(R, I_ao) of the strongest AO-Joint-CSI measured on the development missions at 20 UAVs
(``results/ao-budget/swarm20/``): the budget the headline compares against."""


def budget_label(variant: str, restarts: int, iterations: int, objective: str = "slot") -> str:
    """``ao-joint-csi:R2xI3`` (``:mission`` appended for ``ao.objective: mission``): the arm
    of one AO budget."""
    return f"{variant}:R{restarts}xI{iterations}" + ("" if objective == "slot" else f":{objective}")


def _budget_arm(variant: str, r: int, i: int, objective: str = "slot") -> Arm:
    sets: tuple[str, ...] = (f"ao.restarts={r}", f"ao.iterations={i}")
    if objective != "slot":
        sets += (f"ao.objective={objective}",)
    return Arm(budget_label(variant, r, i, objective), variant, "ao", sets)


def _channel_arms(profile: str) -> tuple[Arm, ...]:
    """The arms of ``sweep-channel`` (:func:`sagin.experiments.channel_points.arm_specs`)."""
    return tuple(
        Arm(label, variant, "ao" if kind == "ao" else "learned", sets)
        for label, variant, kind, sets in channel_points.arm_specs(profile)
    )


def _size_arms(profile: str) -> tuple[Arm, ...]:
    """The arms of ``sweep-size`` (:func:`sagin.experiments.size_points.arm_specs`)."""
    return tuple(Arm(*spec) for spec in size_points.arm_specs(profile))


def _age_arms(profile: str) -> tuple[Arm, ...]:
    """The arms of ``sweep-map-age`` (:func:`sagin.experiments.age_points.arm_specs`)."""
    return tuple(Arm(*spec) for spec in age_points.arm_specs(profile))


def _churn_arms(profile: str) -> tuple[Arm, ...]:
    """The arms of ``sweep-churn`` (:func:`sagin.experiments.churn_points.arm_specs`)."""
    return tuple(Arm(*spec) for spec in churn_points.arm_specs(profile))


def _load_arms(profile: str) -> tuple[Arm, ...]:
    """The arms of ``sweep-load`` (:func:`sagin.experiments.load_points.arm_specs`)."""
    return tuple(Arm(*spec) for spec in load_points.arm_specs(profile))


def _budgets(*variants: str) -> Callable[[str], tuple[Arm, ...]]:
    arms = tuple(_budget_arm(v, r, i) for v in variants for r, i in AO_BUDGETS)
    return lambda profile: arms


_PROPOSED = "mappo-rbhr-ckm"
_MADDPG_PER_EPISODE = Arm(
    "maddpg-csi-per-episode",
    "maddpg-csi",
    "learned",
    ("maddpg.train_freq=1", "maddpg.train_freq_unit=mission"),
)
"""MADDPG-CSI at the paper's cost: one gradient step per episode."""
EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "compare",
            "Fig. fig4",
            "SEE of the proposed algorithms and the baselines during training",
            _fixed(
                *_learned(_PROPOSED, "mappo-rbhr-ckm-bc", "mappo-rbhr-csi", "ippo-csi"),
                # MADDPG at the paper's cost (one update per episode, the default since
                # 2026-12-23) beside DDPG's per slot; both schedules are named, so a run's
                # label says which it is whatever the default.
                _MADDPG_PER_EPISODE,
                Arm(
                    "maddpg-csi-per-slot",
                    "maddpg-csi",
                    "learned",
                    ("maddpg.train_freq=1", "maddpg.train_freq_unit=slot"),
                ),
                *_ao(*AO_VARIANTS),
                Arm("greedy-ckm", "greedy-ckm", "greedy"),
                Arm("bound-greedy-ckm", "greedy-ckm", "bound"),
            ),
            "curves",
            reference="mappo-rbhr-csi",
            paper_notes={
                "ippo-csi": "MAPPO-RBHR-CSI +4.5 % over it",
                "maddpg-csi-per-episode": "MAPPO-RBHR-CSI +43 % over it; the paper's "
                "complexity O(E B_batch U ...): one update per episode",
                "maddpg-csi-per-slot": "not in the paper: DDPG's one update per slot",
                "ao-joint-csi": "MAPPO-RBHR-CSI +12 % over it; best AO",
                "mappo-rbhr-ckm": "below MAPPO-RBHR-CSI, above most baselines",
                "mappo-rbhr-ckm-bc": "not in the paper: warm start by imitation of greedy-ckm",
                "greedy-ckm": "not in the paper: one-step look-ahead heuristic on the CKM",
                "bound-greedy-ckm": "not in the paper: best per-slot link and MA decisions "
                "known along greedy-ckm's paths (perfect CSI)",
            },
        ),
        Experiment(
            "ablation",
            "Fig. fig6",
            "SEE in the ablation studies",
            _fixed(
                *_learned(
                    "mappo-rbhr-csi",
                    "mappo-hr-csi",
                    "mappo-rb-csi",
                    "mappo-rbhr-csi-notra",
                    "mappo-rbhr-csi-noma",
                    "mappo-rbhr-csi-nolink",
                )
            ),
            "curves",
            reference="mappo-rbhr-csi",
            paper_notes={
                "mappo-hr-csi": "MAPPO-RBHR-CSI +5.8 % over it",
                "mappo-rb-csi": "MAPPO-RBHR-CSI +16.7 % over it",
                "mappo-rbhr-csi-notra": "-13.8 % vs MAPPO-RBHR-CSI",
                "mappo-rbhr-csi-nolink": "-72.5 % vs MAPPO-RBHR-CSI",
                "mappo-rbhr-csi-noma": "below MAPPO-RBHR-CSI",
            },
        ),
        Experiment(
            "sweep-lr",
            "Fig. fig5a",
            "Impact of the learning rate",
            _sweep(
                "train.learning_rate",
                "lr",
                {p: ["1e-3", "3e-4", "1e-4", "3e-5"] for p in ("quick", "paper", "swarm20")},
            ),
            "sweep",
            reference="lr=1e-4",
            paper_notes={"lr=1e-4": "highest final SEE, stable"},
        ),
        Experiment(
            "sweep-ff",
            "Fig. fig5b",
            "Impact of the number of fast-fading realizations N_ff",
            # The quick profile's scenario has N_ff = 16; its sweep brackets it as the paper's
            # brackets 100.
            _sweep(
                "scenario.channel.num_realizations",
                "N_ff",
                {
                    "quick": ["4", "8", "16", "32"],
                    "swarm20": ["4", "8", "16", "32"],
                    "paper": ["25", "50", "100", "200"],
                },
            ),
            "sweep",
            reference=None,
            paper_notes={"N_ff=100": "best convergence and SEE; more gives marginal gains"},
        ),
        Experiment(
            "sweep-shifts",
            "Fig. fig5c",
            "Impact of the number of rigid-body shifts N_sh",
            _sweep(
                "scenario.ma.num_shifts",
                "N_sh",
                {p: ["1", "4", "9", "16", "25"] for p in ("quick", "paper", "swarm20")},
            ),
            "sweep",
            reference="N_sh=9",
            paper_notes={"N_sh=9": "best"},
        ),
        Experiment(
            "ao-budget",
            "AO budget",
            "AO-Joint-CSI and AO-FPA-CSI against their search budget",
            _budgets("ao-joint-csi", "ao-fpa-csi"),
            "budget",
            reference=budget_label("ao-joint-csi", 2, 3),
            paper_notes={
                budget_label("ao-joint-csi", 120, 10): "R n_dir = 660 as Table csi_overhead2",
            },
        ),
        Experiment(
            "sweep-channel",
            "Channel study",
            "The MA's gain against the channel's richness: paths L, Rician K, region D",
            _channel_arms,
            "channel",
            reference=None,
            paper_notes={
                "ao-joint-csi:L3:K10:D4": "the default channel (MODEL.md)",
            },
        ),
        Experiment(
            "sweep-size",
            "Swarm size",
            "One policy for any swarm size: MAPPO-RBHR-CKM trained at one size, flown at others",
            _size_arms,
            "size",
            reference=None,
            transfers=size_points.transfers,
            transfer_labels=(size_points.TRANSFERRED,),
            paper_notes={
                _PROPOSED: "not in the paper: trained at the profile's size, flown at every size",
            },
        ),
        Experiment(
            "sweep-map-age",
            "Map age",
            "A map that ages: the learned policies after the scatterers moved, on the old map",
            _age_arms,
            "map_age",
            reference=None,
            transfers=age_points.transfers,
            transfer_labels=age_points.AGED,
            transfer_from=("evaluation-final",),  # map_age.md reads the final models only
            paper_notes={
                _PROPOSED: "not in the paper (its future work): trained on the map, flown after "
                "the world changed",
            },
        ),
        Experiment(
            "sweep-churn",
            "Changing swarm",
            "A changing swarm: UAVs that take off late or land early, the whole-swarm model "
            "flown without retraining",
            _churn_arms,
            "churn",
            reference=None,
            transfers=churn_points.transfers,
            transfer_labels=(
                churn_points.WHOLE,
                *(churn_points.trained_label(p) for p in sorted(set(churn_points.TRAINED_LEVEL))),
            ),
            paper_notes={
                _PROPOSED: "not in the paper: trained on the whole swarm, flown with UAVs "
                "joining and leaving",
            },
        ),
        Experiment(
            "sweep-load",
            "Load study",
            "The reward and critic claims under load: every BS capacity at the default and below "
            "the swarm's demand",
            _load_arms,
            "load",
            reference=None,
            paper_notes={
                "mappo-rb-csi:C8": "RBHR +16.7 % over RB (Fig. 6)",
                "ippo-csi:C8": "MAPPO-RBHR-CSI +4.5 % over IPPO-CSI (Fig. 4)",
            },
        ),
        Experiment(
            "headline",
            "Fig. fig4",
            "The proposed method against the strongest AO, on the sealed test block",
            _fixed(
                *_learned(_PROPOSED, "mappo-rbhr-csi", "ippo-csi"),
                _MADDPG_PER_EPISODE,
                _budget_arm("ao-joint-csi", *STRONGEST_AO),
                _budget_arm("ao-fpa-csi", *STRONGEST_AO),
                *_ao("ao-joint-csi"),
                _budget_arm("ao-joint-csi", 1, 1),
            ),
            "curves",
            reference=budget_label("ao-joint-csi", *STRONGEST_AO),
            paper_notes={
                _PROPOSED: "+12 % over AO-Joint-CSI (MAPPO-RBHR-CSI's margin)",
                budget_label("ao-joint-csi", *STRONGEST_AO): "the strongest AO measured",
                "ao-joint-csi": "the default budget (R x I = 2 x 3)",
                budget_label("ao-joint-csi", 1, 1): "the smallest budget: the closest to the "
                "learned policies' online time",
            },
        ),
        Experiment(
            "training",
            "Fig. fig3",
            "Training of MAPPO-RBHR-CKM: return, SEE and critic loss",
            _fixed(*_learned(_PROPOSED)),
            "training",
        ),
        Experiment(
            "complexity",
            "Table online_complexity",
            "Online inference complexity per slot",
            _fixed(
                *_learned(_PROPOSED, "ippo-csi", "maddpg-csi"),
                *_ao("ao-joint-csi", "ao-straight-csi", "ao-gn-csi", "ao-fpa-csi"),
            ),
            "complexity",
            one_seed=True,
            serial=True,
            run_overrides=("train.episodes=1", "train.episodes_per_update=1"),
            paper_notes={
                _PROPOSED: "~7.9e5",
                "ippo-csi": "~1.4e6",
                "maddpg-csi": "~1.4e6",
                "ao-joint-csi": "~1.9e7",
                "ao-straight-csi": "~2.4e6",
                "ao-gn-csi": "~6.3e6",
                "ao-fpa-csi": "~2.4e4",
            },
        ),
        Experiment(
            "overhead",
            "Table csi_overhead2",
            "CSI acquisitions to obtain (and fly) the deployed policy",
            _fixed(
                Arm(_PROPOSED, _PROPOSED, "probe"),
                Arm("mappo-rbhr-csi", "mappo-rbhr-csi", "probe"),
                *_ao(*AO_VARIANTS),
                Arm("ippo-csi", "ippo-csi", "probe"),
                Arm("maddpg-csi", "maddpg-csi", "probe"),
            ),
            "overhead",
            one_seed=True,
            paper_notes={
                _PROPOSED: "-",
                "mappo-rbhr-csi": "4.00e6",
                "ippo-csi": "4.00e6",
                "maddpg-csi": "4.00e6",
                "ao-joint-csi": "5.28e5",
                "ao-fpa-csi": "5.28e5",
                "ao-gn-csi": "5.28e5",
                "ao-straight-csi": "8.00e2",
            },
        ),
    )
}


EXTRA_ARMS: dict[str, list[Arm]] = {}
"""Arms added to experiments by :func:`register_arm` (plugins, :mod:`sagin.plugins`)."""


def register_arm(experiment: str, arm: Arm) -> None:
    """Add ``arm`` to ``experiment`` (e.g. ``compare``): ``--only LABEL`` then runs it.

    :raises ValueError: an unknown experiment, or a label the experiment already has.
    """
    exp = get_experiment(experiment)
    labels = {a.label for p in ("quick", "paper", "swarm20") for a in exp.all_arms(p)}
    if arm.label in labels:
        raise ValueError(f"{experiment}: an arm {arm.label!r} exists already")
    EXTRA_ARMS.setdefault(experiment, []).append(arm)


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``; a clear error lists the valid names."""
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(
            f"unknown experiment {name!r} (choose from {', '.join(EXPERIMENTS)})"
        ) from None
