"""The package's modules form no import cycle, counting imports inside
functions (one there would only hide the cycle) and leaving out those
under ``if TYPE_CHECKING:``; and each module imports on its own in a
fresh interpreter."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Set

import gantry_rs

PACKAGE = Path(gantry_rs.__file__).parent
ROOT = PACKAGE.parent


def _modules() -> Dict[str, Path]:
    """Every module of the package, by dotted name (a package by its own)."""
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _imports(name: str, path: Path, known: Set[str]) -> Set[str]:
    """The package's modules that ``name`` imports anywhere in its file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    typing_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                typing_only.update(id(n) for n in ast.walk(sub))
    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in known:
                    out.add(sub)
                elif target in known:
                    out.add(target)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in known)
    out.discard(name)
    return out


def _cycle(graph: Dict[str, Set[str]]) -> List[str]:
    """One import cycle of ``graph`` (its modules in order), or []."""
    state: Dict[str, int] = {}
    stack: List[str] = []

    def visit(v: str) -> List[str]:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return stack[stack.index(w) :] + [w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        stack.pop()
        state[v] = 2
        return []

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return []


def test_the_modules_form_no_import_cycle():
    mods = _modules()
    known = set(mods) | {"gantry_rs._core"}
    graph = {name: _imports(name, path, known) for name, path in mods.items()}
    graph["gantry_rs._core"] = set()
    assert len(mods) > 20 and graph["gantry_rs.results"] >= {"gantry_rs.config"}
    cycle = _cycle(graph)
    assert not cycle, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_check_finds_a_cycle_through_a_function_level_import(tmp_path):
    # The check itself, on a package written for it.
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import f\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n")
    (pkg / "c.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n"
    )
    names = {"p": pkg / "__init__.py"}
    names.update({f"p.{m}": pkg / f"{m}.py" for m in "abc"})
    graph = {n: _imports(n, f, set(names)) for n, f in names.items()}
    assert graph["p.c"] == set()
    assert _cycle(graph) == ["p.a", "p.b", "p.a"]


def test_each_module_imports_on_its_own():
    names = [n for n in _modules() if not n.endswith("__main__")]
    # One interpreter; the package's modules dropped before each import
    # (the extension stays: it cannot be initialised twice).
    code = (
        "import importlib, sys\n"
        "import gantry_rs._core\n"
        f"for name in {names!r}:\n"
        "    for m in [m for m in sys.modules if m.startswith('gantry_rs')]:\n"
        "        if m != 'gantry_rs._core':\n"
        "            del sys.modules[m]\n"
        "    importlib.import_module(name)\n"
        "print('ok', len(" + repr(names) + "))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.startswith("ok")
