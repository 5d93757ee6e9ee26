"""Check the package's layering (import-linter contracts) and that no modules import in a cycle.

    python tools/lint_imports.py            # what `make test` and `make lint` run
    python tools/lint_imports.py TREE       # another tree (the layer tests lint edited copies)

The package is read as a ``python`` started in TREE imports it: ``TREE/swarm_forage``, whose
links (``model -> ../model``, ...) bring in the folders. The contracts in ``TREE/pyproject.toml``
are checked there, and grimp's import graph is searched for cycles. A plain ``lint-imports`` at
the root reads the same package; this script adds the cycle search and makes sure that what it
reads is TREE's own package, complete.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def cycles(package: str) -> list[list[str]]:
    """Groups of modules that import each other in a cycle (strongly connected components)."""
    import grimp
    import networkx as nx

    graph = grimp.build_graph(package, exclude_type_checking_imports=True)
    edges = nx.DiGraph()
    for module in graph.modules:
        edges.add_node(module)
        for imported in graph.find_modules_directly_imported_by(module):
            # a package's __init__ importing its own submodule is not a cycle between modules
            if not imported.startswith(module + "."):
                edges.add_edge(module, imported)
    return [sorted(c) for c in nx.strongly_connected_components(edges) if len(c) > 1]


def main(tree: Path = ROOT) -> int:
    path = str(tree)
    sys.path.insert(0, path)
    # Imported first: a checkout without links stops here with the reason, not later with a
    # lint of four modules; and the package linted must be this tree's, not an installed one.
    try:
        import swarm_forage
    except ImportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not Path(swarm_forage.__file__).is_relative_to(path):
        print(
            f"error: swarm_forage comes from {swarm_forage.__file__}, not {path}", file=sys.stderr
        )
        return 2
    code = subprocess.call(
        [
            str(Path(sys.executable).with_name("lint-imports")),
            "--no-cache",  # writes nothing into the tree it reads
            str(tree / "pyproject.toml"),
        ],
        cwd=path,
        env={"PYTHONPATH": path, "PATH": os.defpath},
    )
    found = cycles("swarm_forage")
    for group in found:
        print(f"import cycle: {' <-> '.join(group)}", file=sys.stderr)
    if not found:
        print("no import cycles between modules")
    return code or (1 if found else 0)


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else ROOT))
