"""Kernel speed of this tree beside another revision's, measured in one run, interleaved.

    python benchmarks/against.py e862f05            # or: make bench AGAINST=e862f05

The other revision is checked out into a temporary git worktree. One worker process per tree
loads its kernel; the two are asked in turn (ABAB...) for the robot-steps per second of each
policy on the paper's set (40 runs x up to 30,000 steps, default scenario, seed 2013), best of
``--repeats``, so that both see the same machine load. The two trees must give the same runs,
or the comparison means nothing. A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

WORKER = textwrap.dedent(
    """
    import importlib.util, json, sys, time, tomllib
    from pathlib import Path
    if sys.argv[1]:
        # The other tree's own modules, not this tree's editable install: its swarm_forage
        # subpackages live in top-level folders (package-dir), which sys.path alone does not
        # reach, so they would resolve to this tree's files.
        tree = Path(sys.argv[1])
        sys.path.insert(0, str(tree))
        setup = tomllib.loads((tree / "pyproject.toml").read_text()).get("tool", {})
        dirs = setup.get("setuptools", {}).get("package-dir", {})

        class OtherTree:
            @staticmethod
            def find_spec(name, path=None, target=None):
                if dirs.get(name, name) == name:
                    return None
                folder = tree / dirs[name]
                return importlib.util.spec_from_file_location(
                    name, folder / "__init__.py", submodule_search_locations=[str(folder)]
                )

        sys.meta_path.insert(0, OtherTree)
    if sys.argv[1] and not (Path(sys.argv[1]) / "swarm_forage").is_dir():
        # the layout before swarm_forage (top-level packages): importing swarm_forage here
        # would find this tree's editable install and compare this tree with itself
        from model.kernel import simulate_set
        from model.scenario import ForagingScenario
    else:
        from swarm_forage.model.kernel import simulate_set
        from swarm_forage.model.scenario import ForagingScenario
    for line in sys.stdin:
        policy, repeats = line.split()
        scenario = ForagingScenario(policy=policy)
        simulate_set(ForagingScenario(policy=policy, runs=1, steps_per_run=10), 0)  # compile
        best, runs = float("inf"), None
        for _ in range(int(repeats)):
            start = time.perf_counter()
            result = simulate_set(scenario, 2013)
            best = min(best, time.perf_counter() - start)
            runs = result.runs
        steps = int(runs["steps"].sum()) * scenario.robots
        digest = runs[["steps", "pucks_home", "collisions"]].to_numpy().sum(axis=0).tolist()
        source = sys.modules[simulate_set.__module__].__file__
        print(json.dumps({"rate": steps / best, "check": digest, "source": source}), flush=True)
    """
)


def worker(tree: Path | None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.Popen(
        [sys.executable, "-c", WORKER, str(tree) if tree else ""],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=tree or ROOT,
        env=env,
    )


def ask(proc: subprocess.Popen, policy: str, repeats: int) -> dict:
    proc.stdin.write(f"{policy} {repeats}\n")
    proc.stdin.flush()
    line = proc.stdout.readline()
    if not line:
        raise SystemExit(f"a worker died measuring {policy}")
    return json.loads(line)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("revision", help="the git revision to compare against, e.g. e862f05")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=2, help="ABAB rounds per policy")
    parser.add_argument("--policies", nargs="+", help="only these (default: the paper's nine)")
    parser.add_argument("--versus", help="measure this revision instead of this tree (bisecting)")
    args = parser.parse_args()
    from swarm_forage.agents.policies import PAPER_POLICIES

    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "before"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), args.revision],
            check=True,
            capture_output=True,
        )
        other = Path(tmp) / "after"
        if args.versus:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(other), args.versus],
                check=True,
                capture_output=True,
            )
        try:
            before, after = worker(tree), worker(other if args.versus else None)
            print(f"kernel robot-steps/s, paper's set, best of {args.repeats} x {args.rounds}")
            label = args.versus or "this tree"
            print(f"| policy | {args.revision} | {label} | change |\n|---|---|---|---|")
            changes = []
            for policy in args.policies or PAPER_POLICIES:
                old, new = [], []
                for _ in range(args.rounds):
                    a = ask(before, policy, args.repeats)
                    b = ask(after, policy, args.repeats)
                    if not Path(a["source"]).resolve().is_relative_to(tree.resolve()):
                        raise SystemExit(f"{args.revision}'s worker ran {a['source']}")
                    if a["check"] != b["check"]:
                        raise SystemExit(f"{policy}: the two trees give different runs")
                    old.append(a["rate"])
                    new.append(b["rate"])
                change = max(new) / max(old) - 1
                changes.append(change)
                print(
                    f"| {policy} | {max(old) / 1e6:.2f} M | {max(new) / 1e6:.2f} M "
                    f"| {change:+.1%} |",
                    flush=True,
                )
            changes.sort()
            print(f"| **median** | | | **{changes[len(changes) // 2]:+.1%}** |")
            for proc in (before, after):
                proc.stdin.close()
                proc.wait()
        finally:
            for folder in (tree, other):
                subprocess.run(
                    ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(folder)],
                    check=False,
                    capture_output=True,
                )


if __name__ == "__main__":
    main()
