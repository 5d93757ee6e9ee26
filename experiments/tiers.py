"""The batch kernel's second tier: the paper's policies' own engines, compiled in the background.

The shared engine (``model.engine``) compiles once, in about 25 s, for all nine policies and both
drivers. A policy's own kernel engine (``model.engine.own_kernel_engine``: no Mesa turn in its
loop, the set's readings R4-R6 as constants) runs the kernel about 10% faster in the median,
but costs a compile of its own, about 5 s, for each policy and set of readings: about a minute
for the nine. With ``SWARM_FORAGE_ENGINES=tiered`` (the default) nobody waits for that minute:
``warm_up`` compiles the shared engine where the user waits and hands the own engines to one
background process (``launch``), on idle CPU only, which compiles them into numba's cache and
exits; the kernel runs each set on a policy's own engine once the cache holds it, and on the
shared engine until then (``kernel_engine``). Both give the same results, to the last number
(``tests/test_equivalence.py``), so which one ran a set changes its speed and nothing else.

The background process outlives the command that started it (so that the cache fills), and
takes a lock for each engine it compiles, so that two commands started together compile it
once. What it prints goes to ``tiers.log`` in the cache folder (a line for each engine compiled).

    python -m swarm_forage.experiments.tiers '[{"policy": "greedy", ...}]'   # what launch runs
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from swarm_forage.model.scenario import ForagingScenario

try:
    import fcntl
except ImportError:  # no flock (Windows): two commands started together may compile twice
    fcntl = None  # type: ignore[assignment]

LOG = "tiers.log"
NOW = "--now"  # the background process's flag: compile at the usual priority, not on idle CPU
_HANDED: set[tuple] = set()  # kinds this process has started a background compile of already


def pending(items: Iterable[str | ForagingScenario]) -> list[ForagingScenario]:
    """The items (a policy's name: its default scenario) whose own kernel engine the second tier
    would compile: one set of one step for each paper policy and set of readings among them
    whose engine numba's cache does not hold yet, nor another process is compiling now. None
    unless ``SWARM_FORAGE_ENGINES`` is ``tiered``."""
    from swarm_forage.experiments.protocol import _tiny
    from swarm_forage.model.engine import engine_choice, own_kernel_engine, shares_engine
    from swarm_forage.model.jit import on_disk
    from swarm_forage.model.setup import readings

    if engine_choice() != "tiered":
        return []
    kinds: dict[tuple, ForagingScenario] = {}
    for item in items:
        tiny = _tiny(item)
        if shares_engine(tiny.policy):  # the paper's nine: a policy of your own has one engine
            kinds.setdefault(_kind(tiny), tiny)
    todo = []
    for kind, tiny in kinds.items():
        if on_disk(own_kernel_engine(tiny.policy, readings(tiny)).advance) is False:
            with _turn(kind) as mine:
                if mine:
                    todo.append(tiny)
    return todo


def launch(items: Iterable[str | ForagingScenario], idle: bool = True) -> list[ForagingScenario]:
    """Start one background process that compiles the ``pending`` items' own kernel engines
    into numba's cache, and return those items (nothing started when there are none). It runs
    on idle CPU only (``_idle``; ``idle=False``: at the usual priority), in a process group of
    its own (Ctrl-C here does not reach it), and is not waited for. Where it cannot start,
    nothing is compiled in the background and the kernel keeps running on the shared engine."""
    from swarm_forage.model.jit import lock_dir

    todo = [t for t in pending(items) if _kind(t) not in _HANDED]
    if not todo:
        return []
    _HANDED.update(_kind(t) for t in todo)
    kinds = [kind_fields(t) for t in todo]
    try:
        folder = lock_dir()
        folder.mkdir(parents=True, exist_ok=True)
        with open(folder / LOG, "a") as log:
            subprocess.Popen(
                [sys.executable, "-m", __name__, json.dumps(kinds), *([] if idle else [NOW])],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                # a process group of its own, so that Ctrl-C here does not reach it; not a
                # session, which Linux's autogroups would give a CPU share of its own
                process_group=0,
            )
    except OSError:
        return []
    return todo


def compile_kinds(kinds: list[dict[str, Any]]) -> Iterator[str]:
    """Compile the own kernel engine of each kind (a policy and its readings R4-R6) that numba's
    cache does not hold, one at a time, each under its lock (a kind another process holds is
    left to it); yield a line for the log as each is compiled."""
    from swarm_forage.experiments.protocol import _readings_named, _tiny_set
    from swarm_forage.model.engine import own_kernel_engine
    from swarm_forage.model.jit import on_disk
    from swarm_forage.model.setup import readings

    for fields in kinds:
        tiny = ForagingScenario(runs=1, steps_per_run=1, **fields)
        with _turn(_kind(tiny)) as mine:
            if not mine or on_disk(own_kernel_engine(tiny.policy, readings(tiny)).advance):
                continue
            with _engines("per-policy"):  # the kernel's set on the policy's own engine
                _tiny_set(tiny, "kernel")
            yield f"compiled the kernel code of policy {tiny.policy}{_readings_named(tiny)}"


@contextlib.contextmanager
def _engines(choice: str) -> Iterator[None]:
    """``SWARM_FORAGE_ENGINES`` set to ``choice`` while the block runs."""
    before = os.environ.get("SWARM_FORAGE_ENGINES")
    os.environ["SWARM_FORAGE_ENGINES"] = choice
    try:
        yield
    finally:
        if before is None:
            del os.environ["SWARM_FORAGE_ENGINES"]
        else:
            os.environ["SWARM_FORAGE_ENGINES"] = before


def kind_fields(scenario: ForagingScenario) -> dict[str, Any]:
    """What an own kernel engine is compiled for: ``scenario``'s policy and readings R4-R6, as
    ``compile_kinds`` takes them."""
    from swarm_forage.model.setup import READING_PARAMETERS

    return {"policy": scenario.policy, **{n: getattr(scenario, n) for n in READING_PARAMETERS}}


def _kind(tiny: ForagingScenario) -> tuple:
    return tuple(kind_fields(tiny).values())


@contextlib.contextmanager
def _turn(kind: tuple) -> Iterator[bool]:
    """Hold the lock of ``kind``'s own engine for this rulebook while the block runs: True, or
    False when another process holds it (or where nothing can be locked but in this process)."""
    from swarm_forage.model.jit import SOURCE_DIGEST, lock_dir

    if fcntl is None:
        yield True
        return
    name = hashlib.sha1(repr(kind).encode()).hexdigest()[:12]
    path = Path(lock_dir()) / f"tier-{SOURCE_DIGEST}-{name}.lock"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(path, "a")  # noqa: SIM115 (held open for the lock's lifetime)
    except OSError:
        yield False  # a cache that cannot be written cannot be filled in the background
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _idle() -> None:
    """Run on what the user's own work leaves idle: this is for later runs. Linux's idle
    class where there is one (it runs only on a CPU nothing else wants), else the lowest
    priority."""
    with contextlib.suppress(OSError, AttributeError):
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return
    with contextlib.suppress(OSError, AttributeError):  # AttributeError: no os.nice (Windows)
        os.nice(19)


def main(argv: list[str]) -> int:
    if hasattr(signal, "SIGHUP"):  # the terminal that started it closing: it finishes anyway
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    if NOW not in argv[1:]:
        _idle()
    for line in compile_kinds(json.loads(argv[0])):
        print(time.strftime("%Y-%m-%d %H:%M:%S"), line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
