"""Functions stay short: at most MAX_LINES lines of code each, outside numba kernels.

A function's length is its lines from ``def`` to its last line minus its docstring (the
docstrings are long on purpose: units, shapes, parameters). Numba kernels (decorated with
``njit``, ``jit``, ``vectorize``, ...) are exempt: splitting a kernel costs calls that numba may
not inline, and they are measured by the benchmarks instead. No function is over the limit now
(the last eight were split this stop), so there is no allow-list: any long function fails.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (ROOT / "tissuestress", ROOT / "plugins" / "napari_tissuestress")
MAX_LINES = 80
KERNEL_DECORATORS = ("njit", "jit", "vectorize", "guvectorize", "stencil", "cfunc")


def code_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines of ``fn`` from ``def`` to its end, without its docstring."""
    n = fn.end_lineno - fn.lineno + 1
    first = fn.body[0]
    if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            and isinstance(first.value.value, str)):
        n -= first.end_lineno - first.lineno + 1
    return n


def is_kernel(fn) -> bool:
    return any(any(k in ast.unparse(d) for k in KERNEL_DECORATORS) for d in fn.decorator_list)


def functions(path: Path):
    """(qualified name, node) of every function and method of a module, nested ones included."""
    out = []

    def visit(node, prefix):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append((prefix + ch.name, ch))
                visit(ch, prefix + ch.name + ".")
            elif isinstance(ch, ast.ClassDef):
                visit(ch, prefix + ch.name + ".")
            else:
                visit(ch, prefix)

    visit(ast.parse(path.read_text(encoding="utf-8")), "")
    return out


def long_functions() -> dict[str, int]:
    """"path::name" -> code lines of every non-kernel function over MAX_LINES."""
    found = {}
    for pkg in PACKAGES:
        for path in sorted(pkg.rglob("*.py")):
            for name, fn in functions(path):
                n = code_lines(fn)
                if n > MAX_LINES and not is_kernel(fn):
                    found[f"{path.relative_to(ROOT).as_posix()}::{name}"] = n
    return found


def test_code_lines_counts_without_the_docstring():
    tree = ast.parse('def f(x):\n    """One\n\n    two.\n    """\n    y = x\n    return y\n')
    assert code_lines(tree.body[0]) == 3  # def, y = x, return y
    tree = ast.parse("def g():\n    return 1\n")
    assert code_lines(tree.body[0]) == 2


def test_kernels_are_recognised():
    tree = ast.parse("@njit(cache=True)\ndef k(a):\n    return a\n\n@staticmethod\ndef s():\n"
                     "    pass\n")
    assert is_kernel(tree.body[0]) and not is_kernel(tree.body[1])


def test_no_long_function():
    long = long_functions()
    assert not long, f"functions over {MAX_LINES} lines (split them into named steps): {long}"


def test_the_rule_sees_a_long_function(tmp_path):
    """The counting is live: an 81-line function is found, the same as a kernel is not."""
    body = "".join(f"    x{i} = {i}\n" for i in range(80))
    src = tmp_path / "m.py"
    src.write_text(f"def long():\n{body}\n\n@njit\ndef kernel():\n{body}")
    lengths = {n: code_lines(fn) for n, fn in functions(src) if not is_kernel(fn)}
    assert lengths == {"long": 81}


if __name__ == "__main__":  # list them: python tests/test_function_length.py
    for where, n in sorted(long_functions().items(), key=lambda kv: -kv[1]):
        print(f"{n:5d}  {where}")
