"""Compiling the rulebook with numba, cached on disk and never stale.

Every rule is compiled once and the compiled code is what *both* drivers run: the Mesa model calls
the compiled rules one robot at a time, the batch kernel calls them in a loop. numba's on-disk
cache checks only the file a function lives in, so a cached caller could keep running an old
version of a rule edited in another file. We therefore name every cached function after a digest
of the whole rulebook's source: change any rule and every cached entry is rebuilt.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import re
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

_ROOT = Path(__file__).resolve().parent.parent
_RULEBOOK = [*sorted((_ROOT / "model").glob("*.py")), *sorted((_ROOT / "agents").rglob("*.py"))]


def _digest_files(paths: list[Path]) -> str:
    h = hashlib.sha1()
    for path in paths:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]


SOURCE_DIGEST = _digest_files(_RULEBOOK)


def _prune_stale_cache() -> None:
    """Drop cached compilations of older versions of the rulebook (their names hold a digest)."""
    for folder in {p.parent / "__pycache__" for p in _RULEBOOK}:
        for entry in folder.glob("*__*.nb[ci]"):
            digests = re.findall(r"__([0-9a-f]{12})-", entry.name)
            if digests and digests[-1] != SOURCE_DIGEST:
                entry.unlink(missing_ok=True)


with contextlib.suppress(OSError):  # a read-only install caches elsewhere: nothing to tidy
    _prune_stale_cache()


def _source_file(fn: Callable) -> Path | None:
    target = getattr(fn, "py_func", fn)
    try:
        return Path(inspect.getfile(target)).resolve()
    except (TypeError, OSError):
        return None


def _copy(fn: Callable, qualname: str, namespace: dict[str, Any]) -> types.FunctionType:
    copy = types.FunctionType(fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = qualname
    copy.__doc__ = fn.__doc__
    copy.__module__ = fn.__module__
    return copy


# Rules never allocate: callers hand them every array they use. They can then run without
# numba's reference counting (``_nrt=False``), which would otherwise cost atomic operations on
# every call with an array, and LLVM inlines them into the step loop.
_OPTIONS = {"nogil": True, "_nrt": False}


def rule(fn: Callable) -> numba.core.dispatcher.Dispatcher:
    """Compile one rule (a function of numpy arrays and scalars), cached under the digest."""
    qualname = f"{fn.__qualname__}__{SOURCE_DIGEST}"
    return numba.njit(cache=True, **_OPTIONS)(_copy(fn, qualname, fn.__globals__))


def specialise(
    fn: Callable, tag: str, inline: bool = False, **globals_: Any
) -> numba.core.dispatcher.Dispatcher:
    """Compile ``fn`` with some of its global names bound to other compiled functions.

    This is how one driver body serves every policy: ``specialise(robot_step, "greedy",
    policy_choose=Greedy.choose, ...)``. The cache name carries the digest of the rulebook and of
    every file the substituted functions come from, so a user's own policy, edited, recompiles.
    ``inline`` inlines the body into compiled callers at numba's level (the step rule: too big
    for LLVM's inliner, and its dozen array arguments would otherwise be passed on every call).
    """
    files = sorted({p for g in globals_.values() if (p := _source_file(g)) is not None})
    extra = [p for p in files if p not in _RULEBOOK]
    digest = SOURCE_DIGEST if not extra else _digest_files([*_RULEBOOK, *extra])
    safe_tag = "".join(c if c.isalnum() else "_" for c in tag)
    qualname = f"{fn.__name__}__{safe_tag}__{digest}"
    cacheable = all(_source_file(g) is not None for g in globals_.values())
    namespace = {**fn.__globals__, **globals_}
    options = {**_OPTIONS, "inline": "always"} if inline else _OPTIONS
    return numba.njit(cache=cacheable, **options)(_copy(fn, qualname, namespace))


@intrinsic
def prefetch(typingctx, array, index):
    """``prefetch(array, i)``: hint the CPU to fetch ``array.flat[i]`` (a C-contiguous array)
    into its caches (LLVM's ``llvm.prefetch``: read, high locality). No effect on results."""

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        address = builder.bitcast(builder.gep(data, [args[1]]), ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        kind = ir.FunctionType(ir.VoidType(), [address.type, i32, i32, i32])
        function = cgutils.get_or_insert_function(builder.module, kind, "llvm.prefetch.p0")
        builder.call(function, [address, i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return numba.types.void(array, index), codegen
