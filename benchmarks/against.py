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
    import json, sys, time
    from pathlib import Path
    # The tree's own code, not this tree's editable install (src/, at the end of sys.path): the
    # tree first on sys.path, where its swarm_forage/ links reach its own folders.
    tree = Path(sys.argv[1])
    sys.path.insert(0, str(tree))
    if not (tree / "swarm_forage").is_dir():
        # the layout before swarm_forage (top-level packages)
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


def worker(tree: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.Popen(
        [sys.executable, "-c", WORKER, str(tree)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=tree,
        env=env,
    )


def readable(tree: Path, revision: str) -> None:
    """Refuse a tree whose package the worker cannot import as that tree's own."""
    package = tree / "swarm_forage"
    if package.is_dir() and not (package / "model").is_dir():
        # between the package (package-dir) and its links: only setuptools' finder, installed
        # for one tree at a time, could assemble it
        raise SystemExit(
            f"{revision}: swarm_forage/ there has no links to its folders (revisions before"
            " 45b760b), so its package cannot be imported beside this tree's"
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
            readable(tree, args.revision)
            if args.versus:
                readable(other, args.versus)
            mine = other if args.versus else ROOT
            before, after = worker(tree), worker(mine)
            print(f"kernel robot-steps/s, paper's set, best of {args.repeats} x {args.rounds}")
            label = args.versus or "this tree"
            print(f"| policy | {args.revision} | {label} | change |\n|---|---|---|---|")
            changes = []
            for policy in args.policies or PAPER_POLICIES:
                old, new = [], []
                for _ in range(args.rounds):
                    a = ask(before, policy, args.repeats)
                    b = ask(after, policy, args.repeats)
                    for answer, own, name in ((a, tree, args.revision), (b, mine, label)):
                        if not Path(answer["source"]).resolve().is_relative_to(own.resolve()):
                            raise SystemExit(f"{name}'s worker ran {answer['source']}")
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
