"""The layout of DESIGN.md, checked on the source: imports point downward only (api -> analytics -> planner ->
models), no import circle anywhere (module-level and function-level imports alike), and api/ is an edge that
imports nothing from planner/models beyond the named type modules (issue 16)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERS = ("models", "planner", "analytics", "api")  # lowest first
API_TYPE_MODULES = {"models.errors"}  # what api/ may import from below analytics: the InputError type


def _graph() -> dict[str, set[str]]:
    mods = {f"{p.parent.name}.{p.stem}": p for layer in LAYERS for p in (ROOT / layer).glob("*.py")
            if p.stem != "__init__"}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            graph[name] |= {t for t in targets if t in mods and t != name}
    return graph


def test_graph_is_read() -> None:
    g = _graph()
    assert "analytics.plan_path" in g and "analytics.case" in g["analytics.plan_path"]  # the test can see edges


def test_imports_point_downward() -> None:
    bad = [(a, b) for a, deps in _graph().items() for b in deps
           if LAYERS.index(b.split(".")[0]) > LAYERS.index(a.split(".")[0])]
    assert not bad, f"upward imports: {bad}"


def test_no_import_circle() -> None:
    g = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(g[n]):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(g):
        if n not in state:
            cycle = visit(n)
            assert cycle is None, f"import circle: {' -> '.join(cycle)}"


def test_api_is_an_edge() -> None:
    bad = sorted((a, b) for a, deps in _graph().items() if a.startswith("api.") for b in deps
                 if b.split(".")[0] in ("models", "planner") and b not in API_TYPE_MODULES)
    assert not bad, f"api/ reaches below analytics: {bad}"


def test_api_is_under_a_fifth_of_the_code() -> None:
    lines = {layer: sum(len(p.read_text(encoding="utf-8").splitlines()) for p in (ROOT / layer).glob("*.py"))
             for layer in LAYERS}
    assert lines["api"] < 0.20 * sum(lines.values()), lines


SIZE_LIMIT_LINES = 700  # issue 16: "no file over ~700 lines without a reason stated in its docstring"


def test_every_long_file_states_why_it_is_long() -> None:
    """A module longer than the limit opens with a ``Size (~N lines...): reason`` paragraph in its docstring, and N
    is within 15 % of the real length (a stale figure is a stale reason)."""
    import re

    missing, stale = [], []
    for layer in (*LAYERS, "benchmarks"):
        for path in sorted((ROOT / layer).glob("*.py")):
            text = path.read_text(encoding="utf-8")
            n = len(text.splitlines())
            if n <= SIZE_LIMIT_LINES:
                continue
            doc = ast.get_docstring(ast.parse(text)) or ""
            m = re.search(r"Size \(~(\d+) lines", doc)
            if m is None:
                missing.append(f"{layer}/{path.name} ({n} lines)")
            elif abs(int(m.group(1)) - n) > 0.15 * n:
                stale.append(f"{layer}/{path.name}: docstring says ~{m.group(1)}, file has {n}")
    assert not missing, f"long files without a stated reason: {missing}"
    assert not stale, f"stale size statements: {stale}"
