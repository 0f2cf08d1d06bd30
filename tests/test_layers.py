"""The layout is the architecture: layers import one way only, and no module imports itself back.

    schemas ← platform ← geometry ← sim, evaluation, ros2 ← services ← cluster ← app

Every import counts, at the top of a module or inside a function.
"""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "shapegrasp": "shapegrasp",
    "schemas": "shapegrasp.schemas",
    "services": "shapegrasp.services",
}
LAYERS = [
    ("shapegrasp.schemas",),
    ("shapegrasp", "shapegrasp.platform"),
    ("shapegrasp.geometry",),
    ("shapegrasp.sim", "shapegrasp.evaluation", "shapegrasp.ros2"),
    ("shapegrasp.services",),
    ("shapegrasp.cluster",),
    ("shapegrasp.app", "shapegrasp.__main__"),
]
PLANNER_CLIENT_API = {
    "shapegrasp.services.planner.board",
    "shapegrasp.services.planner.jobs",
    "shapegrasp.services.planner.robustness",
}
"""the requester's side of the planner's job protocol: the one part of a service that another
service imports (everything else between services goes over Zenoh)"""


def modules() -> dict[str, Path]:
    found = {}
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join((package, *parts))] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules that `name` imports anywhere in its file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            targets = [base, *(f"{base}.{alias.name}" for alias in node.names)]
        else:
            continue
        found |= {target for target in targets if target in known and target != name}
    return found


def layer(name: str) -> int:
    """The index of the layer `name` is in: its longest matching prefix decides."""
    best, depth = -1, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".")) and prefix.count(".") > depth:
                best, depth = index, prefix.count(".")
    assert best >= 0, f"{name} is in no layer"
    return best


GRAPH = {name: imports(name, path, set(modules())) for name, path in modules().items()}


def test_no_module_imports_itself_back_through_others() -> None:
    try:
        TopologicalSorter(GRAPH).prepare()
    except CycleError as error:
        pytest.fail(f"import circle: {' -> '.join(error.args[1])}")


def test_no_module_imports_a_layer_above_its_own() -> None:
    upward = [
        f"{name} ({layer(name)}) imports {target} ({layer(target)})"
        for name, targets in GRAPH.items()
        for target in targets
        if layer(target) > layer(name)
    ]
    assert upward == []


def test_a_service_imports_no_other_service_but_the_planner_client_api() -> None:
    def service(name: str) -> str | None:
        parts = name.split(".")
        return parts[2] if len(parts) > 2 and parts[1] == "services" else None

    crossing = [
        f"{name} imports {target}"
        for name, targets in GRAPH.items()
        for target in targets
        if service(name) and service(target) and service(name) != service(target)
        if target not in PLANNER_CLIENT_API
    ]
    assert crossing == []
