"""The package keeps its shape: no function of skin_fenicsx/ over 60 lines, and its
sub-packages import only downwards (no import, lazy or not, runs back up).

(Complexity is checked by ``make lint``: flake8 with mccabe, ``max-complexity`` in
``.flake8``.)  A function's length counts every line from ``def`` to its last line,
docstring included.
"""

from __future__ import annotations

import ast

import pytest

from conftest import ROOT

MAX_LINES = 60


def _functions(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


@pytest.mark.serial
def test_no_function_of_the_package_exceeds_60_lines():
    long = [f"{p.relative_to(ROOT)}:{line} {name} ({n} lines)"
            for p in sorted((ROOT / "skin_fenicsx").rglob("*.py"))
            for name, line, n in _functions(p) if n > MAX_LINES]
    assert not long, "functions over 60 lines: " + "; ".join(long)


def test_the_length_count_sees_a_long_function(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    f = tmp_path / "m.py"
    f.write_text(f"def f():\n{body}\n")
    assert [n for _, _, n in _functions(f)] == [MAX_LINES + 1]


#: The sub-packages from the bottom up: a module may import from its own layer and below.
LAYERS = ("root", "model", "output", "solve", "app", "evidence")


def _layer(parts):
    return parts[0] if len(parts) > 1 else "root"


def _imports(path, pkg_root):
    """(importer parts, imported parts) of every import of the package in ``path``,
    at any depth of the code (lazy imports in functions too)."""
    me = list(path.relative_to(pkg_root).with_suffix("").parts)
    if me[-1] == "__init__":
        me = me[:-1]
        pkg = me
    else:
        pkg = me[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = pkg[:len(pkg) - (node.level - 1)]
            target = base + (node.module.split(".") if node.module else [])
        elif node.module and node.module.split(".")[0] == "skin_fenicsx":
            target = node.module.split(".")[1:]
        else:
            continue
        for alias in node.names:
            yield me, (target if node.module else target + [alias.name])


def upward_imports(pkg_root):
    """Imports from a module of one layer into a higher one (the entry point
    ``__main__`` excepted)."""
    out = []
    for p in sorted(pkg_root.rglob("*.py")):
        for me, target in _imports(p, pkg_root):
            if me == ["__main__"]:
                continue
            if LAYERS.index(_layer(target)) > LAYERS.index(_layer(me)):
                out.append(f"{'.'.join(me)} imports {'.'.join(target)}")
    return out


def test_no_import_runs_back_up():
    assert upward_imports(ROOT / "skin_fenicsx") == []


def test_the_layer_check_sees_a_lazy_upward_import(tmp_path):
    pkg = tmp_path / "skin_fenicsx"
    (pkg / "model").mkdir(parents=True)
    (pkg / "model" / "m.py").write_text("def f():\n    from ..app.scene import run_scene\n")
    assert upward_imports(pkg) == ["model.m imports app.scene"]
