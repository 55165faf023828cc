"""List the modules over ``--module-lines`` lines and the functions over ``--function-lines`` lines in ``fesrl/``.

Usage: ``python scripts/code_size.py [--module-lines 400] [--function-lines 80]``; exit code 1 if any is listed.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "fesrl"


def oversized(module_lines: int, function_lines: int) -> list[str]:
    """One line per module or function above its limit, in path order."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        source = path.read_text()
        lines = source.count("\n")
        name = path.relative_to(ROOT.parent)
        if lines > module_lines:
            found.append(f"{name}: module of {lines} lines")
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                if length > function_lines:
                    found.append(f"{name}:{node.lineno}: {node.name} has {length} lines")
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module-lines", type=int, default=400)
    parser.add_argument("--function-lines", type=int, default=80)
    args = parser.parse_args()
    found = oversized(args.module_lines, args.function_lines)
    print("\n".join(found) or "none")
    sys.exit(1 if found else 0)


if __name__ == "__main__":
    main()
