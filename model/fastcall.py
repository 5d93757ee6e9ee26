"""Calling compiled rules from Python at the cost of the call alone.

Calling compiled code from Python costs what numba's dispatch costs: typing a record of two
dozen arrays (about 17 us) and unboxing a numpy ``Generator`` (about 15 us, three
``ctypes.cast`` calls). At a few microseconds per robot-step that would be most of the time,
so the Mesa model and the RL environments call the compiled code for their own fixed argument
types directly (``direct``) and pass the Generator as the addresses of its bit generator
(``rng_handle``), from which ``generator`` rebuilds numba's Generator in compiled code. Both
read and advance the one bit generator state numpy's Generator holds: draws interleave exactly.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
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
    signature = tuple(numba.typeof(a) for a in args)
    dispatcher.compile(signature)
    return dispatcher.overloads[signature].entry_point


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
