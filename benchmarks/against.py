"""Compile time, kernel and Mesa driver speed of this tree beside another revision's, interleaved.

    python benchmarks/against.py e862f05            # or: make bench AGAINST=e862f05

The other revision is checked out into a temporary git worktree. One worker process per tree,
each with an empty numba cache of its own, is asked in turn (ABAB...) for: each policy's cold
compile (its kernel and the Mesa model's rules, first use); the kernel's robot-steps per second
on the paper's set (40 runs x up to 30,000 steps, default scenario, seed 2013); and the Mesa
driver's, DataCollector on (2 runs x up to 3,000 steps), best of ``--repeats``, so that both
see the same machine load. The speeds are asked of ``--processes`` fresh pairs of workers (the
caches warm by then) and each tree's is the median of its workers' bests. Both trees' workers
run on one CPU (``--cpu``, where the OS can pin them): on this virtual machine one vCPU can
run a third slower than the other for a while (the host's other tenants), and an unpinned
worker that stays on the slow one would count that against its tree. The two trees must
give the same runs, or the comparison means nothing. In a tree with a second tier
(``SWARM_FORAGE_ENGINES=tiered``, ``experiments/tiers.py``) its worker then compiles the
policies' own kernel engines, which ``forage`` compiles in the background, and times them,
so that the kernel's speeds are those of the engines it runs once warm (each kernel table
names them). A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from worktrees import checked_out

ROOT = Path(__file__).resolve().parent.parent
SPEEDS = {  # what the workers time: title, unit, its scale
    "kernel": ("kernel robot-steps/s, paper's set", "M", 1e6),
    "mesa": ("Mesa driver robot-steps/s, DataCollector on, 2 x 3000", "k", 1e3),
}

WORKER = textwrap.dedent(
    """
    import json, os, sys, time
    from pathlib import Path
    if sys.argv[2] != "any" and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {int(sys.argv[2])})  # both trees' workers on the same CPU
    # The tree's own code, not this tree's editable install (src/, at the end of sys.path): the
    # tree first on sys.path, where its swarm_forage/ links reach its own folders.
    tree = Path(sys.argv[1])
    sys.path.insert(0, str(tree))
    if not (tree / "swarm_forage").is_dir():
        # the layout before swarm_forage (top-level packages)
        from model.kernel import simulate_set
        from model.model import ForagingModel
        from model.scenario import ForagingScenario
    else:
        from swarm_forage.model.kernel import simulate_set
        from swarm_forage.model.model import ForagingModel
        from swarm_forage.model.scenario import ForagingScenario
    source = sys.modules[simulate_set.__module__].__file__
    for line in sys.stdin:
        what, policy, repeats = line.split()
        tiny = ForagingScenario(policy=policy, runs=1, steps_per_run=10)
        if what == "compile":  # the first use in this process, its cache folder empty
            start = time.perf_counter()
            simulate_set(tiny, 0)
            ForagingModel(scenario=tiny).run_set()
            answer = {"seconds": time.perf_counter() - start, "check": [], "source": source}
        elif what == "tier":  # what forage compiles in the background after the first use
            try:
                from swarm_forage.experiments import tiers
            except ImportError:  # a tree without a second tier
                answer = {"seconds": None, "check": [], "source": source}
            else:
                start = time.perf_counter()
                list(tiers.compile_kinds([tiers.kind_fields(tiny)]))
                answer = {"seconds": time.perf_counter() - start, "check": [], "source": source}
        else:
            simulate_set(tiny, 0)
            best, runs = float("inf"), None
            for _ in range(int(repeats)):
                start = time.perf_counter()
                if what == "kernel":  # the paper's set
                    scenario = ForagingScenario(policy=policy)
                    runs = simulate_set(scenario, 2013).runs
                else:  # the Mesa model, DataCollector on, a shorter set
                    scenario = ForagingScenario(policy=policy, runs=2, steps_per_run=3000, rng=2013)
                    runs = ForagingModel(scenario=scenario).run_set()
                best = min(best, time.perf_counter() - start)
            steps = int(runs["steps"].sum()) * scenario.robots
            check = runs[["steps", "pucks_home", "collisions"]].to_numpy().sum(axis=0).tolist()
            answer = {"rate": steps / best, "check": check, "source": source}
            if what == "kernel":  # which engine the kernel ran (SWARM_FORAGE_ENGINES)
                try:
                    from swarm_forage.model.engine import engine, kernel_engine
                    from swarm_forage.model.setup import readings
                except ImportError:
                    pass
                else:
                    shared = kernel_engine(policy, readings(scenario)) is engine(policy)
                    answer["ran"] = "the shared engine" if shared else "the policy's own engine"
        print(json.dumps(answer), flush=True)
    """
)


def worker(tree: Path, cache: Path, cpu: str) -> subprocess.Popen:
    # an empty numba cache of its own: the first use of each policy is a cold compile
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.Popen(
        [sys.executable, "-c", WORKER, str(tree), cpu],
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


def ask(proc: subprocess.Popen, what: str, policy: str, repeats: int = 1) -> dict:
    proc.stdin.write(f"{what} {policy} {repeats}\n")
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
    parser.add_argument(
        "--processes", type=int, default=3, help="fresh workers a tree for the speeds"
    )
    parser.add_argument("--policies", nargs="+", help="only these (default: the paper's nine)")
    parser.add_argument("--versus", help="measure this revision instead of this tree (bisecting)")
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    parser.add_argument(
        "--cpu",
        default=str(allowed[0]) if allowed else "any",
        choices=[*map(str, allowed), "any"],
        help="the CPU both trees' workers run on (default: the first this process may use;"
        " 'any': not pinned)",
    )
    args = parser.parse_args()
    from swarm_forage.agents.policies import PAPER_POLICIES

    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        tree = stack.enter_context(checked_out(args.revision, Path(tmp) / "before"))
        other = Path(tmp) / "after"
        if args.versus:
            stack.enter_context(checked_out(args.versus, other))
        readable(tree, args.revision)
        if args.versus:
            readable(other, args.versus)
        mine = other if args.versus else ROOT
        caches = Path(tmp) / "cache-before", Path(tmp) / "cache-after"

        def workers() -> tuple[subprocess.Popen, subprocess.Popen]:
            """A fresh worker for each tree, both on ``--cpu``, each on its own cache."""
            return worker(tree, caches[0], args.cpu), worker(mine, caches[1], args.cpu)

        before, after = workers()
        label = args.versus or "this tree"
        policies = args.policies or PAPER_POLICIES

        ran: dict[str, set] = {}  # which engines this tree's kernel ran (the "ran" answers)

        def measured(what: str, policy: str) -> tuple[list[float], list[float]]:
            old, new = [], []
            for _ in range(1 if what == "compile" else args.rounds):
                a = ask(before, what, policy, args.repeats)
                b = ask(after, what, policy, args.repeats)
                for answer, own, name in ((a, tree, args.revision), (b, mine, label)):
                    if not Path(answer["source"]).resolve().is_relative_to(own.resolve()):
                        raise SystemExit(f"{name}'s worker ran {answer['source']}")
                if a["check"] != b["check"]:
                    raise SystemExit(f"{policy}: the two trees give different runs")
                key = "seconds" if what == "compile" else "rate"
                old.append(a[key])
                new.append(b[key])
                ran.setdefault(what, set()).add(b.get("ran"))
            return old, new

        print("cold compile (kernel and Mesa model, empty numba cache), in policy order")
        print(f"| policy | {args.revision} | {label} |\n|---|---|---|")
        totals = [0.0, 0.0]
        for policy in policies:
            (old,), (new,) = measured("compile", policy)
            totals = [totals[0] + old, totals[1] + new]
            print(f"| {policy} | {old:.1f} s | {new:.1f} s |", flush=True)
        print(f"| **all** | **{totals[0]:.0f} s** | **{totals[1]:.0f} s** |\n")
        # SWARM_FORAGE_ENGINES=tiered: the policies' own kernel engines, which forage compiles
        # in the background after the first use, compiled here in the worker and timed
        seconds = [ask(after, "tier", policy)["seconds"] for policy in policies]
        if None not in seconds:
            print(f"{label}: the own kernel engines' compile (second tier, in the background)")
            print("| policy | seconds |\n|---|---|")
            for policy, took in zip(policies, seconds, strict=True):
                print(f"| {policy} | {took:.1f} s |")
            print(f"| **all** | **{sum(seconds):.0f} s** |\n", flush=True)
        # The speed of one process varies by up to a third from process to process (the
        # host's load on this machine's vCPUs, for seconds at a time), more than most
        # changes: each tree's speed is the median over --processes fresh workers of each
        # worker's best.
        speeds = {key: ([], []) for key in itertools.product(SPEEDS, policies)}
        for k in range(args.processes):
            if k:
                for proc in (before, after):
                    proc.stdin.close()
                    proc.wait()
                before, after = workers()
            for what, policy in speeds:
                old, new = measured(what, policy)
                speeds[what, policy][0].append(max(old))
                speeds[what, policy][1].append(max(new))
        for what, (title, unit, scale) in SPEEDS.items():
            print(
                f"{title}, best of {args.repeats} x {args.rounds} in each of "
                f"{args.processes} processes a tree, their median; interleaved"
            )
            print(f"| policy | {args.revision} | {label} | change |\n|---|---|---|---|")
            changes = []
            for policy in policies:
                old, new = (statistics.median(v) for v in speeds[what, policy])
                changes.append(new / old - 1)
                print(
                    f"| {policy} | {old / scale:.2f} {unit} | {new / scale:.2f} {unit} "
                    f"| {changes[-1]:+.1%} |",
                    flush=True,
                )
            print(f"| **median** | | | **{statistics.median(changes):+.1%}** |")
            engines = sorted(e for e in ran.get(what, ()) if e)
            print(f"{label} ran {' and '.join(engines)}\n" if engines else "")
        for proc in (before, after):
            proc.stdin.close()
            proc.wait()


if __name__ == "__main__":
    main()
