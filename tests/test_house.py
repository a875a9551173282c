"""House rules that a reviewer would otherwise check by hand (issue 9): no function in src/ has
more than 80 lines of code after its docstring (the right-hand side of the equations of motion
at most 120), and no ``# fmt: skip`` marker escapes ``ruff format``."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "railwind"
LIMITS = {"rhs_core": 120, "rhs": 120}


def _code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef, lines: list[str]) -> int:
    body = node.body
    first = body[0]
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    ):
        body = body[1:]
    if not body:
        return 0
    text = lines[body[0].lineno - 1 : node.end_lineno]
    return sum(1 for line in text if line.strip() and not line.strip().startswith("#"))


def test_functions_are_short():
    long = []
    for path in sorted(SRC.rglob("*.py")):
        source = path.read_text()
        lines = source.splitlines()
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = _code_lines(node, lines)
                if n > LIMITS.get(node.name, 80):
                    long.append(f"{path.relative_to(SRC)}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long


def test_no_format_escapes():
    marked = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if "fmt: skip" in p.read_text()]
    assert not marked, marked
