"""The agent sees observations, never the world: ``get_jax.search`` imports nothing from
``get_jax.sim`` (DESIGN §2), checked on the source (every import statement, lazy ones too)."""

from __future__ import annotations

import ast
from pathlib import Path

import get_jax.search

SEARCH = Path(get_jax.search.__file__).parent


def _imports(path: Path) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append(node.module)
    return out


def test_search_imports_nothing_from_the_simulator():
    files = sorted(SEARCH.rglob("*.py"))
    assert len(files) > 10
    bad = {str(p.relative_to(SEARCH)): m for p in files for m in _imports(p)
           if m == "get_jax.sim" or m.startswith("get_jax.sim.")}  # fmt: skip
    assert bad == {}
