"""The package's static import graph, function-level imports included: no cycles between its modules, and the
function-level relative imports (which hide cycles at run time) only go down in number."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "torchrl_decimsap"
FUNCTION_LEVEL_MAX = 60
"""Function-level relative imports when this test was written; lower it as they go (third-party ones, such as
matplotlib, hydra, wandb or vmas, are not counted)."""


def modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def graph() -> tuple[dict[str, set[str]], int]:
    mods = modules()

    def owner(name: str) -> str | None:  # the module (or package) a dotted name lives in
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges, nested = {m: set() for m in mods}, 0
    for name, path in mods.items():
        tree = ast.parse(path.read_text())
        inner = {id(node) for fn in ast.walk(tree) if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
                 for node in ast.walk(fn)}
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                    nested += id(node) in inner
                else:
                    module = node.module or ""
                targets = [module] + [f"{module}.{a.name}" for a in node.names]
            else:
                continue
            for target in targets:
                found = owner(target) if target.split(".")[0] == ROOT.name else None
                if found and found != name and not name.startswith(found + "."):  # a package's own parents aside
                    edges[name].add(found)
    return edges, nested


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iteratively)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for start in edges:
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                elif child in on:
                    low[v] = min(low[v], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    component.append(w)
                    if w == v:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def test_no_import_cycles():
    edges, _ = graph()
    assert cycles(edges) == []


def test_function_level_relative_imports_only_go_down():
    _, nested = graph()
    assert nested <= FUNCTION_LEVEL_MAX, f"{nested} function-level relative imports (at most {FUNCTION_LEVEL_MAX})"


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
