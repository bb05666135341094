"""Structure measures of the camcourse package (issue 14): module size, function size, import cycles, repeats.

What is counted, so that anyone can check a number by hand:

- **lines** of a module or a function are its non-blank lines outside
  docstrings (comments count: they are part of what a maintainer reads);
- a **function** is any ``def`` (methods and nested functions included, a
  nested function's lines counting for its parent too), named
  ``module:Class.method``;
- the **import graph** has an edge ``a -> b`` for every import of camcourse
  module ``b`` in module ``a``, at module level or inside a function (a
  deferred import still ties the two modules together), but not under
  ``if TYPE_CHECKING:`` (never executed). ``from . import x`` inside a
  package is an edge to the submodule ``pkg.x`` when ``x`` is a module, to the
  package's ``__init__`` only when ``x`` is a name defined there; importing a
  submodule is not an edge to the packages that contain it;
- a **cycle** is a strongly connected component of that graph with more than
  one module;
- a **repeat** is a run of at least ``min_lines`` consecutive code lines
  (docstrings, blank lines and comments dropped, indentation ignored) that is
  identical in two places. Same-shape repeats with other names are what the
  ``duplicates`` command finds; this count is the strict, cheap one.

Run ``python tools/structure.py`` (or ``make structure``): it prints the report
and exits with status 1 when a module, a function or a cycle is over the
limits. ``tests/test_structure.py`` asserts the same limits.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 80
REPEAT_MIN_LINES = 6


@dataclass
class Module:
    """One parsed module: its dotted name, file, and the line numbers that are docstrings."""

    name: str
    path: Path
    is_package: bool
    tree: ast.Module
    lines: list[str]
    docstring_lines: set[int] = field(default_factory=set)

    def code_lines(self, first: int = 1, last: int | None = None) -> int:
        """Non-blank lines outside docstrings between ``first`` and ``last`` (1-based, inclusive)."""
        last = len(self.lines) if last is None else last
        return sum(1 for i in range(first, last + 1) if i not in self.docstring_lines and self.lines[i - 1].strip())


def _docstring_lines(tree: ast.AST) -> set[int]:
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                out.update(range(first.lineno, first.end_lineno + 1))
    return out


def load_package(root: str | Path = ".", package: str = "camcourse") -> dict[str, Module]:
    """Parse every ``.py`` file of ``package`` under ``root``; map dotted names to :class:`Module`."""
    base = Path(root)
    pkg = base / package
    if not (pkg / "__init__.py").is_file():
        raise ValueError(f"root must contain the package {package}/__init__.py, got {base.resolve()}")
    modules = {}
    for path in sorted(pkg.rglob("*.py")):
        parts = list(path.relative_to(base).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        src = path.read_text(encoding="utf-8")
        tree = ast.parse(src, filename=str(path))
        name = ".".join(parts)
        modules[name] = Module(name, path, is_package, tree, src.splitlines(), _docstring_lines(tree))
    return modules


def module_lines(modules: dict[str, Module]) -> dict[str, int]:
    """Non-docstring lines of every module."""
    return {name: mod.code_lines() for name, mod in modules.items()}


def function_lines(modules: dict[str, Module]) -> dict[str, int]:
    """Non-docstring lines of every function, keyed ``module:Qual.name``."""
    out = {}

    def visit(mod, node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                qual = prefix + child.name
                start = min([d.lineno for d in child.decorator_list] + [child.lineno])
                out[f"{mod.name}:{qual}"] = mod.code_lines(start, child.end_lineno)
                visit(mod, child, qual + ".")
            elif isinstance(child, ast.ClassDef):
                visit(mod, child, prefix + child.name + ".")
            else:
                visit(mod, child, prefix)

    for mod in modules.values():
        visit(mod, mod.tree, "")
    return out


def _runtime_imports(tree: ast.AST):
    """Import nodes that can execute: everything except the body of ``if TYPE_CHECKING:``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            yield from (n for stmt in node.orelse for n in _runtime_imports_stmt(stmt))
            continue
        yield from _runtime_imports_stmt(node)


def _runtime_imports_stmt(node):
    if isinstance(node, (ast.Import, ast.ImportFrom)):
        yield node
    else:
        yield from _runtime_imports(node)


def import_graph(modules: dict[str, Module]) -> dict[str, set[str]]:
    """Edges ``importer -> imported`` among the modules (see the module docstring for the rules)."""
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, mod in modules.items():
        for node in _runtime_imports(mod.tree):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                if node.level:
                    here = name.split(".") if mod.is_package else name.split(".")[:-1]
                    anchor = here[: len(here) - (node.level - 1)]
                    source = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                # ``from pkg import sub`` is an edge to the submodule; any other name
                # comes from pkg itself
                subs = [f"{source}.{alias.name}" for alias in node.names]
                targets = [s for s in subs if s in modules]
                if len(targets) < len(subs):
                    targets.append(source)
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    cycles = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return sorted(cycles)


def repeated_runs(modules: dict[str, Module], min_lines: int = REPEAT_MIN_LINES) -> list[list[tuple[str, int]]]:
    """Runs of ``min_lines`` identical code lines found in more than one place.

    Each entry lists the places ``(module, first line)`` of one repeated run.
    A repeat longer than ``min_lines`` lines is counted once: its later
    windows, each of which merely continues a repeated window one line up,
    are dropped.
    """
    seen: dict[tuple[str, ...], list[tuple[str, int, int]]] = defaultdict(list)
    for mod in modules.values():
        code = [
            (i, line.strip())
            for i, line in enumerate(mod.lines, 1)
            if i not in mod.docstring_lines and line.strip() and not line.strip().startswith("#")
        ]
        for k in range(len(code) - min_lines + 1):
            window = tuple(text for _, text in code[k : k + min_lines])
            seen[window].append((mod.name, k, code[k][0]))
    repeats = [places for places in seen.values() if len(places) > 1]
    starts = {(name, k) for places in repeats for name, k, _ in places}
    return sorted(
        [
            [(name, line) for name, _, line in places]
            for places in repeats
            if any((name, k - 1) not in starts for name, k, _ in places)
        ]
    )


@dataclass
class Report:
    """The measures of one tree and what is over the limits."""

    modules: dict[str, int]
    functions: dict[str, int]
    cycles: list[list[str]]
    repeats: list[list[tuple[str, int]]]
    max_module: int = MAX_MODULE_LINES
    max_function: int = MAX_FUNCTION_LINES

    @property
    def long_modules(self) -> dict[str, int]:
        return {k: v for k, v in self.modules.items() if v > self.max_module}

    @property
    def long_functions(self) -> dict[str, int]:
        return {k: v for k, v in self.functions.items() if v > self.max_function}

    @property
    def ok(self) -> bool:
        return not (self.long_modules or self.long_functions or self.cycles)

    def text(self, top: int = 10) -> str:
        """The report as printed by the command line."""
        out = [
            f"{len(self.modules)} modules, {sum(self.modules.values())} non-docstring lines, "
            f"{len(self.functions)} functions"
        ]
        out.append(f"largest modules (limit {self.max_module}):")
        for name, n in sorted(self.modules.items(), key=lambda kv: (-kv[1], kv[0]))[:top]:
            out.append(f"  {n:5d} {name}{'  OVER' if n > self.max_module else ''}")
        out.append(f"longest functions (limit {self.max_function}):")
        for name, n in sorted(self.functions.items(), key=lambda kv: (-kv[1], kv[0]))[:top]:
            out.append(f"  {n:5d} {name}{'  OVER' if n > self.max_function else ''}")
        out.append(f"import cycles: {len(self.cycles)}")
        out += [f"  {' <-> '.join(c)}" for c in self.cycles]
        out.append(f"repeated runs of {REPEAT_MIN_LINES}+ identical code lines: {len(self.repeats)} (reported only)")
        out += [f"  {', '.join(f'{m}:{line}' for m, line in places)}" for places in self.repeats[:top]]
        out.append(
            "within limits"
            if self.ok
            else f"OVER the limits: {len(self.long_modules)} module(s), {len(self.long_functions)} "
            f"function(s), {len(self.cycles)} cycle(s)"
        )
        return "\n".join(out)


def measure(
    root: str | Path = ".", *, max_module: int = MAX_MODULE_LINES, max_function: int = MAX_FUNCTION_LINES
) -> Report:
    """All measures of the camcourse package under ``root``."""
    modules = load_package(root)
    return Report(
        module_lines(modules),
        function_lines(modules),
        import_cycles(import_graph(modules)),
        repeated_runs(modules),
        max_module,
        max_function,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", default=".", help="folder holding camcourse/ (default: .)")
    parser.add_argument("--max-module", type=int, default=MAX_MODULE_LINES)
    parser.add_argument("--max-function", type=int, default=MAX_FUNCTION_LINES)
    parser.add_argument("--top", type=int, default=10, help="rows per table (default 10)")
    args = parser.parse_args(argv)
    report = measure(args.root, max_module=args.max_module, max_function=args.max_function)
    print(report.text(args.top))
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
