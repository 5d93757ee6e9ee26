"""Where numba's compile time goes: per policy, per engine, and per compiled function.

    python benchmarks/compile_times.py                 # all nine policies, about a minute
    python benchmarks/compile_times.py greedy fifo-list

Each policy compiles in a fresh process, one after another, all sharing a numba cache that is
empty at the start (``NUMBA_CACHE_DIR`` set to a new folder), as on a fresh clone: first the
kernel (one tiny set), then the Mesa model's code (one tiny run). The paper's nine share one
compiled engine, so the first of them pays for all nine and the others load it; with
``--apart`` every policy gets an empty cache of its own. numba reports every compilation as an
event (``numba:compile``); a function's *self* time is its compile time less that of the
functions compiled while typing it (the rules it calls that are not inlined), so the column
sums to the process's total. A benchmark, not a test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict

CHILD = "--child"


def _name(event) -> str:
    """A compiled function's name without the digests ``model.jit`` adds to it."""
    dispatcher = event.data.get("dispatcher")
    name = getattr(getattr(dispatcher, "py_func", None), "__qualname__", "?")
    return name.split("__")[0] + (" (internal)" if "_in__" in name else "")


def _measure(policy: str) -> dict:
    """In this (fresh) process: compile times of ``policy``'s kernel and Mesa code."""
    from numba.core import event

    from swarm_forage.model import ForagingModel
    from swarm_forage.model.kernel import simulate_set
    from swarm_forage.model.scenario import ForagingScenario

    recorder = event.RecordingListener()
    event.register("numba:compile", recorder)
    start = time.perf_counter()
    simulate_set(ForagingScenario(policy=policy, runs=1, steps_per_run=50), 1)
    kernel = time.perf_counter() - start
    ForagingModel(policy=policy, runs=1, steps_per_run=5, rng=1).run_set()
    mesa = time.perf_counter() - start - kernel
    own: dict[str, float] = defaultdict(float)
    stack: list[list] = []  # [name, start, time spent compiling callees]
    for stamp, ev in recorder.buffer:
        if ev.is_start:
            stack.append([_name(ev), stamp, 0.0])
            continue
        name, began, inner = stack.pop()
        own[name] += stamp - began - inner
        if stack:
            stack[-1][2] += stamp - began
    return {"policy": policy, "kernel": kernel, "mesa": mesa, "functions": dict(own)}


def _in_fresh_process(policy: str, cache: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = subprocess.run(
        [sys.executable, __file__, CHILD, policy],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="*")
    parser.add_argument("--top", type=int, default=8, help="functions listed per policy")
    parser.add_argument("--apart", action="store_true", help="an empty cache for every policy")
    parser.add_argument(CHILD, help=argparse.SUPPRESS)  # the measuring process, fresh
    args = parser.parse_args()
    if args.child:
        print(json.dumps(_measure(args.child)))
        return
    from swarm_forage.agents.policies import PAPER_POLICIES

    names = args.policies or list(PAPER_POLICIES)
    print(f"load average {os.getloadavg()[0]:.2f} at start", flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as shared:
        for k, name in enumerate(names):
            cache = os.path.join(shared, str(k) if args.apart else "all")
            rows.append(row := _in_fresh_process(name, cache))
            kernel, mesa = row["kernel"], row["mesa"]
            print(f"{name:22s} kernel {kernel:5.1f} s   Mesa model {mesa:5.1f} s", flush=True)
    print("\n| policy | kernel, cold | Mesa model, cold | largest compiled functions (self s) |")
    print("|---|---|---|---|")
    for row in rows:
        top = sorted(row["functions"].items(), key=lambda kv: -kv[1])[: args.top]
        listed = ", ".join(f"{k} {v:.1f}" for k, v in top)
        print(f"| {row['policy']} | {row['kernel']:.1f} s | {row['mesa']:.1f} s | {listed} |")
    total_k = sum(r["kernel"] for r in rows)
    total_m = sum(r["mesa"] for r in rows)
    print(f"| **all, one after another** | {total_k:.0f} s | {total_m:.0f} s | |")
    print(f"load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
