"""No function (or method) in the package is longer than MAX_LINES lines, decorators and
docstring included (issue 25): a longer one is split along what it does, as
report/markdown.py::write_report was along the report's sections."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "ftc_control"
MAX_LINES = 150


def function_lengths(source: str) -> list[tuple[str, int, int]]:
    """(qualified name, first line, lines) of every function of a module's source."""
    out: list[tuple[str, int, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                first = min([child.lineno] + [d.lineno for d in child.decorator_list])
                assert child.end_lineno is not None
                out.append((prefix + child.name, first, child.end_lineno - first + 1))
                visit(child, prefix + child.name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)
    visit(ast.parse(source), "")
    return out


def test_the_measure_counts_what_it_should() -> None:
    src = ("@deco\ndef a():\n    x = 1\n\n    def inner():\n        pass\n    return x\n\n\n"
           "class C:\n    def m(self):\n        if True:\n            pass\n")
    assert function_lengths(src) == [("a", 1, 7), ("a.inner", 5, 2), ("C.m", 11, 3)]


def test_no_function_is_longer_than_the_limit() -> None:
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 50
    long = [f"{path.relative_to(PACKAGE.parent)}:{line} {name} ({n} lines)"
            for path in files
            for name, line, n in function_lengths(path.read_text(encoding="utf-8"))
            if n > MAX_LINES]
    if long:
        pytest.fail(f"functions longer than {MAX_LINES} lines:\n" + "\n".join(long))
