"""Every committed experiment folder's tables and figures rebuilt from its run data, with one
command: the committed results rebuild RESULTS.md's tables on a fresh clone.

    python -m sagin.experiments rebuild            # every folder under results/, in place
    python -m sagin.experiments rebuild --check    # in a temporary copy; differences exit 1

An experiment folder (``results/<experiment>/<name>/``) holds finished run folders whose
``done.json`` records each run's spec. The aggregate command that made its tables is read
back from those specs, not kept beside them: the experiment and the profile they share, the
arms present (``--only``), the seeds (``--seeds``: 0 .. the largest + 1) and the overrides
every run shares besides its arm's own (``--set``). The runs the command plans must include
every committed one (a folder that mixes two commands is refused, naming the folder), and
:func:`Invocation.command` prints it, the line a reader can run by hand.

``--check`` rebuilds each folder in a temporary copy and compares its text outputs (CSV,
markdown, JSON) byte for byte with the committed ones; figures are not drawn there (their
pixels depend on the matplotlib and FreeType versions, and drawing is most of the time; an
in-place rebuild redraws them, byte-identical on one installation). Folders without run specs
(``results/bound/``, the shipped models in ``results/paper/``) come from other commands,
named in RESULTS.md; they are listed as skipped.
"""

from __future__ import annotations

import shlex
import shutil
import tempfile
from pathlib import Path
from typing import NamedTuple

from sagin.experiments.registry import EXPERIMENTS, PROFILES, RunSpec, get_experiment
from sagin.experiments.runner import DONE, read_spec

__all__ = [
    "COMPARED_SUFFIXES",
    "NOT_COMMITTED",
    "Invocation",
    "RebuildError",
    "RebuildOutcome",
    "experiment_folders",
    "infer_invocation",
    "rebuild_folder",
    "skipped_folders",
]

COMPARED_SUFFIXES = (".csv", ".md", ".json")
"""Outputs ``--check`` compares byte for byte (figures are not: their pixels depend on the
plotting libraries' versions)."""
NOT_COMMITTED = ("curves.csv",)
"""Outputs derived from the committed ``training.csv`` files and left out of git (``.gitignore``,
with the PDF figures): an in-place rebuild writes them, ``--check`` does not compare them."""


class RebuildError(ValueError):
    """A folder whose runs no single aggregate command made (the message names it)."""


class Invocation(NamedTuple):
    """The aggregate command of one experiment folder, read back from its runs' specs."""

    experiment: str
    profile: str
    seeds: int
    only: tuple[str, ...]
    """Arm labels present, in the experiment's order."""
    overrides: tuple[str, ...]
    """``--set`` overrides every run shares besides its arm's own."""
    root: Path
    missions: str = "dev"
    """The final evaluations' block (``--missions``)."""

    def specs(self) -> list[RunSpec]:
        """The runs this command plans (finished or not)."""
        return get_experiment(self.experiment).runs(
            self.profile, self.seeds, self.only, self.overrides, missions=self.missions
        )

    def command(self) -> str:
        """The ``python -m sagin.experiments ... --aggregate-only`` line."""
        parts = [
            "python -m sagin.experiments",
            self.experiment,
            f"--profile {self.profile}",
            f"--seeds {self.seeds}",
            "--aggregate-only",
            *(f"--set {shlex.quote(o)}" for o in self.overrides),
            f"--only {shlex.quote(','.join(self.only))}",
            *([f"--missions {self.missions}"] if self.missions != "dev" else []),
            f"--root {shlex.quote(str(self.root))}",
        ]
        return " ".join(parts)


class RebuildOutcome(NamedTuple):
    """What rebuilding one folder did."""

    folder: Path
    invocation: Invocation
    written: tuple[Path, ...]
    """Files the aggregation wrote (under ``--check``: in the temporary copy, since gone)."""
    differs: tuple[str, ...]
    """Compared outputs whose bytes changed, or that appeared or went (``--check`` only)."""


def experiment_folders(results: Path) -> list[Path]:
    """Folders under ``results`` holding at least one run folder with a ``done.json``."""
    return sorted({p.parent.parent for p in results.glob(f"*/*/*/{DONE}")})


def infer_invocation(folder: Path) -> Invocation:
    """The aggregate command whose runs ``folder`` holds.

    :raises RebuildError: the runs disagree on the experiment, the profile, the evaluation
        or the shared overrides, or name an arm the experiment does not have.
    """
    specs = [read_spec(done.parent) for done in sorted(folder.glob(f"*/{DONE}"))]
    if not specs:
        raise RebuildError(f"{folder}: no run folder with a {DONE}")
    experiments = {s.experiment for s in specs}
    profiles = {s.profile for s in specs}
    if len(experiments) != 1 or len(profiles) != 1:
        raise RebuildError(
            f"{folder}: runs of several experiments or profiles "
            f"({sorted(experiments)}, {sorted(profiles)}); one folder holds one command's runs"
        )
    name, profile = experiments.pop(), profiles.pop()
    if name not in EXPERIMENTS or profile not in PROFILES:
        raise RebuildError(f"{folder}: unknown experiment {name!r} or profile {profile!r}")
    experiment = get_experiment(name)
    arms = {a.label: a for a in experiment.all_arms(PROFILES[profile].config_profile)}
    head = len(PROFILES[profile].overrides) + len(experiment.run_overrides)
    shared: set[tuple[str, ...]] = set()
    for s in specs:
        arm = arms.get(s.label)
        if arm is None:
            raise RebuildError(f"{folder}: {s.run_name} is arm {s.label!r}, not one of {name}'s")
        tail = len(s.overrides) - len(arm.overrides)
        if tuple(s.overrides[tail:]) != arm.overrides or tail < head:
            raise RebuildError(
                f"{folder}: {s.run_name}'s overrides {list(s.overrides)} do not end with its "
                f"arm's {list(arm.overrides)}"
            )
        shared.add(tuple(s.overrides[head:tail]))
    if len(shared) != 1:
        raise RebuildError(
            f"{folder}: the runs share no --set overrides ({sorted(shared)}): two commands' "
            "runs in one folder"
        )
    blocks = {s.missions for s in specs}
    if len(blocks) != 1:
        raise RebuildError(
            f"{folder}: runs evaluated on several mission blocks ({sorted(blocks)}); one folder "
            "holds one command's runs"
        )
    present = {s.label for s in specs}
    invocation = Invocation(
        name,
        profile,
        1 + max(s.seed for s in specs),
        tuple(label for label in arms if label in present),
        shared.pop(),
        folder,
        blocks.pop(),
    )
    planned = set(invocation.specs())
    stray = [s.run_name for s in specs if s not in planned]
    if stray:
        raise RebuildError(f"{folder}: {stray} are not runs of `{invocation.command()}`")
    return invocation


def _outputs(folder: Path) -> dict[str, bytes]:
    out = folder / "results"
    if not out.is_dir():
        return {}
    return {
        p.name: p.read_bytes()
        for p in sorted(out.iterdir())
        if p.is_file() and p.suffix in COMPARED_SUFFIXES and p.name not in NOT_COMMITTED
    }


def rebuild_folder(folder: Path, check: bool = False) -> RebuildOutcome:
    """Aggregate ``folder`` again from its committed runs.

    :param check: rebuild a temporary copy and report the compared outputs that differ from
        the committed ones, leaving ``folder`` untouched.
    """
    from sagin.experiments.aggregate import aggregate

    invocation = infer_invocation(folder)
    experiment = get_experiment(invocation.experiment)
    if not check:
        written = aggregate(experiment, folder, invocation.specs(), invocation.profile)
        return RebuildOutcome(folder, invocation, tuple(written), ())
    before = _outputs(folder)
    with tempfile.TemporaryDirectory(prefix="sagin-rebuild-") as tmp:
        copy = Path(tmp) / folder.name
        shutil.copytree(folder, copy, ignore=shutil.ignore_patterns("results"))
        written = aggregate(experiment, copy, invocation.specs(), invocation.profile, figures=False)
        after = _outputs(copy)
    differs = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    return RebuildOutcome(folder, invocation, tuple(written), tuple(differs))


def skipped_folders(results: Path) -> list[Path]:
    """Folders two levels under ``results`` that are not experiment folders (other commands')."""
    found = set(experiment_folders(results))
    return sorted(p for p in results.glob("*/*") if p.is_dir() and p not in found)
