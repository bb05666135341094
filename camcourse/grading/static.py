"""Static reading of a submission: forbidden imports, and code the grader cannot vouch for.

The second line of defence (the first is the sandbox, which cannot import the
library at all). Every code cell is turned into plain Python with IPython's own
transformer (``%magics``, ``!shell`` and ``name?`` become the calls they stand
for), then parsed; the bodies of magics that run Python (``%%capture``,
``%%time``, ``%time``, ``%timeit``, ``%%prun``) are parsed too. Findings come
in four kinds:

``import``
    a module imported, with its full dotted name (``from a.b import c``
    records ``a.b`` and ``a.b.c``, since ``c`` may be a submodule);
``use``
    a dotted name reached through attributes of an imported one
    (``import scipy.spatial`` then ``scipy.spatial.transform.Rotation``);
``camcourse``
    a part of the reference library other than ``camcourse.grading.check``;
``review``
    something that cannot be proven harmless: ``exec``/``eval``/``__import__``,
    ``importlib``/``pydoc.locate``/``builtins``, ``get_ipython().run_cell``,
    writing or reading ``.py``/``.ipynb`` files, magics that run or load code,
    shell commands other than plain listing ones.

A question scores zero only on what is proven: one of its forbidden modules,
or the library, is imported (:func:`forbidden_reasons`). ``review`` findings do
not change the score; they flag the submission for a TA, with the exact line
(:func:`review_reasons`). Docstrings and comments mentioning the library,
``check?``, ``%load_ext autoreload``/``%autoreload``, ``%matplotlib`` and
``!ls`` are never findings.
"""

from __future__ import annotations

import ast
import functools
import re
import shlex
from dataclasses import dataclass

__all__ = ["Finding", "analyze_notebook", "analyze_source", "forbidden_reasons", "review_reasons"]

#: The only names of camcourse a notebook may use: ``check`` and its package.
_ALLOWED_NAMES = {"camcourse.grading", "camcourse.grading.check", "camcourse.grading.run_checks"}
_DYNAMIC_CALLS = {"exec", "eval", "compile", "__import__", "execfile"}
_REVIEW_MODULES = (
    "importlib",
    "runpy",
    "imp",
    "zipimport",
    "pkgutil",
    "ctypes",
    "pydoc",
    "builtins",
    "code",
    "codeop",
    "marshal",
    "subprocess",
    "site",
    "sysconfig",
    "types",
)
_REVIEW_ATTRS = {
    "sys.modules",
    "sys.path",
    "sys.meta_path",
    "sys.path_hooks",
    "os.system",
    "os.popen",
    "os.execv",
    "os.execve",
    "os.execl",
    "os.spawnl",
    "os.spawnv",
    "os.posix_spawn",
    "os.fork",
    "os.kill",
    "os.killpg",
}
_DUNDER_ATTRS = {
    "__globals__",
    "__code__",
    "__builtins__",
    "__subclasses__",
    "__loader__",
    "__spec__",
    "__closure__",
    "__import__",
}
_IPYTHON_RUNNERS = {
    "run_cell",
    "run_code",
    "run_source",
    "ex",
    "ev",
    "safe_execfile",
    "safe_run_module",
    "run_cell_async",
    "transform_cell",
    "kernel",
    "user_ns",
    "push",
}
#: Line magics that neither run nor load code (their argument is not Python).
_SAFE_LINE_MAGICS = {
    "matplotlib",
    "precision",
    "pprint",
    "who",
    "whos",
    "who_ls",
    "config",
    "pinfo",
    "pinfo2",
    "psearch",
    "pdoc",
    "pdef",
    "pfile",
    "psource",
    "autoreload",
    "xmode",
    "pwd",
    "history",
    "reset",
    "env",
    "page",
    "lsmagic",
    "magic",
    "quickref",
    "colors",
    "doctest_mode",
    "notebook",
    "alias_magic",
    "pylab",
    "ls",
}
#: Magics whose argument (line) or body (cell) is Python: parsed like a cell.
_PYTHON_LINE_MAGICS = {"time", "timeit", "prun"}
_PYTHON_CELL_MAGICS = {"capture", "time", "timeit", "prun"}
_SAFE_CELL_MAGICS = {"html", "markdown", "latex", "svg", "javascript", "js"}
#: Shell commands that only look: ``!ls`` and friends.
_SAFE_SHELL = {
    "ls",
    "pwd",
    "echo",
    "cat",
    "head",
    "tail",
    "wc",
    "date",
    "whoami",
    "hostname",
    "uname",
    "which",
    "nproc",
    "free",
    "df",
    "du",
    "tree",
    "file",
    "nvidia-smi",
    "lscpu",
    "env",
}
_SHELL_META = re.compile(r"[;&|<>`$]")
_FILE_SUFFIX = re.compile(r"\.(py|pyc|pth|so|ipynb)\b", re.I)
_TIMEIT_OPTS = re.compile(r"^\s*(?:-(?:[nrp]\s*\S+|[qoct])\s+)*")


@dataclass(frozen=True)
class Finding:
    """What the static check found: ``kind`` is ``"import"``, ``"use"``, ``"camcourse"`` or ``"review"``.

    ``text`` is the source line concerned, as the student wrote it.
    """

    kind: str
    name: str
    cell: int
    line: int
    text: str = ""

    def where(self) -> str:
        return f"cell {self.cell + 1}, line {self.line}"

    def describe(self) -> str:
        if self.kind == "import":
            return f"imports `{self.name}` ({self.where()})"
        if self.kind == "use":
            return f"uses `{self.name}` ({self.where()})"
        if self.kind == "camcourse":
            return f"uses `{self.name}` ({self.where()}): the library holding the reference answers"
        return f"{self.name} ({self.where()}): `{_clip(self.text)}`"


def _clip(text: str, n: int = 160) -> str:
    text = " ".join(text.split()).replace("`", "'")
    return text if len(text) <= n else text[: n - 3] + "..."


def _is_under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _dotted(node) -> list | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return list(reversed(parts))
    return None


def _const_str(node) -> str | None:
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _is_get_ipython(node) -> bool:
    return isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "get_ipython"


class _Visitor(ast.NodeVisitor):
    def __init__(self, cell: int, lines: list, aliases: dict, offset: int = 0):
        self.cell = cell
        self.lines = lines
        self.offset = offset
        self.aliases = aliases  # name bound in the notebook -> module dotted name
        self.findings: list[Finding] = []
        self.nested: list = []  # (python source, line offset) of magic bodies to parse

    def _text(self, node) -> str:
        i = getattr(node, "lineno", 1) + self.offset - 1
        return self.lines[i] if 0 <= i < len(self.lines) else ""

    def _add(self, kind, name, node):
        self.findings.append(Finding(kind, name, self.cell, getattr(node, "lineno", 1) + self.offset, self._text(node)))

    def _module(self, name, node):
        self._add("import", name, node)
        if _is_under(name, "camcourse") and name not in _ALLOWED_NAMES:
            self._add("camcourse", name, node)
        hit = next((m for m in _REVIEW_MODULES if _is_under(name, m)), None)
        if hit:
            self._add("review", f"uses `{hit}`, which can load code by name", node)

    # -- imports and names --------------------------------------------------------------------

    def visit_Import(self, node):
        for alias in node.names:
            self._module(alias.name, node)
            if alias.asname:
                self.aliases[alias.asname] = alias.name
            else:
                head = alias.name.split(".")[0]
                self.aliases[head] = head
        self.generic_visit(node)

    def visit_ImportFrom(self, node):
        if node.level == 0 and node.module:
            if node.module not in ("camcourse", "camcourse.grading"):
                # ``from camcourse.grading import check`` is judged by the name it binds.
                self._module(node.module, node)
            for alias in node.names:
                if alias.name == "*":
                    if _is_under(node.module, "camcourse") and node.module != "camcourse.grading":
                        self._add("camcourse", f"{node.module}.*", node)
                    continue
                full = f"{node.module}.{alias.name}"
                self._module(full, node)
                self.aliases[alias.asname or alias.name] = full
        self.generic_visit(node)

    def visit_Attribute(self, node):
        parts = _dotted(node)
        if parts and parts[0] in self.aliases:
            full = ".".join([self.aliases[parts[0]]] + parts[1:])
            if full not in self.aliases.values():
                self._add("use", full, node)
            if _is_under(full, "camcourse") and not any(_is_under(full, a) for a in _ALLOWED_NAMES):
                self._add("camcourse", full, node)
            hit = next((a for a in _REVIEW_ATTRS if _is_under(full, a)), None)
            if hit:
                self._add("review", f"uses `{hit}`", node)
            # Only the longest chain counts: do not re-visit its prefixes.
            return
        if node.attr in _DUNDER_ATTRS:
            self._add("review", f"reaches `{node.attr}`, a way around the import system", node)
        if node.attr in _IPYTHON_RUNNERS and (
            _is_get_ipython(node.value)
            or (isinstance(node.value, ast.Name) and node.value.id in ("ip", "ipy", "ipython", "shell", "_ip"))
        ):
            self._add("review", f"runs code through IPython (`{node.attr}`)", node)
        self.generic_visit(node)

    def visit_Name(self, node):
        if node.id in _DYNAMIC_CALLS:
            self._add("review", f"uses `{node.id}`, dynamic code the grader cannot check", node)
        elif node.id == "__builtins__":
            self._add("review", "reaches `__builtins__`, a way around the import system", node)

    # -- calls: magics, shell, files ------------------------------------------------------------

    def visit_Call(self, node):
        func = node.func
        if isinstance(func, ast.Attribute) and _is_get_ipython(func.value):
            self._ipython_call(func.attr, node)
            for arg in node.args[2:] if func.attr == "run_cell_magic" else ():
                self.visit(arg)
            return
        is_print = isinstance(func, ast.Name) and func.id == "print"
        strings = (
            []
            if is_print
            else [
                s
                for arg in list(node.args) + [k.value for k in node.keywords]
                for s in map(_const_str, ast.walk(arg))
                if s is not None
            ]
        )
        for s in strings:
            if _FILE_SUFFIX.search(s):
                self._add("review", "names a code or notebook file", node)
                break
            if "camcourse" in s and not any(s.strip() == a for a in _ALLOWED_NAMES):
                self._add("review", "names the library in a call", node)
                break
        self.generic_visit(node)

    def _ipython_call(self, method, node):
        args = [_const_str(a) for a in node.args]
        magic = args[0] if args else None
        if method in ("system", "getoutput"):
            if magic is None or not _safe_shell(magic):
                self._add("review", "runs a shell command", node)
            return
        if method == "run_line_magic":
            rest = args[1] if len(args) > 1 else ""
            if magic in _PYTHON_LINE_MAGICS and rest is not None:
                body = _TIMEIT_OPTS.sub("", rest) if magic == "timeit" else rest
                self.nested.append((body, getattr(node, "lineno", 1) - 1 + self.offset))
            elif magic == "load_ext" and rest is not None and rest.strip() == "autoreload":
                pass
            elif magic == "aimport" and rest is not None:
                for name in rest.replace(",", " ").split():
                    self._module(name.lstrip("-"), node)
            elif magic in _SAFE_LINE_MAGICS:
                pass
            elif magic in ("cd",):
                pass
            else:
                self._add("review", f"uses the magic `%{magic}`" if magic else "uses a computed magic", node)
            return
        if method == "run_cell_magic":
            body = args[2] if len(args) > 2 else None
            if magic in _PYTHON_CELL_MAGICS and body is not None:
                # The body starts on the cell's second line.
                self.nested.append((body, getattr(node, "lineno", 1) + self.offset))
            elif magic in _SAFE_CELL_MAGICS:
                pass
            else:
                self._add("review", f"uses the cell magic `%%{magic}`" if magic else "uses a computed cell magic", node)
            return
        if method in _IPYTHON_RUNNERS:
            self._add("review", f"runs code through IPython (`{method}`)", node)


def _safe_shell(command: str) -> bool:
    if _SHELL_META.search(command):
        return False
    try:
        words = shlex.split(command)
    except ValueError:
        return False
    return bool(words) and words[0] in _SAFE_SHELL


_ESCAPES = re.compile(r"[%!?]|^\s*[,;/]", re.M)


@functools.lru_cache(maxsize=4096)
def _to_python(source: str) -> str:
    # Plain Python (no magic, shell, help or autocall escape) needs no transformation,
    # and IPython's tokenizing transformer is the slowest part of the check.
    if not _ESCAPES.search(source):
        return source
    try:
        from IPython.core.inputtransformer2 import TransformerManager
    except ImportError:  # pragma: no cover - IPython comes with ipykernel
        return source
    try:
        return TransformerManager().transform_cell(source)
    except Exception:
        return source


def _analyze(source: str, cell: int, lines: list, aliases: dict, offset: int, depth: int = 0):
    code = _to_python(source)
    try:
        tree = ast.parse(code)
    except SyntaxError as exc:
        return [], f"cell {cell + 1} does not parse: {exc.msg} (line {(exc.lineno or 1) + offset})"
    visitor = _Visitor(cell, lines, aliases, offset)
    visitor.visit(tree)
    findings = visitor.findings
    for body, off in visitor.nested:
        if depth < 4:
            f, _ = _analyze(body, cell, lines, aliases, off, depth + 1)
            findings += f
    return findings, None


def analyze_source(source: str, cell: int = 0, aliases: dict | None = None) -> tuple:
    """Findings of one cell and a parse error message (or None).

    ``aliases`` (names bound by earlier cells' imports) is updated in place.

    Examples
    --------
    >>> f, _ = analyze_source("'''Unlike camcourse.rotation, this is mine.'''\\ncheck?")
    >>> f
    []
    >>> [x.kind for x in analyze_source("import scipy.spatial\\nscipy.spatial.transform.Rotation")[0]]
    ['import', 'use']
    """
    lines = source.splitlines()
    return _analyze(source, cell, lines, {} if aliases is None else aliases, 0)


def analyze_notebook(nb) -> tuple:
    """All findings of a notebook (an ``nbformat`` node) and the list of parse problems."""
    findings, problems, aliases = [], [], {}
    for i, cell in enumerate(nb.get("cells", [])):
        if cell.get("cell_type") != "code":
            continue
        source = cell.get("source", "")
        if isinstance(source, list):
            source = "".join(source)
        f, err = analyze_source(source, i, aliases)
        findings += f
        if err:
            problems.append(err)
    return findings, problems


def forbidden_reasons(findings, forbidden) -> list:
    """Why a question with these ``forbidden`` modules scores zero (empty list: it does not).

    Examples
    --------
    >>> f, _ = analyze_source("import numpy as np\\nfrom scipy.spatial.transform import Rotation")
    >>> forbidden_reasons(f, ("camcourse", "scipy.spatial.transform"))
    ['imports `scipy.spatial.transform` (cell 1, line 2)']
    >>> forbidden_reasons(analyze_source("from camcourse.grading import check")[0], ("camcourse",))
    []
    >>> forbidden_reasons(analyze_source("exec(code)")[0], ("camcourse",))
    []
    """
    reasons = {}
    for f in findings:
        # One line per construct: ``from a.b import c`` matches through both a.b and a.b.c.
        if f.kind == "camcourse" and "camcourse" in forbidden:
            reasons.setdefault(("camcourse", f.cell, f.line), f.describe())
        elif f.kind in ("import", "use") and not _is_under(f.name, "camcourse"):
            hit = next((m for m in forbidden if _is_under(f.name, m)), None)
            if hit is not None:
                reasons.setdefault(("import", hit, f.cell, f.line), f.describe())
    return list(reasons.values())


def review_reasons(findings) -> list:
    """What a TA should look at: one sentence per flagged line, with the line itself.

    Examples
    --------
    >>> review_reasons(analyze_source("x = 1\\nexec('import cv2')")[0])
    ["uses `exec`, dynamic code the grader cannot check (cell 1, line 2): `exec('import cv2')`"]
    """
    seen = {}
    for f in findings:
        if f.kind == "review":
            seen.setdefault((f.cell, f.line, f.name), f.describe())
    return list(seen.values())
