"""The house rules, checked on the source: imports run one way (data model ←
vision / graph / io / flex ← pipeline ← cli; render → camchain; calib → camchain),
no import cycle, benchmarks use only the public API, and modules and functions stay
small."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("camchain", "render", "calib")
DATA_MODEL = {f"camchain.{m}" for m in ("camera", "spec", "frames", "geometry", "constants", "errors", "aiding")}
STAGES = ("camchain.vision", "camchain.graph", "camchain.io", "camchain.flex")
PUBLIC = {"camchain", "camchain.vision", "camchain.graph", "camchain.io", "camchain.flex",
          "render", "render.dynamics", "calib"}
MAX_MODULE_LINES = 550
MAX_FUNCTION_LINES = 85


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(path: Path, *, top_level_only: bool = False) -> set[str]:
    """Project modules that ``path`` imports (``from a import b`` counts a.b when it is
    a module, else a)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    known = _modules()
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in known else node.module
                     for a in node.names]
        else:
            continue
        out.update(n for n in names if n.split(".")[0] in PACKAGES)
    return out


def _layer(module: str) -> str:
    if module in DATA_MODEL or module == "camchain":
        return "model"
    for stage in STAGES:
        if module == stage or module.startswith(stage + "."):
            return stage
    if module.startswith("camchain.cli") or module == "camchain.__main__":
        return "cli"
    if module.startswith("camchain."):
        return "pipeline"
    return module.split(".")[0]


# What each layer may import (besides itself).
ALLOWED = {
    "model": {"model"},
    "camchain.vision": {"model"},
    "camchain.graph": {"model"},
    "camchain.io": {"model"},
    "camchain.flex": {"model"},
    "pipeline": {"model", "camchain.vision", "camchain.graph", "pipeline"},
    "cli": {"model", *STAGES, "pipeline", "cli", "render", "calib"},
    "render": {"model", *STAGES, "pipeline", "render"},
    "calib": {"model", *STAGES, "pipeline", "render", "calib"},
}


def test_imports_run_one_way():
    bad = []
    for module, path in _modules().items():
        layer = _layer(module)
        for target in _imports(path):
            # the package __init__s re-export their own stage; the model layer's
            # `camchain` __init__ is the public API and may import any core stage
            if module == "camchain" and _layer(target) != "cli":
                continue
            if _layer(target) not in ALLOWED[layer] | {layer}:
                bad.append(f"{module} ({layer}) imports {target} ({_layer(target)})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_no_import_cycle():
    modules = _modules()
    graph = {m: {t for t in _imports(p, top_level_only=True) if t in modules and t != m} for m, p in modules.items()}
    # a package's __init__ importing its own submodules is not a cycle of the design
    for m in graph:
        graph[m] = {t for t in graph[m] if not (t.startswith(m + ".") and (modules[m].name == "__init__.py"))}
        graph[m] = {t for t in graph[m] if not m.startswith(t + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(t):] + [t]))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_benchmarks_use_only_the_public_api():
    bad = []
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        for target in _imports(path):
            if target not in PUBLIC:
                bad.append(f"{path.name} imports {target}")
    assert not bad, "benchmarks must import only " + ", ".join(sorted(PUBLIC)) + ":\n" + "\n".join(bad)


@pytest.mark.parametrize("package", PACKAGES)
def test_modules_and_functions_stay_small(package):
    too_big = []
    for path in sorted((ROOT / package).rglob("*.py")):
        text = path.read_text()
        if text.count("\n") > MAX_MODULE_LINES:
            too_big.append(f"{path.relative_to(ROOT)}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    too_big.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}() is {length} lines")
    assert not too_big, "split these:\n" + "\n".join(too_big)
