"""The layers of ``baselines``: imports point one way (policies <- rl <- harness <- cli), without cycles.

Every import statement counts, at module level or inside a function, since a function-level import
is still a dependency. ``ptc_env`` and third-party modules are not part of the graph.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "baselines"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (ROOT / rel).with_suffix(".py").exists() or (ROOT / rel / "__init__.py").exists()


def _imports(path: Path) -> set[str]:
    """The ``baselines`` modules ``path`` imports (relative imports resolved; ``from pkg import mod`` is mod)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names if _is_module(f"{mod}.{a.name}")]
        else:
            continue
        out |= {t for t in targets if t == "baselines" or t.startswith("baselines.")}
    return out


def _layer(module: str) -> int:
    if module == "baselines.cli":
        return 3
    if module.startswith("baselines.harness"):
        return 2
    if module.startswith("baselines.rl"):
        return 1
    return 0  # baselines, policy, registry, gains, _jsonable, protocols, comparators


GRAPH = {_module_name(p): _imports(p) for p in sorted(PKG.rglob("*.py"))}
NAMES = {0: "policies", 1: "rl", 2: "harness", 3: "cli"}


def test_imports_point_down_the_layers() -> None:
    upward = [
        f"{m} ({NAMES[_layer(m)]}) imports {d} ({NAMES[_layer(d)]})"
        for m, deps in GRAPH.items()
        for d in sorted(deps)
        if _layer(d) > _layer(m)
    ]
    assert upward == []


def test_no_import_cycles() -> None:
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(GRAPH.get(m, ())):
            if d == m or d not in GRAPH:  # ``from . import submodule`` in a package's __init__
                continue
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in GRAPH:
        if m not in state:
            visit(m, [m])
    assert cycles == []


def test_no_importlib_indirection() -> None:
    # the one exception imports the user's own controller by the name given on the command line
    users = [m for m, p in ((_module_name(p), p) for p in PKG.rglob("*.py")) if "importlib" in p.read_text()]
    assert users == ["baselines.harness.own_policy"]


def test_the_layers_are_what_the_readme_says() -> None:
    assert {"baselines.harness.compare", "baselines.rl.train", "baselines.cli"} <= set(GRAPH)
    assert not any(m.startswith(("baselines.experiments", "baselines.compare", "baselines.evaluate")) for m in GRAPH)
