"""Compiling the rulebook with numba, cached on disk and never stale.

Every rule is compiled once and the compiled code is what *both* drivers run: the Mesa model calls
the compiled rules one robot at a time, the batch kernel calls them in a loop. numba's on-disk
cache checks only the file a function lives in, so a cached caller could keep running an old
version of a rule edited in another file. We therefore name every cached function after a digest
of the compiled sources (``COMPILED``: the rulebook, the records, the metrics, the engine, the
kernel and the policies): change any of them and every cached entry is rebuilt. Nothing else is
in the digest, so editing the CLI, the scenario or the app recompiles nothing.

Where the cache lives: numba's own choice (``__pycache__`` beside the sources) when that folder
can be written, ``$NUMBA_CACHE_DIR`` when set, else the user's cache directory
(``platformdirs.user_cache_dir("swarm-forage")``), so that a read-only install compiles once per
user and later processes start warm.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import os
import pickle
import re
import tempfile
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

_PACKAGE = Path(__file__).resolve().parent.parent  # holds model/ and agents/, installed or not
COMPILED = (
    "model/jit.py",
    "model/state.py",
    "model/rules.py",
    "model/metrics.py",
    "model/engine.py",
    "model/kernel.py",
    "agents/policies/*.py",
)
_RULEBOOK = sorted({p for pattern in COMPILED for p in _PACKAGE.glob(pattern)})


def digest_label(hexdigest: str) -> str:
    """A digest as a label: "r" and 11 of its hex digits. The letter keeps it text wherever it
    is read: a bare hex digest such as ``52547266e349`` is a number (inf) to pandas, R and a
    spreadsheet, and the rulebook column of an export would lose it."""
    return "r" + hexdigest[:11]


def _digest_files(paths: list[Path]) -> str:
    h = hashlib.sha1()
    for path in paths:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return digest_label(h.hexdigest())


SOURCE_DIGEST = _digest_files(_RULEBOOK)


def _writable(folder: Path) -> bool:
    """Can a cache file be created in ``folder`` (made if missing)? Tried, not guessed."""
    try:
        folder.mkdir(exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def cache_dir() -> Path | None:
    """Where numba caches the rulebook: None for beside the sources, else that folder."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    if all(_writable(p.parent / "__pycache__") for p in _RULEBOOK):
        return None
    import platformdirs

    return Path(platformdirs.user_cache_dir("swarm-forage")) / "numba"


_CACHE_DIR = cache_dir()
if _CACHE_DIR is not None and not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(_CACHE_DIR)


def on_disk(dispatcher: Any) -> bool | None:
    """Does numba's on-disk cache hold compiled code of ``dispatcher`` (for this rulebook: the
    names hold its digest)? Asked of the cache index numba writes once it has compiled, so it
    compiles nothing and costs a file read. None where it cannot be asked: no JIT
    (``NUMBA_DISABLE_JIT``), or a numba whose cache reads otherwise."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except AttributeError:
        return None


def lock_dir() -> Path:
    """Where processes that compile for the cache take turns (``experiments.tiers``): the cache
    folder, or beside the sources when numba caches there."""
    return _CACHE_DIR if _CACHE_DIR is not None else _PACKAGE / "model" / "__pycache__"


def _prune_stale_cache() -> None:
    """Drop cached compilations of older versions of the rulebook (their names hold a digest)."""
    if _CACHE_DIR is None:
        folders = {p.parent / "__pycache__" for p in _RULEBOOK}
    else:
        folders = {f.parent for f in _CACHE_DIR.rglob("*.nbi")} if _CACHE_DIR.is_dir() else set()
    for folder in folders:
        for entry in folder.glob("*__*.nb[ci]"):
            digests = re.findall(r"__(r[0-9a-f]{11}|[0-9a-f]{12})-", entry.name)
            if digests and digests[-1] != SOURCE_DIGEST:
                entry.unlink(missing_ok=True)


with contextlib.suppress(OSError):  # nothing to tidy where nothing can be written
    _prune_stale_cache()


def _tolerate_unreadable_indexes() -> None:
    """Treat a cache index that names a type this process cannot import as a cache miss.

    numba pickles the argument types of every cached compilation into the index, and raises on
    loading one it cannot unpickle: a policy's parameter record defined in the ``__main__`` of
    another script, or in a plugin file since moved. Recompiling is the right answer there.
    """
    from numba.core import caching

    load = caching.IndexDataCacheFile._load_index
    if getattr(load, "_tolerant", False):
        return

    def tolerant(self: Any) -> dict:
        try:
            return load(self)
        except (ImportError, AttributeError, EOFError, pickle.UnpicklingError):
            return {}

    tolerant._tolerant = True  # type: ignore[attr-defined]
    caching.IndexDataCacheFile._load_index = tolerant


_tolerate_unreadable_indexes()


class _NoCopies:
    """Stands in for the ``copy`` module inside numba's inliner: ``deepcopy`` hands back its
    argument."""

    @staticmethod
    def deepcopy(value: Any, memo: Any = None) -> Any:
        return value


def _inline_without_copies() -> None:
    """Let numba inline a rule (``inline="always"``) without deep-copying its IR twice.

    numba's ``InlineWorker.inline_function`` builds the callee's IR afresh from its bytecode
    and hands it to ``inline_ir``, which deep-copies it twice: once to mutate (it is fresh
    already) and once more to return an unmutated copy (the untyped inliner throws it away).
    With the step inlined four to nine levels deep, those copies of ever larger IR were a
    third of a first compile here. Within ``inline_function`` the only deep copies numba's
    inliner makes are these, so there they hand back the IR itself; everywhere else, and in
    a numba whose ``inline_function`` no longer builds the IR afresh, nothing changes.
    """
    from numba.core import inline_closurecall as inliner

    worker = inliner.InlineWorker
    original = worker.inline_function
    if getattr(original, "_without_copies", False):
        return
    try:
        fresh = "self.run_untyped_passes(function)" in inspect.getsource(original)
        copies_here = inspect.getsource(inliner).count("copy.deepcopy(") == 1
    except (OSError, TypeError):
        return
    if not (fresh and copies_here):
        return

    def inline_function(self: Any, *args: Any, **kwargs: Any) -> Any:
        saved, inliner.copy = inliner.copy, _NoCopies
        try:
            return original(self, *args, **kwargs)
        finally:
            inliner.copy = saved

    inline_function._without_copies = True  # type: ignore[attr-defined]
    worker.inline_function = inline_function


_inline_without_copies()


# The marker in the compiled name of a function that indexes as C does (``rule``, ``specialise``).
_C_INDEXED = f"__cidx__{SOURCE_DIGEST}"


def _index_as_c() -> bool:
    """Let the rulebook's compiled code index arrays as C does: no wrap of a negative index.

    numba follows Python: ``a[i]`` with a signed ``i`` costs a sign test and a fix-up
    (``i + len`` when ``i < 0``) on every index, three or four instructions each, dozens in a
    robot-step, that LLVM can rarely drop (only where it sees ``i >= 0``). The rulebook never
    counts from the end (``tests/test_jit.py`` runs it with numba's bounds checks on, which then
    fail on a negative index), so in the functions compiled from the rulebook alone (their
    compiled name carries ``_C_INDEXED``) an index is taken as it is. Everything else,
    a policy or metric of your own among it, and any function it is inlined into, indexes as
    Python does; so does the rulebook in a numba whose ``fix_integer_index`` is another.
    Returns whether it is installed.
    """
    from numba.core import types as numba_types
    from numba.np import arrayobj

    original = arrayobj.fix_integer_index
    if getattr(original, "_as_c", False):
        return True
    try:
        arguments = list(inspect.signature(original).parameters)
    except (TypeError, ValueError):
        return False
    if arguments != ["context", "builder", "idxty", "idx", "size"]:
        return False

    def fix_integer_index(context: Any, builder: Any, idxty: Any, idx: Any, size: Any) -> Any:
        if idxty.signed and _C_INDEXED in builder.function.name:
            return context.cast(builder, idx, idxty, numba_types.intp)
        return original(context, builder, idxty, idx, size)

    fix_integer_index._as_c = True  # type: ignore[attr-defined]
    arrayobj.fix_integer_index = fix_integer_index
    return True


def indexes_as_c(fn: Any) -> bool:
    """Was ``fn`` (a rule or ``specialise``'s) compiled from the rulebook alone, indexing as C
    does (``_index_as_c``)? False for anything else."""
    return bool(getattr(fn, "indexes_as_c", False))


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


# NUMBA_DISABLE_JIT=1 runs the rules as plain Python (for mutation testing and debugging: no
# compile per edit). A rule is then the function itself, with ``py_func`` pointing to it as a
# compiled rule's does, so that the registry and the drivers treat both alike.
PLAIN_PYTHON = bool(numba.config.DISABLE_JIT)


# compiled code only: plain Python indexes as Python does
_INDEXING_AS_C = not PLAIN_PYTHON and _index_as_c()


def _plain(fn: types.FunctionType) -> types.FunctionType:
    fn.py_func = fn  # type: ignore[attr-defined]
    return fn


# Rules never allocate: callers hand them every array they use. They can then run without
# numba's reference counting (``_nrt=False``), which would otherwise cost atomic operations on
# every call with an array, and LLVM inlines them into the step loop.
_OPTIONS = {"nogil": True, "_nrt": False}


def rule(fn: Callable | None = None, *, inline: bool = False) -> Any:
    """Compile one rule (a function of numpy arrays, records and scalars), cached under the digest.

    ``@rule(inline=True)`` inlines it into compiled callers at numba's level: for rules that take
    whole records (``Sim``, ``Site``...), which would otherwise be passed field by field, a few
    hundred machine words, on every call that LLVM declines to inline.
    """
    if fn is None:
        return lambda f: rule(f, inline=inline)
    as_c = _source_file(fn) in _RULEBOOK
    qualname = _digested(fn.__qualname__, as_c)
    if PLAIN_PYTHON:
        return _marked(_plain(_copy(fn, qualname, fn.__globals__)), as_c)
    options = {**_OPTIONS, "inline": "always"} if inline else _OPTIONS
    return _marked(numba.njit(cache=True, **options)(_copy(fn, qualname, fn.__globals__)), as_c)


def _digested(name: str, as_c: bool) -> str:
    """A compiled function's name: ``name``, the marker if it indexes as C does, the rulebook's
    digest last (where ``_prune_stale_cache`` looks for it)."""
    return f"{name}{_C_INDEXED if as_c else '__' + SOURCE_DIGEST}"


def _marked(fn: Any, as_c: bool) -> Any:
    fn.indexes_as_c = as_c and _INDEXING_AS_C
    return fn


def _inlined(fn: Any) -> bool:
    """Is ``fn`` inlined into its compiled callers at numba's level (``inline="always"``)?"""
    return getattr(fn, "targetoptions", {}).get("inline") == "always"


def specialise(
    fn: Callable, tag: str, inline: bool = False, internal: bool = False, **globals_: Any
) -> numba.core.dispatcher.Dispatcher:
    """Compile ``fn`` with some of its global names bound to other compiled functions.

    This is how one template serves every policy: ``specialise(robot_step, "greedy",
    policy_choose=Greedy.choose, ...)``. Constants may be bound too (numba freezes them). The
    cache name carries the digest of the compiled sources, of every file the substituted
    functions come from (so a user's own policy, edited, recompiles) and of the constants.
    ``inline`` inlines the body into compiled callers at numba's level (the step rule: too big
    for LLVM's inliner). ``internal``: see ``internal``.
    """
    fn = getattr(fn, "py_func", fn)
    functions = {k: v for k, v in globals_.items() if callable(v)}
    constants = {k: v for k, v in globals_.items() if not callable(v)}
    files = sorted({p for g in functions.values() if (p := _source_file(g)) is not None})
    extra = [p for p in files if p not in _RULEBOOK]
    # what is bound: the files of functions from outside the rulebook, the constants, and the
    # name of every bound function (which carries its own bindings), so that two engines built
    # from the same template never share a cache entry
    names = sorted(
        (k, getattr(getattr(v, "py_func", v), "__qualname__", "")) for k, v in functions.items()
    )
    bound = _digest_files(extra) + repr(sorted(constants.items())) + repr(names)
    variant = hashlib.sha1(bound.encode()).hexdigest()[:8] + ("_in" if internal else "")
    safe_tag = "".join(c if c.isalnum() else "_" for c in tag)
    # indexing as C does only if it and everything inlined into it are the rulebook's own: a
    # bound function that is inlined brings its code (and a policy of your own bound into it)
    # into this one; one that is called (``internal``, a plain rule) keeps its own indexing
    as_c = _source_file(fn) in _RULEBOOK and all(
        indexes_as_c(g) or not _inlined(g) for g in functions.values()
    )
    qualname = _digested(f"{fn.__name__}__{safe_tag}_{variant}", as_c)
    cacheable = all(_source_file(g) is not None for g in functions.values())
    namespace = {**fn.__globals__, **globals_}
    if PLAIN_PYTHON:
        return _marked(_plain(_copy(fn, qualname, namespace)), as_c)
    options = dict(_OPTIONS)
    if inline:
        options["inline"] = "always"
    if internal:
        options.update(no_cpython_wrapper=True, no_cfunc_wrapper=True)
    return _marked(numba.njit(cache=cacheable, **options)(_copy(fn, qualname, namespace)), as_c)


_INTERNAL: dict[Any, Any] = {}


def internal(fn: Any) -> numba.core.dispatcher.Dispatcher:
    """A twin of a rule for compiled callers only: compiled without its Python wrapper.

    A rule that takes the whole ``Sim`` record gets a Python wrapper (the code that unpacks a
    record of two dozen arrays from Python objects) costing most of a second to compile, per
    rule and policy. The drivers' compiled loops call these twins instead. They must never be
    called from Python (there is no wrapper to call), so they are never exposed by name: only
    ``model.engine.engine`` binds them into its templates.
    """
    key = getattr(fn, "py_func", fn)
    if key not in _INTERNAL:
        _INTERNAL[key] = specialise(fn, "internal", internal=True)
    return _INTERNAL[key]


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


if PLAIN_PYTHON:

    def prefetch(array: Any, index: Any) -> None:
        """A cache hint: nothing to do in plain Python."""
