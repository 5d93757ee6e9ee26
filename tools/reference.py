"""Write docs/reference.md: every parameter and metric, from their declarations.

    python tools/reference.py          # rewrite docs/reference.md
    python tools/reference.py --check  # exit 1 if it is out of date (tests/test_readme.py)

The tables are generated, never hand-edited: a parameter or metric declared in code appears
here with its default, range, meaning and source the next time this runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarm_forage.agents.policies import REGISTRY, declared_params
from swarm_forage.model.declarations import SCENARIO_PARAMS
from swarm_forage.model.metrics import METRICS
from swarm_forage.model.params import table

TARGET = Path(__file__).resolve().parent.parent / "docs" / "reference.md"


def text() -> str:
    users = {
        name: ", ".join(p.NAME for p in REGISTRY.values() if name in {q.name for q in p.PARAMS})
        for name in declared_params()
    }
    lines = [
        "# Reference: parameters and metrics",
        "",
        "Generated from the declarations by `python tools/reference.py`; do not edit by hand.",
        "Every name works as a `ForagingModel(...)` keyword, in `mesa.batch_run` parameter",
        "dicts, as `forage run --param name=value`, in sweep files and in the app.",
        "",
        "## The scenario's parameters",
        "",
        table(list(SCENARIO_PARAMS)),
        "## The policies' parameters",
        "",
        "Each is read only by the policies that declare it: "
        + "; ".join(f"`{name}` by {who}" for name, who in users.items())
        + ".",
        "",
        table(list(declared_params().values())),
        "## Capabilities",
        "",
        "| policy | capabilities |",
        "|---|---|",
        *(
            f"| `{p.NAME}` | {', '.join(sorted(p.CAPABILITIES)) or '-'} |"
            for p in REGISTRY.values()
        ),
        "",
        "## Metrics (one value per run)",
        "",
        "| name | meaning | kind | in Table I |",
        "|---|---|---|---|",
        *(f"| `{m.name}` | {m.doc} | {_kind(m)} | {'yes' if m.table else ''} |" for m in METRICS),
        "",
    ]
    return "\n".join(lines)


def _kind(metric) -> str:
    return "count" if metric.integer else "fraction" if metric.fraction else "number"


def main() -> int:
    if "--check" in sys.argv:
        if TARGET.read_text() != text():
            print(f"{TARGET} is out of date: run python tools/reference.py", file=sys.stderr)
            return 1
        return 0
    TARGET.write_text(text())
    print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
