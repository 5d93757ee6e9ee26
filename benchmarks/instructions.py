"""Instructions per robot-step of the compiled kernel, counted by valgrind's callgrind.

    python benchmarks/instructions.py                                # this tree, the paper's nine
    python benchmarks/instructions.py --against 45b760b --policies random greedy

The kernel's speed varies by up to a third from one process to the next on this machine, more
than most changes to it; the number of instructions it executes does not vary at all. For each
policy a worker compiles the engine (outside valgrind, into a numba cache of the tree's own),
then runs under callgrind with instrumentation off until its set starts, so that only the set
is counted: 5 runs of the default scenario, seed 2013. The count is split into the compiled
code (the engine's memory mapping) and numpy's bit generator (PCG64, called for every draw).
The other revision (``--against``) is checked out into a temporary git worktree; both trees
must give the same runs. About 100 s a policy and tree (valgrind's start-up, mostly). Needs
valgrind (``apt-get install valgrind``). A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from worktrees import checked_out

ROOT = Path(__file__).resolve().parent.parent

WORKER = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    tree, policy, mode = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    sys.path.insert(0, str(tree))  # the tree's own package, as in benchmarks/against.py
    from swarm_forage.model.kernel import KernelSet, simulate_set
    from swarm_forage.model.scenario import ForagingScenario
    tiny = ForagingScenario(policy=policy, runs=1, steps_per_run=10)
    simulate_set(tiny, 0)
    if mode == "compile":
        sys.exit(0)
    # the engine the kernel ran (SWARM_FORAGE_ENGINES=per-policy: the kernel's own)
    (compiled,) = KernelSet(tiny, 0).engine.advance.overloads.values()
    start = compiled.library.get_pointer_to_function(compiled.fndesc.llvm_func_name)
    for line in open("/proc/self/maps"):
        low, high = (int(v, 16) for v in line.split()[0].split("-"))
        if low <= start < high:
            break
    else:
        sys.exit("the compiled engine is in no mapping of /proc/self/maps")
    scenario = ForagingScenario(policy=policy, runs=5)
    print(json.dumps({"low": low, "high": high}), flush=True)
    sys.stdin.readline()  # instrumentation is on
    runs = simulate_set(scenario, 2013).runs
    check = runs[["steps", "pucks_home", "collisions"]].to_numpy().sum(axis=0).tolist()
    print(json.dumps({"robot_steps": int(runs["steps"].sum()) * scenario.robots, "check": check}))
    sys.stdout.flush()
    sys.stdin.readline()  # instrumentation is off
    """
)

_POSITION = re.compile(r"^(0x[0-9a-f]+|[+-]\d+|\*)$")


def counted(profile: Path, low: int, high: int) -> tuple[int, int]:
    """Instructions a callgrind profile (``--dump-instr=yes``) counts at addresses in
    [low, high), and in functions named after numpy's PCG64."""
    names: dict[str, str] = {}
    function, address, in_call = "", 0, False
    compiled = bit_generator = 0
    for line in profile.read_text().splitlines():
        if line.startswith(("fn=", "cfn=")):
            key, _, name = line.split("=", 1)[1].partition(" ")
            names[key] = name or names.get(key, "")
            if line.startswith("fn="):
                function = names[key]
            continue
        if line.startswith("calls="):
            in_call = True  # the next cost line is the call's inclusive cost: not this code's
            continue
        parts = line.split()
        if len(parts) < 3 or not _POSITION.match(parts[0]):
            continue
        where = parts[0]
        if where.startswith("0x"):
            address = int(where, 16)
        elif where != "*":
            address += int(where)
        if in_call:
            in_call = False
            continue
        cost = int(parts[2])
        if low <= address < high:
            compiled += cost
        elif "pcg64" in function:
            bit_generator += cost
    return compiled, bit_generator


def count(tree: Path, policy: str, cache: Path, out: Path) -> dict:
    """Instructions per robot-step of ``policy``'s set in ``tree``."""
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_CACHE_DIR": str(cache)}
    command = [sys.executable, "-c", WORKER, str(tree), policy]
    subprocess.run([*command, "compile"], check=True, cwd=tree, env=env)
    profile = out / f"callgrind.{policy}.{tree.name}"
    valgrind = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--dump-instr=yes"]
    proc = subprocess.Popen(
        [*valgrind, f"--callgrind-out-file={profile}", *command, "count"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=tree,
        env=env,
    )
    line = proc.stdout.readline()
    if not line:
        raise SystemExit(f"{policy}: the worker under valgrind died ({tree})")
    where = json.loads(line)

    def instrument(state: str) -> None:
        subprocess.run(["callgrind_control", "-i", state, str(proc.pid)], capture_output=True)
        proc.stdin.write("\n")
        proc.stdin.flush()

    instrument("on")
    answer = json.loads(proc.stdout.readline())
    instrument("off")
    proc.wait()
    compiled, bit_generator = counted(profile, where["low"], where["high"])
    steps = answer["robot_steps"]
    return {"compiled": compiled / steps, "bits": bit_generator / steps, "check": answer["check"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", help="a git revision to count beside this tree")
    parser.add_argument("--policies", nargs="+", help="only these (default: the paper's nine)")
    args = parser.parse_args()
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        raise SystemExit("benchmarks/instructions.py needs valgrind: apt-get install valgrind")
    from swarm_forage.agents.policies import PAPER_POLICIES

    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        trees = [("this tree", ROOT)]
        if args.against:
            other = stack.enter_context(checked_out(args.against, Path(tmp) / "before"))
            trees.insert(0, (args.against, other))
        print("instructions per robot-step: compiled code + numpy's bit generator")
        print("| policy | " + " | ".join(name for name, _ in trees) + " |")
        print("|---|" + "---|" * len(trees))
        for policy in args.policies or PAPER_POLICIES:
            results = [
                count(tree, policy, Path(tmp) / f"cache-{k}", Path(tmp))
                for k, (_, tree) in enumerate(trees)
            ]
            if any(r["check"] != results[0]["check"] for r in results):
                raise SystemExit(f"{policy}: the trees give different runs")
            cells = [f"{r['compiled']:.0f} + {r['bits']:.0f}" for r in results]
            print(f"| {policy} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
