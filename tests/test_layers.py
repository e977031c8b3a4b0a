"""The package's layers, read from the folders: every import points down or sideways, never
up, and the import graph has no cycle. Read from the source with ``ast`` (every import counts:
top level, inside functions, under ``TYPE_CHECKING``), so a lazy import cannot hide a cycle.

    sagin (config/, registry, stats, ...)  ->  phy/  ->  ckm/  ->  env/, variants  ->  baselines/
        ->  policies/  ->  experiments/, evaluate, plots/, every __main__  ->  train.py, benchmarks/

A command-line module (``__main__.py``) sits on the top layer wherever its package is: it may
load a trained model (``policies``) and draw figures (``sagin.plots``) for a lower layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS: tuple[tuple[str, ...], ...] = (
    ("sagin",),  # the package's own modules: config/, registry, stats, provenance, cli, ...
    ("sagin.phy",),
    ("sagin.ckm",),
    ("sagin.env", "sagin.variants"),
    ("sagin.baselines",),
    ("policies",),
    # the top: what reads run folders, draws figures and parses a command line
    ("sagin.experiments", "sagin.evaluate", "sagin.plots"),
    ("train", "benchmarks"),
)
"""Bottom to top. A module belongs to the longest prefix listed."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    files = [*ROOT.glob("sagin/**/*.py"), *ROOT.glob("policies/**/*.py")]
    files += [ROOT / "train.py", *ROOT.glob("benchmarks/*.py")]
    return {_module_name(f): f for f in files}


MODULES = _modules()


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of the longest listed prefix of ``module``; a command-line
    module (``*.__main__``) is on the command lines' layer, wherever its package is."""
    if module.endswith(".__main__"):
        return next(i for i, names in enumerate(LAYERS) if "sagin.experiments" in names)
    best, best_len = None, -1
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best_len:
                best, best_len = i, len(name)
    if best is None:
        raise AssertionError(f"{module}: in no layer of LAYERS (add it)")
    return best


def imports_of(module: str) -> set[str]:
    """The project modules ``module`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = module.split(".")
                base = ".".join(pkg[: len(pkg) - node.level + (MODULES[module].stem == "__init__")])
                names = [f"{base}.{node.module}" if node.module else base]
            else:
                names = [node.module or ""]
            names = [
                f"{names[0]}.{a.name}" if f"{names[0]}.{a.name}" in MODULES else names[0]
                for a in node.names
            ]
        else:
            continue
        for name in names:
            # the deepest project module the name lies in
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module:
                out.add(name)
    return out


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_has_a_layer() -> None:
    for m in MODULES:
        layer_of(m)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_runs_back_up(module: str) -> None:
    up = sorted(t for t in GRAPH[module] if layer_of(t) > layer_of(module))
    assert not up, f"{module} (layer {layer_of(module)}) imports upward: {up}"


def test_the_simulator_never_imports_the_learner() -> None:
    simulator = [m for m in MODULES if layer_of(m) < layer_of("policies")]
    offenders = {m: sorted(t for t in GRAPH[m] if t.startswith("policies")) for m in simulator}
    assert not {m: t for m, t in offenders.items() if t}


def test_no_import_cycle() -> None:
    # Tarjan-free check: depth-first search with colours, reporting the first cycle found.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                return [*stack[stack.index(t) :], t]
            if t not in state and (cycle := visit(t)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(MODULES):
        if m not in state and (cycle := visit(m)):
            pytest.fail("import cycle: " + " -> ".join(cycle))


def test_the_checker_sees_lazy_imports_and_submodules() -> None:
    """The walk finds an import inside a function and resolves ``from pkg import module``."""
    assert "sagin.experiments.measure" in GRAPH["sagin.experiments.methods"]  # in a function
    assert "sagin.plots.experiments" in GRAPH["sagin.experiments.aggregate"]
    assert layer_of("sagin.phy.link") < layer_of("sagin.ckm.csi") < layer_of("sagin.env.swarm")
    assert layer_of("sagin.env.missions") < layer_of("policies.factory")
    assert layer_of("sagin.baselines.bound") < layer_of("policies.factory")
    assert layer_of("sagin.config.loading") == layer_of("sagin.registry") == layer_of("sagin")
    assert layer_of("sagin.baselines.bound.__main__") == layer_of("sagin.evaluate")
