"""The package's layers, read from its imports: data flows down, never up, and no module of the
package imports another that imports it back.

Every import counts, the lazy ones inside functions and the type-only ones included: a lazy
import is still knowledge of the module it names. From the bottom up:

    base         errors, options, provenance, platform, version, jsontext, safefile
    building     agent/, envs (+ tasks/), registry/, rollouts/, report/,
                 replay_buffer, augment, episodes, runlog, diagnostics
    settings     task_table, family_defaults, schema, config
    checkpoints  checkpoint_checks (what a checkpoint must hold), acting (a checkpoint's agent)
    commands     workflows/ (pretrain, finetune, evaluate, compare, compose), commands/
    the API      api, policy, gym_env: a face over the workflows, never below them
    cli          the `skilltransfer` command
    the face     skilltransfer/__init__.py, which nothing inside the package imports

Inside the building layer its parts keep to themselves: the agent knows tensors, not
environments, files or the registry; envs and tasks know nothing of the agent or the registry;
the registry never imports the agent or the rollouts; the replay buffer knows no registry
(safefile is the safe file IO both use); the report never opens the registry nor trains.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder -> the module name it has installed: tasks/ is skilltransfer.tasks (pyproject's
# package-dir; skilltransfer/_checkout.py in a checkout)
PACKAGES = {
    "skilltransfer": "skilltransfer",
    "tasks": "skilltransfer.tasks",
    "conf": "skilltransfer.conf",
}

LAYERS: list[tuple[str, tuple[str, ...]]] = [
    (
        "base",
        (
            "skilltransfer.errors",
            "skilltransfer.options",
            "skilltransfer.provenance",
            "skilltransfer.platform",
            "skilltransfer.version",
            "skilltransfer.jsontext",
            "skilltransfer.safefile",
            "skilltransfer._checkout",
            "skilltransfer.conf",  # Hydra's YAML files; the package only locates them
        ),
    ),
    (
        "building",
        (
            "skilltransfer.agent",
            "skilltransfer.envs",
            "skilltransfer.tasks",
            "skilltransfer.registry",
            "skilltransfer.rollouts",
            "skilltransfer.report",
            "skilltransfer.replay_buffer",
            "skilltransfer.augment",
            "skilltransfer.episodes",
            "skilltransfer.runlog",
            "skilltransfer.diagnostics",
        ),
    ),
    (
        "settings",
        (
            "skilltransfer.task_table",
            "skilltransfer.family_defaults",
            "skilltransfer.schema",
            "skilltransfer.config",
        ),
    ),
    ("checkpoints", ("skilltransfer.checkpoint_checks", "skilltransfer.acting")),
    ("commands", ("skilltransfer.workflows", "skilltransfer.commands")),
    ("api", ("skilltransfer.api", "skilltransfer.policy", "skilltransfer.gym_env")),
    ("cli", ("skilltransfer.cli",)),
]
FACE = "skilltransfer"

# Parts of one layer that must not know each other: (importer prefix, imported prefix, why).
FORBIDDEN: list[tuple[str, str, str]] = [
    ("skilltransfer.agent", "skilltransfer.envs", "the agent knows tensors, not environments"),
    ("skilltransfer.agent", "skilltransfer.tasks", "the agent knows tensors, not environments"),
    ("skilltransfer.agent", "skilltransfer.registry", "the agent knows no registry"),
    ("skilltransfer.agent", "skilltransfer.rollouts", "the agent writes no files"),
    ("skilltransfer.agent", "skilltransfer.replay_buffer", "the agent takes batches, not a buffer"),
    ("skilltransfer.agent", "skilltransfer.safefile", "the agent reads no files"),
    ("skilltransfer.envs", "skilltransfer.agent", "envs know nothing of the agent"),
    ("skilltransfer.envs", "skilltransfer.registry", "envs know nothing of the registry"),
    ("skilltransfer.registry", "skilltransfer.agent", "the registry stores tensors only"),
    ("skilltransfer.registry", "skilltransfer.rollouts", "the registry stores tensors only"),
    ("skilltransfer.replay_buffer", "skilltransfer.registry", "the buffer knows no registry"),
    ("skilltransfer.report", "skilltransfer.registry", "the report reads run folders only"),
    ("skilltransfer.report", "skilltransfer.agent", "the report never trains"),
    ("skilltransfer.report", "skilltransfer.envs", "the report never trains"),
    ("skilltransfer.workflows", "skilltransfer.commands", "workflows and commands are apart"),
    ("skilltransfer.commands", "skilltransfer.workflows", "workflows and commands are apart"),
]


def module_name(path: Path) -> str:
    folder, *parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts and parts[-1] == "__init__":
        parts.pop()
    return ".".join([PACKAGES[folder], *parts])


def module_files() -> dict[str, Path]:
    return {
        module_name(path): path
        for folder in PACKAGES
        for path in sorted((ROOT / folder).rglob("*.py"))
    }


MODULES = module_files()


def imported(name: str, path: Path) -> Iterator[tuple[str, int]]:
    """(module of the package, line) for every import in the file: `from P import M` names
    module P.M where M is one, else P itself."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            subs = [f"{base}.{alias.name}" for alias in node.names]
            targets = [sub for sub in subs if sub in MODULES] or [base]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:  # `import a.b.c`: the deepest module there
                target = target.rpartition(".")[0]
            if target:
                yield target, node.lineno


def import_graph() -> dict[str, dict[str, int]]:
    """module -> {module it imports: first line}, within the package (and tasks/)."""
    graph: dict[str, dict[str, int]] = {}
    for name, path in MODULES.items():
        edges = graph.setdefault(name, {})
        for target, line in imported(name, path):
            if target != name:
                edges.setdefault(target, line)
    return graph


GRAPH = import_graph()


def within(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def layer_of(module: str) -> int | None:
    for rank, (_, prefixes) in enumerate(LAYERS):
        if any(within(module, prefix) for prefix in prefixes):
            return rank
    return None


def arrow(a: str, b: str) -> str:
    return f"{MODULES[a].relative_to(ROOT)}:{GRAPH[a][b]} imports {b}"


def test_every_module_has_a_layer():
    loose = [name for name in MODULES if name != FACE and layer_of(name) is None]
    assert not loose, f"modules in no layer (add them to LAYERS): {loose}"


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:  # recursion depth is bounded by the ~100 modules
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in graph.get(node, {}):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in graph:
        if node not in index:
            visit(node)
    return found


def test_the_cycle_finder_finds_a_loop_through_three_modules():
    graph = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1, "d": 1}, "d": {}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b": 1}, "b": {}}) == []


def test_no_module_imports_one_that_imports_it_back():
    found = cycles(GRAPH)
    shown = [
        " <-> ".join(cycle)
        + " ("
        + "; ".join(arrow(a, b) for a in cycle for b in cycle if b in GRAPH[a])
        + ")"
        for cycle in found
    ]
    assert not found, "import cycles:\n" + "\n".join(shown)


def test_no_import_goes_up_a_layer():
    upward = []
    for a, targets in GRAPH.items():
        for b in targets:
            if b == FACE:
                continue  # its own test
            ra, rb = layer_of(a), layer_of(b)
            if ra is not None and rb is not None and rb > ra:
                upward.append(f"{arrow(a, b)}: {LAYERS[ra][0]} -> {LAYERS[rb][0]}")
    assert not upward, "imports from a lower layer up:\n" + "\n".join(upward)


def test_nothing_inside_the_package_imports_its_face():
    """`skilltransfer/__init__.py` imports the environments; inside, `__version__` comes from
    skilltransfer.version (`from skilltransfer import jsontext`, a module, is not the face)."""
    found = [arrow(a, FACE) for a, targets in GRAPH.items() if FACE in targets and a != FACE]
    assert not found, "\n".join(found)


@pytest.mark.parametrize("importer, imported_prefix, why", FORBIDDEN)
def test_the_parts_of_a_layer_keep_to_themselves(importer, imported_prefix, why):
    found = [
        arrow(a, b)
        for a, targets in GRAPH.items()
        if within(a, importer)
        for b in targets
        if within(b, imported_prefix)
    ]
    assert not found, f"{why}:\n" + "\n".join(found)


def test_tasks_are_dm_control_tasks_that_know_nothing_of_skilltransfer():
    found = [
        arrow(a, b)
        for a, targets in GRAPH.items()
        if within(a, "skilltransfer.tasks")
        for b in targets
        if not within(b, "skilltransfer.tasks")
    ]
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "importer, imported_module",
    [
        # the three arrows issue 28 found: the workflows imported the API (evaluate ->
        # policy, which imported workflows.checks back), the buffer imported the registry's
        # folder module for safe file IO, and rollouts/format.py imported the package face
        ("skilltransfer.workflows.evaluate", "skilltransfer.policy"),
        ("skilltransfer.replay_buffer", "skilltransfer.registry.folder"),
        ("skilltransfer.rollouts.format", FACE),
        # and the loop they made: the API imported the workflows' checks
        ("skilltransfer.policy", "skilltransfer.workflows"),
    ],
)
def test_the_arrows_issue_28_found_are_gone(importer, imported_module):
    assert importer in GRAPH, f"{importer} is gone: update this test"
    found = [
        b
        for b in GRAPH[importer]
        if b == imported_module or (imported_module != FACE and within(b, imported_module))
    ]
    assert not found, [arrow(importer, b) for b in found]


def test_the_lower_layers_never_import_the_api_or_the_commands():
    top = [prefix for _, prefixes in LAYERS[4:] for prefix in prefixes]
    lower = [prefix for _, prefixes in LAYERS[:4] for prefix in prefixes]
    found = [
        arrow(a, b)
        for a, targets in GRAPH.items()
        if any(within(a, prefix) for prefix in lower)
        for b in targets
        if any(within(b, prefix) for prefix in top)
    ]
    assert not found, "\n".join(found)


def test_the_graph_reads_imports_as_python_does():
    """The reader itself: a relative import, a lazy one and `from P import module`."""
    assert "skilltransfer.safefile" in GRAPH["skilltransfer.replay_buffer"]
    assert "skilltransfer.jsontext" in GRAPH["skilltransfer.commands.tasks"]
    assert "skilltransfer.envs" in GRAPH["skilltransfer.task_table"]  # a lazy import
    assert "skilltransfer.registry" in GRAPH["skilltransfer.acting"]  # the package's face
    assert FACE not in GRAPH["skilltransfer.commands.tasks"]
    # tasks/ under its installed name, its relative imports included
    assert "skilltransfer.tasks.rewards" in GRAPH["skilltransfer.tasks.cheetah"]
    assert "skilltransfer.tasks.geodesic" in GRAPH["skilltransfer.tasks.quadruped"]
    assert "skilltransfer.tasks.positions" in GRAPH["skilltransfer.workflows.evaluate"]
