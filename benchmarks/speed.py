"""Speed of the two drivers, side by side, on the same scenarios and seeds.

    python benchmarks/speed.py            # everything (about 3 minutes on 2 cores)
    python benchmarks/speed.py --quick    # shorter runs, no full protocol

Reports robot-steps per second of the Mesa driver and of the compiled kernel per policy and
their ratio; the full ``forage reproduce`` protocol's wall time and peak memory; and the
kernel's cost per robot-step from 3 to 1,000 robots at constant density. A benchmark, not a
test: it asserts nothing.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.experiments import tiers
from swarm_forage.experiments.protocol import warm_up
from swarm_forage.model import ForagingModel
from swarm_forage.model.arena import Arena
from swarm_forage.model.declarations import DEFAULT_ROOT_SEED
from swarm_forage.model.engine import engine, engine_choice, kernel_engine
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.layout import register_arena
from swarm_forage.model.scenario import ForagingScenario
from swarm_forage.model.setup import readings

ROOT = Path(__file__).resolve().parent.parent


def robot_steps(frame, robots: int) -> int:
    return int(frame["steps"].sum()) * robots


def kernel_rate(scenario: ForagingScenario, seed: int, repeats: int = 3):
    """Best-of-``repeats`` robot-steps per second of the kernel on one set, and its runs."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        result = simulate_set(scenario, seed)
        best = min(best, time.perf_counter() - start)
    return robot_steps(result.runs, scenario.robots) / best, result.runs


def drivers(runs: int, steps: int, seed: int = DEFAULT_ROOT_SEED) -> list[dict]:
    """Mesa driver vs kernel per policy on the default scenario, identical sets; and the kernel
    alone on the paper's set (40 runs of up to 30,000 steps)."""
    rows = []
    for policy in PAPER_POLICIES:
        scenario = ForagingScenario(policy=policy, runs=runs, steps_per_run=steps)
        warm_up([policy])
        ForagingModel(policy=policy, runs=1, steps_per_run=5, rng=seed).run_set()
        model = ForagingModel(scenario=ForagingScenario(rng=seed, **scenario.params()))
        start = time.perf_counter()
        mesa_runs = model.run_set()
        mesa = robot_steps(mesa_runs, scenario.robots) / (time.perf_counter() - start)
        kernel, kernel_runs = kernel_rate(scenario, seed)
        if not kernel_runs.equals(mesa_runs):  # the same work, or the comparison means nothing
            raise SystemExit(f"{policy}: the drivers disagree")
        paper, _ = kernel_rate(ForagingScenario(policy=policy), seed, repeats=1)
        rows.append({"policy": policy, "mesa": mesa, "kernel": kernel, "paper_set": paper})
        print(
            f"| {policy} | {mesa / 1e3:.1f} k | {kernel / 1e6:.2f} M | x{kernel / mesa:.0f} "
            f"| {paper / 1e6:.2f} M |",
            flush=True,
        )
    return rows


def tree_rss(pid: int) -> int:
    """Resident memory of a process and all its descendants, in bytes."""
    total = 0
    pids = [pid]
    while pids:
        p = pids.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
            with open(f"/proc/{p}/task/{p}/children") as f:
                pids += [int(c) for c in f.read().split()]
        except (FileNotFoundError, ProcessLookupError):
            continue
    return total


def protocol() -> dict:
    """Wall time and peak memory of ``forage reproduce`` (defaults), compile excluded."""
    forage = [sys.executable, "-m", "swarm_forage.cli", "reproduce"]
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [
                *forage,
                "--sets",
                "1",
                "--runs",
                "1",
                "--steps",
                "10",
                "--workers",
                "2",
                "--out",
                f"{tmp}/warm",
            ],
            check=True,
            capture_output=True,
        )
        start = time.perf_counter()
        proc = subprocess.Popen(
            [*forage, "--out", f"{tmp}/full"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        peak = 0
        while proc.poll() is None:
            peak = max(peak, tree_rss(proc.pid))
            time.sleep(0.05)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise SystemExit(f"forage reproduce failed with exit code {proc.returncode}")
        import pandas as pd

        runs = pd.read_csv(f"{tmp}/full/runs.csv")
        steps = int(runs["steps"].sum()) * int(runs["robots"].iloc[0])
    return {"wall_s": wall, "peak_mib": peak / 2**20, "robot_steps": steps}


def scaling(density: float = 0.1, budget: int = 6_000_000) -> list[dict]:
    """Kernel ns per robot-step, 3 to 1,000 robots spread at a constant density."""
    rows = []
    for n in (3, 10, 30, 100, 300, 1000):
        width = round(math.sqrt(n / density))
        height = round(n / density / width)
        pucks = max(2, n // 2)
        name = f"bench-{n}"
        register_arena(
            name,
            Arena.open_field(width, height, home=max(1, width // 10), pucks=pucks, spread_starts=n),
        )
        steps = 4000
        runs = max(1, budget // (n * steps))
        scenario = ForagingScenario(
            policy="fifo-list", map=name, robots=n, pucks=pucks, runs=runs, steps_per_run=steps
        )
        simulate_set(ForagingScenario(**{**scenario.params(), "runs": 1}), 0)
        start = time.perf_counter()
        result = simulate_set(scenario, 1)
        ns = (time.perf_counter() - start) / robot_steps(result.runs, n) * 1e9
        rows.append({"robots": n, "arena": f"{width}x{height}", "ns": ns})
        print(f"  {n:5d} robots on {width}x{height}: {ns:6.1f} ns per robot-step", flush=True)
    return rows


def kernel_ran() -> str:
    """Which engines the kernel runs the nine on here (``SWARM_FORAGE_ENGINES``)."""
    default = ForagingScenario()
    own = {kernel_engine(p, readings(default)) is not engine(p) for p in PAPER_POLICIES}
    return {
        frozenset({True}): "each policy's own engine",
        frozenset({False}): "the shared engine",
    }.get(frozenset(own), "the shared engine for some policies, their own for others")


def thousand_robots() -> float:
    """1,000 robots, 100 x 100 cells, 500 pucks, starting at home and around it."""
    register_arena("bench-1000", Arena.open_field(100, 100, home=10, pucks=500))
    scenario = ForagingScenario(
        policy="fifo-list", map="bench-1000", robots=1000, pucks=500, runs=1, steps_per_run=5000
    )
    simulate_set(ForagingScenario(**{**scenario.params(), "steps_per_run": 5}), 0)
    start = time.perf_counter()
    result = simulate_set(scenario, 1)
    rate = robot_steps(result.runs, 1000) / (time.perf_counter() - start)
    print(
        f"  {rate / 1e6:.2f} M robot-steps/s, {int(result.runs['pucks_home'].iloc[0])} of "
        f"500 pucks home in 5,000 steps",
        flush=True,
    )
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, no full protocol")
    args = parser.parse_args()
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}"
    )
    if engine_choice() == "tiered":  # the kernel's rows on the engines it runs once warm
        print("SWARM_FORAGE_ENGINES=tiered: the policies' own kernel engines, compiled first")
        kinds = [tiers.kind_fields(ForagingScenario(policy=p)) for p in PAPER_POLICIES]
        for line in tiers.compile_kinds(kinds):
            print(f"  {line}", flush=True)
    print(f"the kernel runs {kernel_ran()}")
    runs, steps = (2, 3000) if args.quick else (5, 30_000)
    print("Robot-steps per second on one core, default scenario, seed 2013: the Mesa driver")
    print(f"and the kernel on the same set ({runs} runs x up to {steps} steps); the kernel alone")
    print("on the paper's set (40 runs x up to 30,000 steps).\n")
    print("| policy | Mesa driver | kernel | ratio | kernel, paper's set |")
    print("|---|---|---|---|---|")
    rows = drivers(runs=runs, steps=steps)
    median = {k: float(np.median([r[k] for r in rows])) for k in ("mesa", "kernel", "paper_set")}
    ratio = float(np.median([r["kernel"] / r["mesa"] for r in rows]))
    print(
        f"| median | {median['mesa'] / 1e3:.1f} k | {median['kernel'] / 1e6:.2f} M "
        f"| x{ratio:.0f} | {median['paper_set'] / 1e6:.2f} M |\n"
    )
    print("Scaling at constant density (10% of cells hold a robot), fifo-list:")
    scale = scaling(budget=1_500_000 if args.quick else 6_000_000)
    print(f"  1,000 robots cost x{scale[-1]['ns'] / scale[0]['ns']:.2f} of 3 robots per step")
    print("1,000 robots on 100 x 100 with 500 pucks:")
    thousand_robots()
    if not args.quick:
        print("Full protocol (forage reproduce defaults: 9 x 10 x 40 x 30,000), 2 workers:")
        result = protocol()
        print(
            f"  {result['wall_s']:.1f} s wall, peak {result['peak_mib']:.0f} MiB (all "
            f"processes), {result['robot_steps'] / 1e6:.0f} M robot-steps"
        )


if __name__ == "__main__":
    main()
