"""Facts from the code: the packages' import graph has no circle, counting the imports that no
import statement shows (`importlib.import_module("pkg.mod")`, `__import__`, and the
"pkg.module:callable" strings a loader resolves at run time, e.g. evaluate's default policy
loader). `evaluate/` may depend on `train/`; the trainer never on the evaluator."""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from itertools import pairwise
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = tuple(
    sorted(p.parent.name for p in REPO.glob("*/__init__.py") if p.parent.name != "tests")
)
LOADER_SPEC = re.compile(r"^([A-Za-z_]\w*(?:\.\w+)*):[A-Za-z_]\w*$")
DYNAMIC_IMPORTS = {"import_module", "__import__"}

Edges = dict[tuple[str, str], list[str]]  # (importer, imported) -> "file:line" evidence


def imported_modules(source: str, module: str) -> list[tuple[str, int]]:
    """Every module `source` (the code of `module`) names for import, with its line: import
    statements anywhere (lazy ones inside functions too), literal `import_module`/`__import__`
    arguments and "module:callable" strings."""
    found: list[tuple[str, int]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolved against the importing module's package
                base = module.split(".")[: -node.level]
                found.append((".".join([*base, *([node.module] if node.module else [])]),
                              node.lineno))
            elif node.module:
                found.append((node.module, node.lineno))
        elif isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            first = node.args[0] if node.args else None
            if name in DYNAMIC_IMPORTS and isinstance(first, ast.Constant) and isinstance(
                first.value, str
            ):
                found.append((first.value, node.lineno))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = LOADER_SPEC.match(node.value)
            if match:
                found.append((match.group(1), node.lineno))
    return found


def package_edges(root: Path = REPO, packages: tuple[str, ...] = PACKAGES) -> Edges:
    """Package -> package imports of every module under `root`'s packages."""
    edges: Edges = defaultdict(list)
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            relative = path.relative_to(root)
            module = ".".join(relative.with_suffix("").parts)
            for name, line in imported_modules(path.read_text(encoding="utf-8"), module):
                target = name.split(".")[0]
                if target in packages and target != package:
                    edges[(package, target)].append(f"{relative}:{line}")
    return dict(edges)


def circles(edges: Edges) -> list[list[str]]:
    """The package cycles of the graph, each as the path that closes it (depth-first)."""
    graph: dict[str, set[str]] = defaultdict(set)
    for source, target in edges:
        graph[source].add(target)
    found: list[list[str]] = []
    done: set[str] = set()

    def visit(node: str, path: list[str]) -> None:
        for target in sorted(graph[node]):
            if target in path:
                found.append([*path[path.index(target):], target])
            elif target not in done:
                visit(target, [*path, target])
        done.add(node)

    for start in sorted(graph):
        if start not in done:
            visit(start, [start])
    return found


def test_the_scan_sees_imports_that_no_import_statement_shows() -> None:
    source = (
        "import importlib\n"
        "LOADER = 'train.inference:load_policy'\n"
        "def load():\n"
        "    from sim import env\n"
        "    return importlib.import_module('annotate.cli'), __import__('skillbase')\n"
        "NOT_A_SPEC = 'see docs: here'\n"
    )
    names = {name for name, _ in imported_modules(source, "evaluate.policy")}
    assert names == {"importlib", "train.inference", "sim", "annotate.cli", "skillbase"}
    assert circles({("a", "b"): [], ("b", "c"): [], ("c", "a"): []}) == [["a", "b", "c", "a"]]
    assert circles({("a", "b"): [], ("b", "c"): []}) == []


def test_no_import_circle_between_packages_through_importlib_either() -> None:
    edges = package_edges()
    # the dynamic dependency is seen: evaluate's default loader names train.inference
    assert any(e.startswith("evaluate/policy.py") for e in edges[("evaluate", "train")])
    found = circles(edges)
    evidence = {
        " -> ".join(circle): [edges[pair] for pair in pairwise(circle)]
        for circle in found
    }
    assert found == [], evidence


def test_the_trainer_depends_on_the_contract_alone() -> None:
    edges = package_edges()
    assert {target for source, target in edges if source == "train"} <= {"contract", "skillbase"}
    assert {target for source, target in edges if source == "contract"} <= {"skillbase"}
