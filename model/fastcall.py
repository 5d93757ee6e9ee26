"""Calling compiled rules from Python at the cost of the call alone.

Calling compiled code from Python costs what numba's dispatch costs: typing a record of two
dozen arrays (about 17 us) and unboxing a numpy ``Generator`` (about 15 us, three
``ctypes.cast`` calls). At a few microseconds per robot-step that would be most of the time,
so the Mesa model and the RL environments call the compiled code for their own fixed argument
types directly (``direct``) and pass the Generator as the addresses of its bit generator
(``rng_handle``), from which ``generator`` rebuilds numba's Generator in compiled code. Both
read and advance the one bit generator state numpy's Generator holds: draws interleave exactly.

Even a direct call unboxes its arguments: the set's record alone is 24 arrays, 1.5 us a call.
Where the arguments never change (the Mesa model's calls, four a round), ``Pinned`` unboxes them
once, keeps their native form in a buffer, and calls the compiled code on that: 0.4 us a call.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from functools import partial
from typing import Any

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from swarm_forage.model.jit import PLAIN_PYTHON

#: The bit generator's fields ``rng_handle`` carries, in numba's order of the record it rebuilds.
_FIELDS = ("state_address", "state", "fnptr_next_uint64", "fnptr_next_uint32", "fnptr_next_double")


def rng_handle(rng: np.random.Generator) -> tuple[int, int, int, int, int]:
    """The addresses of ``rng``'s bit generator: its state and its three ``next_*`` functions.

    Valid while ``rng`` lives; whoever holds the handle must hold ``rng`` too.
    """
    bits = rng.bit_generator.ctypes

    def address(fn: Any) -> int:
        return ctypes.cast(fn, ctypes.c_void_p).value

    return (
        int(bits.state_address),
        int(bits.state.value),
        address(bits.next_uint64),
        address(bits.next_uint32),
        address(bits.next_double),
    )


@intrinsic
def generator(typingctx, handle):
    """numba's ``Generator`` over the bit generator whose addresses ``handle`` holds.

    The same record numba builds when a numpy Generator is passed in from Python, without its
    reference to the Python object (the rules never use it; they are compiled without
    reference counting).
    """
    generator_type = types.NumPyRandomGeneratorType("generator")
    bits_type = types.NumPyRandomBitGeneratorType("bit_generator")

    def codegen(context, builder, signature, args):
        bits = cgutils.create_struct_proxy(bits_type)(context, builder)
        for k, name in enumerate(_FIELDS):
            setattr(bits, name, builder.extract_value(args[0], k))
        made = cgutils.create_struct_proxy(generator_type)(context, builder)
        made.bit_generator = bits._getvalue()
        return made._getvalue()

    return generator_type(handle), codegen


def direct(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """``dispatcher``'s compiled code for the types of ``args``, callable without dispatch.

    Only for later arguments of exactly these types: the environment's own records, which
    never change type. Compiles (or loads from numba's cache) once.
    """
    return _compiled(dispatcher, args).entry_point


def _compiled(dispatcher: Any, args: tuple) -> Any:
    """``dispatcher``'s compiled code (numba's compile result) for the types of ``args``."""
    signature = tuple(numba.typeof(a) for a in args)
    dispatcher.compile(signature)
    return dispatcher.overloads[signature]


# --- calls on arguments held in native form ---------------------------------------------------


@intrinsic
def _store(typingctx, address, values):
    """Write ``values`` (a tuple) in numba's native form to the memory at ``address``."""

    def codegen(context, builder, signature, args):
        kind = context.get_value_type(signature.args[1])
        builder.store(args[1], builder.inttoptr(args[0], kind.as_pointer()))
        return context.get_dummy_value()

    return types.none(address, values), codegen


@intrinsic
def _native_size(typingctx, kind):
    """Bytes the native form of the tuple type ``kind`` takes (``_store`` writes that many)."""

    def codegen(context, builder, signature, args):
        value_type = context.get_value_type(kind.instance_type)
        return context.get_constant(types.intp, context.get_abi_sizeof(value_type))

    return types.intp(kind), codegen


@intrinsic
def _call_stored(typingctx, function, address, kind, result):
    """Call the compiled function at ``function`` (numba's calling convention) on the tuple of
    arguments of type ``kind`` stored at ``address``; its result is of type ``result``."""
    held, returns = kind.instance_type, result.instance_type

    def codegen(context, builder, signature, args):
        stored = builder.inttoptr(args[1], context.get_value_type(held).as_pointer())
        values = builder.load(stored)
        argtypes = list(held.types)
        native = [builder.extract_value(values, k) for k in range(len(argtypes))]
        fnty = context.call_conv.get_function_type(returns, argtypes)
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        status, value = context.call_conv.call_function(builder, callee, returns, argtypes, native)
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return value

    return returns(function, address, kind, result), codegen


# Without reference counting, as the rules are compiled: the stored arrays carry no meminfo,
# and nothing is counted on the way in or out.
@numba.njit(_nrt=False, cache=True)
def _hold(address, values):
    _store(address, values)


@numba.njit(_nrt=False, cache=True)
def _size(kind):
    return _native_size(kind)


@numba.njit(_nrt=False, cache=True)
def _call(function, address, kind, result):
    return _call_stored(function, address, kind, result)


class Pinned:
    """``dispatcher``'s compiled code for ``args``, called on them as they were unboxed once.

    ``call()`` is ``dispatcher(*args)``. The arguments' native form holds their arrays' data
    addresses: they must be the same objects, unchanged in shape, for as long as this is called
    (``Pinned`` keeps them alive); arrays may change their contents, not be replaced.
    ``hold(*args)`` stores new ones, of the same types.
    """

    def __init__(self, dispatcher: Any, *args: Any) -> None:
        compiled = _compiled(dispatcher, args)
        self._kind = types.Tuple(compiled.signature.args)
        self._result = compiled.signature.return_type
        self._function = compiled.library.get_pointer_to_function(compiled.fndesc.llvm_func_name)
        self._buffer = np.zeros(_size(self._kind), dtype=np.uint8)
        self.hold(*args)
        # the trampoline for these types, called without numba's dispatch
        call = direct(_call, self._function, 0, self._kind, self._result)
        address = self._buffer.ctypes.data
        self.call = partial(call, self._function, address, self._kind, self._result)

    def hold(self, *args: Any) -> None:
        """Store ``args`` (the same types as before) for the calls from now on."""
        if tuple(numba.typeof(a) for a in args) != self._kind.types:
            raise TypeError("pinned arguments keep their types")
        self._args = args  # alive while their addresses are held
        _hold(self._buffer.ctypes.data, args)


if PLAIN_PYTHON:  # NUMBA_DISABLE_JIT=1 (mutation testing): the Generator itself, called as is

    def rng_handle(rng: np.random.Generator) -> Any:  # type: ignore[misc]
        """In plain Python the handle is the Generator."""
        return rng

    def generator(handle: Any) -> Any:  # type: ignore[misc]
        """In plain Python the handle is the Generator."""
        return handle

    def direct(dispatcher: Any, *args: Any) -> Callable[..., Any]:  # type: ignore[misc]
        """In plain Python a rule is a function: call it."""
        return dispatcher

    class Pinned:  # type: ignore[no-redef]
        """In plain Python: the function called on the arguments held."""

        def __init__(self, dispatcher: Any, *args: Any) -> None:
            self._function = dispatcher
            self.hold(*args)

        def hold(self, *args: Any) -> None:
            self.call = partial(self._function, *args)
