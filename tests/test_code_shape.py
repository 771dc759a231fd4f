"""The package keeps its functions short: no function of skin_fenicsx/ over 60 lines.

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
