"""MuJoCo's C step functions, callable from compiled (numba) code.

The twin's physics step is ``mj_step1`` → the compiled vehicle kernel → ``mj_step2``. Calling the two
halves through the Python bindings costs a Python round trip per physics step, and the kernel's dispatch
(typing sixteen arguments) as much again. Instead the whole batch of steps between two trace ticks runs in
one compiled loop (:func:`twin.vehicle.step.run_steps`) that calls ``mj_step1`` / ``mj_step2`` of the very
library the bindings loaded, by address (:func:`step_entry_points`), through :func:`call_model_data`.
The C calls and their order are the same as through the bindings, so the results are bit for bit the same.

One difference: the bindings turn a MuJoCo *error* (``mju_error``: out of arena memory, …) into a Python
``mujoco.FatalError``; called directly, MuJoCo's default handler prints it and ends the process. Warnings
(instability resets, full contact buffers) go to the same handler either way.
"""
from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path
from typing import Optional

import mujoco
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@functools.lru_cache(maxsize=1)
def _library() -> Optional[ctypes.CDLL]:
    """The MuJoCo shared library shipped in (and loaded by) the ``mujoco`` package; None if not found."""
    pkg = Path(mujoco.__file__).parent
    version = mujoco.__version__
    names = (f"libmujoco.so.{version}", f"libmujoco.{version}.dylib", "mujoco.dll")
    for name in names:
        path = pkg / name
        if path.is_file():
            try:
                # an already loaded file is not loaded twice: the handle is the bindings' own library
                return ctypes.CDLL(os.fspath(path))
            except OSError:
                return None
    return None


@functools.lru_cache(maxsize=1)
def step_entry_points() -> Optional[tuple[int, int]]:
    """Addresses of ``mj_step1`` and ``mj_step2`` in the bindings' MuJoCo library (None where it is not found,
    and callers step through the bindings instead)."""
    lib = _library()
    if lib is None:
        return None
    try:
        return tuple(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value for name in ("mj_step1", "mj_step2"))
    except AttributeError:
        return None


@intrinsic
def call_model_data(typingctx, fn, model, data):
    """``fn(model, data)`` for a C function ``void fn(const mjModel*, mjData*)``; all three are addresses
    (``uintp``): :func:`step_entry_points`, ``MjModel._address``, ``MjData._address``."""
    if not all(isinstance(a, types.Integer) for a in (fn, model, data)):
        return None
    sig = types.void(types.uintp, types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fn_type = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        target = builder.inttoptr(args[0], fn_type.as_pointer())
        builder.call(target, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return sig, codegen


def _pointer_intrinsic(dtype):
    @intrinsic
    def at(typingctx, address):
        if not isinstance(address, types.Integer):
            return None
        sig = types.CPointer(dtype)(types.intp)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen
    return at


float64_at = _pointer_intrinsic(types.float64)
"""``float64_at(address)``: a ``float64*`` at an integer address (for ``numba.carray``), in compiled code."""
int64_at = _pointer_intrinsic(types.int64)
"""``int64_at(address)``: an ``int64*`` at an integer address (for ``numba.carray``), in compiled code."""
