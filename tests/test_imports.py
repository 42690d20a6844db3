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
import numpy as np
import pytest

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


def test_the_top_level_is_the_everyday_work_and_moved_names_say_where_they_went():
    import warnings

    import gantry_rs as g

    assert len(g.__all__) <= 25 and len(set(g.__all__)) == len(g.__all__)
    for name in g.__all__:
        assert hasattr(g, name), name
    # A submodule is itself, not a function of its name that hides it.
    import gantry_rs.identify
    import gantry_rs.plants

    assert isinstance(gantry_rs.identify, type(g)) and g.identify.identify.__name__ == "identify"
    assert g.plants.robustness is g.robustness
    for name in ("study", "report", "paper", "calibration"):
        assert getattr(g, name).__name__ == f"gantry_rs.{name}"
    # Each moved name still resolves, to the object its new home holds, with
    # a warning naming that home.
    for name, home in g._MOVED.items():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            old = getattr(g, name)
        assert old is getattr(getattr(g, home), name), name
        assert [str(x.message) for x in w] == [f"gantry_rs.{name} is now gantry_rs.{home}.{name}"]
        assert w[0].category is DeprecationWarning and w[0].filename == __file__
        assert name not in dir(g)
    with pytest.raises(AttributeError, match="has no attribute 'nonsense'"):
        g.nonsense  # noqa: B018
    # The function gantry_rs.identify was, called as before.
    n, ts = 2000, 1e-3
    u = g.identify.prbs(n, 50, 1.0, seed=1)
    y = g._core.open_loop([2000.0], [1.0, 80.0, 0.0], ts, u)
    t = np.arange(n) * ts
    with pytest.warns(
        DeprecationWarning,
        match=r"^gantry_rs\.identify\(\.\.\.\) is now gantry_rs\.identify\.identify\(\.\.\.\)$",
    ):
        old = g.identify(t, u, y, structure="integrator+1", offset="none")
    new = g.identify.identify(t, u, y, structure="integrator+1", offset="none")
    assert old.tf == new.tf
    np.testing.assert_allclose(new.tf.num, [2000.0], rtol=1e-6)
