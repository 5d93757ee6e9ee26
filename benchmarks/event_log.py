"""What the event log costs: the kernel with the log on beside the log off, interleaved.

    python benchmarks/event_log.py [--repeats 3] [--rounds 2] [--quick]

Per policy, on the paper's set (40 runs x up to 30,000 steps, default scenario, seed 2013): the
kernel's robot-steps a second with ``events=False`` and with ``events=True`` (the log written,
emptied into tables between chunks), asked in turn (ABAB...) so that both see the same machine
load; best of ``--repeats``. Both must give the same runs. The log off against a revision that
had no log at all is ``benchmarks/against.py e862f05``. A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import time

from swarm_forage.agents.policies import PAPER_POLICIES
from swarm_forage.model.kernel import simulate_set
from swarm_forage.model.scenario import ForagingScenario


def best_rate(scenario: ForagingScenario, events: bool, repeats: int) -> tuple[float, object, int]:
    best, result = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        result = simulate_set(scenario, 2013, events=events)
        best = min(best, time.perf_counter() - start)
    steps = int(result.runs["steps"].sum()) * scenario.robots
    return steps / best, result.runs, len(result.events)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=2, help="ABAB rounds per policy")
    parser.add_argument("--quick", action="store_true", help="5 runs a set instead of 40")
    args = parser.parse_args()
    runs = 5 if args.quick else 40
    print(f"kernel robot-steps/s, {runs} runs x up to 30,000 steps, best of {args.repeats}")
    print("| policy | log off | log on | change | events a set |\n|---|---|---|---|---|")
    changes = []
    for policy in PAPER_POLICIES:
        scenario = ForagingScenario(policy=policy, runs=runs)
        simulate_set(ForagingScenario(policy=policy, runs=1, steps_per_run=10), 0, events=True)
        off, on, count = [], [], 0
        for _ in range(args.rounds):
            a, runs_off, _ = best_rate(scenario, False, args.repeats)
            b, runs_on, count = best_rate(scenario, True, args.repeats)
            if not runs_off.equals(runs_on):
                raise SystemExit(f"{policy}: the event log changed the runs")
            off.append(a)
            on.append(b)
        change = max(on) / max(off) - 1
        changes.append(change)
        print(
            f"| {policy} | {max(off) / 1e6:.2f} M | {max(on) / 1e6:.2f} M | {change:+.1%} "
            f"| {count:,} |",
            flush=True,
        )
    changes.sort()
    print(f"| **median** | | | **{changes[len(changes) // 2]:+.1%}** | |")


if __name__ == "__main__":
    main()
