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
(``tests/test_equivalence.py``, ``tests/test_tiers.py``), so which one ran a set changes its
speed and nothing else.

The background process outlives the command that started it (so that the cache fills). It holds
the lock of each kind it is to compile from the moment it starts (``launch`` takes them and
hands them over) until that kind is compiled, so that no two commands compile one kind. What
it prints goes to ``tiers.log`` in the cache folder (a line for each engine compiled).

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
from typing import IO, Any

from swarm_forage.model.drivers import open_set
from swarm_forage.model.scenario import PARAMETERS, ForagingScenario

try:
    import fcntl
except ImportError:  # no flock (Windows): two commands started together may compile twice
    fcntl = None  # type: ignore[assignment]

LOG = "tiers.log"
LOG_BYTES = 1_000_000  # the log's size at which the next background process starts it afresh
NOW = "--now"  # the background process's flag: compile at the usual priority, not on idle CPU
LOCK = "lock_fd"  # a kind's field in the process's argument: the lock launch took for it
_HANDED: set[tuple] = set()  # kinds this process has started a background compile of already


def one_step(item: str | ForagingScenario) -> ForagingScenario:
    """A set of one step that runs on the code ``item``'s sets run on (a policy's name: its
    default scenario): its policy, and its readings R4-R6, which a kernel engine compiles in
    (``kind_fields``)."""
    scenario = ForagingScenario(policy=item) if isinstance(item, str) else item
    return ForagingScenario(runs=1, steps_per_run=1, **kind_fields(scenario))


def readings_named(scenario: ForagingScenario) -> str:
    """`` (name=value, ...)`` for ``scenario``'s readings R4-R6 off their defaults, else
    nothing."""
    from swarm_forage.model.setup import READING_PARAMETERS

    off = [
        f"{name}={getattr(scenario, name)}"
        for name in READING_PARAMETERS
        if getattr(scenario, name) != PARAMETERS[name].default
    ]
    return f" ({', '.join(off)})" if off else ""


def run_one_step(scenario: ForagingScenario, engine: str) -> None:
    """Run ``scenario`` (a ``one_step``) on ``engine``: compiled, or loaded from numba's cache."""
    for _ in open_set(scenario, 0, engine).chunks():
        pass


def pending(items: Iterable[str | ForagingScenario]) -> list[ForagingScenario]:
    """The items (a policy's name: its default scenario) whose own kernel engine the second tier
    would compile: one set of one step for each paper policy and set of readings among them
    whose engine numba's cache does not hold yet, nor another process is compiling now. None
    unless ``SWARM_FORAGE_ENGINES`` is ``tiered``."""
    claimed = _claim(items)
    for _, lock in claimed:
        lock.close()
    return [tiny for tiny, _ in claimed]


def launch(items: Iterable[str | ForagingScenario], idle: bool = True) -> list[ForagingScenario]:
    """Start one background process that compiles the ``pending`` items' own kernel engines
    into numba's cache, and return those items (nothing started when there are none). It runs
    on idle CPU only (``_idle``; ``idle=False``: at the usual priority), in a process group of
    its own (Ctrl-C here does not reach it), and is not waited for. Where it cannot start,
    nothing is compiled in the background and the kernel keeps running on the shared engine."""
    from swarm_forage.model.jit import lock_dir

    # Each kind's lock is taken here and handed to the process (its open file, inherited), so
    # that from now until the process has compiled that kind no other command starts it again.
    claimed = []
    for tiny, lock in _claim(items):
        if _kind(tiny) in _HANDED:  # started from here already, and not yet in the cache
            lock.close()
        else:
            claimed.append((tiny, lock))
    if not claimed:
        return []
    kinds = [{**kind_fields(tiny), LOCK: lock.fileno()} for tiny, lock in claimed]
    try:
        folder = lock_dir()
        log_file = folder / LOG
        # a line an engine, and a traceback where a compile failed: started afresh past a MB
        keep = not log_file.exists() or log_file.stat().st_size < LOG_BYTES
        with open(log_file, "a" if keep else "w") as log:
            subprocess.Popen(
                [sys.executable, "-m", __name__, json.dumps(kinds), *([] if idle else [NOW])],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                pass_fds=[lock.fileno() for _, lock in claimed],
                # a process group of its own, so that Ctrl-C here does not reach it; not a
                # session, which Linux's autogroups would give a CPU share of its own
                process_group=0,
            )
    except OSError:
        return []
    finally:
        for _, lock in claimed:
            lock.close()  # the process's copy holds it now
    _HANDED.update(_kind(tiny) for tiny, _ in claimed)
    return [tiny for tiny, _ in claimed]


def _claim(items: Iterable[str | ForagingScenario]) -> list[tuple[ForagingScenario, IO[str]]]:
    """The ``pending`` items (one set of one step a kind), each with its lock, taken."""
    from swarm_forage.model.engine import engine_choice, own_kernel_engine, shares_engine
    from swarm_forage.model.jit import on_disk
    from swarm_forage.model.setup import readings

    if engine_choice() != "tiered":
        return []
    kinds: dict[tuple, ForagingScenario] = {}
    for item in items:
        tiny = one_step(item)
        if shares_engine(tiny.policy):  # the paper's nine: a policy of your own has one engine
            kinds.setdefault(_kind(tiny), tiny)
    claimed = []
    for kind, tiny in kinds.items():
        if on_disk(own_kernel_engine(tiny.policy, readings(tiny)).advance) is False:
            lock = _hold(kind)
            if lock is not None:  # nobody compiles it now
                claimed.append((tiny, lock))
    return claimed


def compile_kinds(kinds: list[dict[str, Any]]) -> Iterator[str]:
    """Compile the own kernel engine of each kind (a policy and its readings R4-R6) that numba's
    cache does not hold, one at a time, each under its lock (a kind another process holds is
    left to it); yield a line for the log as each is compiled."""
    from swarm_forage.model.engine import own_kernel_engine
    from swarm_forage.model.jit import on_disk
    from swarm_forage.model.setup import readings

    for fields in kinds:
        fields = dict(fields)
        handed = fields.pop(LOCK, None)  # the lock launch took for it, inherited
        tiny = one_step(ForagingScenario(**fields))
        with _turn(_kind(tiny), handed) as mine:
            if not mine or on_disk(own_kernel_engine(tiny.policy, readings(tiny)).advance):
                continue
            with _engines("per-policy"):  # the kernel's set on the policy's own engine
                run_one_step(tiny, "kernel")
            yield f"compiled the kernel code of policy {tiny.policy}{readings_named(tiny)}"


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


def _hold(kind: tuple) -> IO[str] | None:
    """The lock of ``kind``'s own engine for this rulebook, taken: its open file (closing it,
    and every copy a process inherited, lets go), or None when another process holds it or
    the cache folder cannot be written. Without flock (Windows) the file is opened, unlocked."""
    from swarm_forage.model.jit import SOURCE_DIGEST, lock_dir

    name = hashlib.sha1(repr(kind).encode()).hexdigest()[:12]
    path = Path(lock_dir()) / f"tier-{SOURCE_DIGEST}-{name}.lock"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(path, "a")  # noqa: SIM115 (held open for the lock's lifetime)
    except OSError:
        return None
    try:
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


@contextlib.contextmanager
def _turn(kind: tuple, handed: int | None = None) -> Iterator[bool]:
    """Hold the lock of ``kind``'s own engine while the block runs: True, or False when another
    process holds it. ``handed``: the lock's file descriptor, inherited from ``launch``, held
    already and closed at the end."""
    held = open(handed, "a", closefd=True) if handed is not None else _hold(kind)  # noqa: SIM115
    if held is None:
        yield False
        return
    with held:
        yield True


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
