"""No module in ``src/`` over 500 lines and no function over 100 (STYLE.md: a file past ~500
lines is two ideas; a function that long is several steps that want names).

The check reads the source with ``ast``, as tests/test_layering.py does. A function's length is
its span, ``end_lineno - lineno + 1`` (decorators not counted, docstring and body counted).
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "rank3dgan"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 100


def modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def key(path: Path, name: str | None = None) -> str:
    rel = path.relative_to(PACKAGE).as_posix()
    return rel if name is None else f"{rel}::{name}"


def function_lengths(path: Path) -> dict[str, int]:
    """Qualified name (``Class.method``, ``outer.inner``) -> line span of every function."""
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    out[name] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(path.read_text(), str(path)), "")
    return out


def sizes() -> dict[str, tuple[int, int]]:
    """Key -> (length, limit) of every module and function in the package."""
    out = {}
    for path in modules():
        out[key(path)] = (len(path.read_text().splitlines()), MAX_MODULE_LINES)
        for name, length in function_lengths(path).items():
            out[key(path, name)] = (length, MAX_FUNCTION_LINES)
    return out


def test_the_measure_counts_a_function_s_whole_span(tmp_path):
    source = tmp_path / "m.py"
    source.write_text(
        "class A:\n    def f(self):\n        def g():\n            pass\n        return 1\n\n\n"
        "async def h():\n    pass\n"
    )
    assert function_lengths(source) == {"A.f": 4, "A.f.g": 2, "h": 2}


def test_no_module_or_function_is_too_long():
    found = sizes()
    too_long = [
        f"{name}: {length} lines (limit {limit})"
        for name, (length, limit) in found.items()
        if length > limit
    ]
    assert not too_long, "split these (STYLE.md):\n" + "\n".join(too_long)
