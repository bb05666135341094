"""Near-copies of the reference library in a submission, found by comparing syntax trees.

The references of most questions are the library's own functions
(:func:`camcourse.grading.registry.library`). A student who pastes such a
function (or the private helper doing its work) into the notebook and renames
a few variables passes every hidden check; the sandbox cannot see that, the
syntax tree can. Both functions are reduced to a sequence of tokens in which
every local name, argument and docstring is dropped and names are replaced by
their order of first appearance (so renaming changes nothing), while the
attribute names (``np.arctan2``, ``.T``), operators and constants are kept.
The similarity is the share of the library function's tokens found, in
order, in the student's (:class:`difflib.SequenceMatcher` blocks).

A flag is a signal for a TA, never a penalty: short functions (a skew matrix
can only be written one way) are not compared at all.
"""

from __future__ import annotations

import ast
import difflib
import importlib
import inspect
import textwrap
from collections import Counter

__all__ = ["tokens", "similarity", "library_functions", "copy_flags", "MIN_TOKENS", "THRESHOLD"]

#: Library functions shorter than this many tokens are not compared.
MIN_TOKENS = 120
#: Share of the library function found in the student's at which a flag is raised.
THRESHOLD = 0.85


class _Tokens(ast.NodeVisitor):
    def __init__(self):
        self.out: list = []
        self.names: dict = {}

    def _name(self, name: str) -> str:
        return self.names.setdefault(name, f"v{len(self.names)}")

    def generic_visit(self, node):
        if (
            isinstance(node, (ast.Expr,))
            and isinstance(getattr(node, "value", None), ast.Constant)
            and isinstance(node.value.value, str)
        ):
            return  # docstrings and bare strings
        if isinstance(node, (ast.expr_context, ast.Load, ast.Store, ast.Del)):
            return
        self.out.append(type(node).__name__)
        if isinstance(node, ast.Name):
            self.out.append(self._name(node.id))
        elif isinstance(node, ast.arg):
            self.out.append(self._name(node.arg))
            return  # annotations are not part of the algorithm
        elif isinstance(node, ast.Attribute):
            self.out.append("." + node.attr)
        elif isinstance(node, ast.Constant):
            self.out.append(repr(node.value) if not isinstance(node.value, str) else "str")
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            self._name(node.name)
            for child in node.body:
                self.visit(child)
            self.visit(node.args)
            return
        super().generic_visit(node)


def tokens(func_node) -> list:
    """Normalised token sequence of a function definition (an ``ast.FunctionDef``)."""
    t = _Tokens()
    t.visit(func_node)
    return t.out


def similarity(library_tokens: list, student_tokens: list) -> float:
    """Share of the library's tokens matched in order by the student's, in [0, 1]."""
    if not library_tokens:
        return 0.0
    sm = difflib.SequenceMatcher(None, library_tokens, student_tokens, autojunk=False)
    return sum(b.size for b in sm.get_matching_blocks()) / len(library_tokens)


def _function_node(func):
    try:
        source = textwrap.dedent(inspect.getsource(func))
        tree = ast.parse(source)
    except (OSError, TypeError, SyntaxError):
        return None
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            return node
    return None


_CACHE: dict = {}


def library_functions(reference) -> list:
    """``(qualified name, tokens)`` of a reference and of the module helpers it calls.

    ``reference`` is a registry reference: a function made by
    :func:`~camcourse.grading.registry.library` (named ``camcourse.<module>.<name>``)
    or a plain function.
    """
    key = getattr(reference, "__qualname__", repr(reference))
    if key in _CACHE:
        return _CACHE[key]
    func = reference
    name = getattr(reference, "__name__", "")
    if name.startswith("camcourse."):
        module, _, attr = name.rpartition(".")
        try:
            func = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError):
            _CACHE[key] = []
            return []
    out = []
    node = _function_node(func)
    module = inspect.getmodule(func)
    if node is not None:
        out.append((f"{func.__module__}.{func.__name__}", tokens(node)))
        # Helpers of the same module that do the work (``_rotvec_block`` behind
        # ``matrix_to_rotvec``): a copy of those is as much a copy.
        called = {n.func.id for n in ast.walk(node) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)}
        for helper in sorted(called):
            h = getattr(module, helper, None)
            if inspect.isfunction(h) and h.__module__ == func.__module__:
                hn = _function_node(h)
                if hn is not None:
                    out.append((f"{h.__module__}.{h.__name__}", tokens(hn)))
    _CACHE[key] = out
    return out


def _student_functions(nb) -> dict:
    funcs = {}
    from .static import _to_python

    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "code":
            continue
        src = cell.get("source", "")
        src = "".join(src) if isinstance(src, list) else src
        try:
            tree = ast.parse(_to_python(src))
        except SyntaxError:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                funcs[node.name] = node
    return funcs


def copy_flags(nb, questions) -> list:
    """One sentence per question whose code is a near copy of the library's implementation.

    Every function the student defines is compared with the reference of each
    question (and its helpers); the flag names the student's function, the
    library function and the similarity.
    """
    student = {name: tokens(node) for name, node in _student_functions(nb).items()}
    counts = {name: Counter(t) for name, t in student.items()}
    flags = []
    for q in questions:
        best = (0.0, None, None)
        for lib_name, lib_tokens in library_functions(q.reference):
            if len(lib_tokens) < MIN_TOKENS:
                continue
            lib_count = Counter(lib_tokens)
            for fname, toks in student.items():
                # The multiset overlap bounds the in-order match from above, and is cheap.
                if sum((lib_count & counts[fname]).values()) < THRESHOLD * len(lib_tokens):
                    continue
                s = similarity(lib_tokens, toks)
                if s > best[0]:
                    best = (s, lib_name, fname)
        if best[0] >= THRESHOLD:
            flags.append(
                f"`{q.id}`: the function `{best[2]}` is a near copy of the library's "
                f"`{best[1]}` ({100 * best[0]:.0f}% of its syntax tree, after renaming)"
            )
    return flags
