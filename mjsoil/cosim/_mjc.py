"""MuJoCo's C step functions and a monotonic clock, callable from numba.

The coupler runs ``mj_step1`` -> soil -> ``mj_step2`` for many physics steps
inside one compiled call (no Python between the steps: the per-step cost is
MuJoCo's and the soil's own). That needs ``mj_step1``/``mj_step2`` of the
very library the Python bindings use (``libmujoco`` beside them, the one
that owns ``MjModel._address``/``MjData._address``).

Functions are passed to the kernels as plain addresses (integers) and called
through :func:`call_model_data` / :func:`call_clock`, never baked in as
globals, so that numba's on-disk cache stays valid across processes.

If the library cannot be found (an unusual MuJoCo build), :data:`AVAILABLE`
is False and the coupler steps MuJoCo from Python instead, one step at a
time: same results, slower. Without ``clock_gettime`` the phase timers read
zero.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
import time

import mujoco
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from .._numba import njit

#: CLOCK_MONOTONIC of this platform
CLOCK_ID = int(getattr(time, "CLOCK_MONOTONIC", 1))


def _find_mujoco_lib():
    here = os.path.dirname(mujoco.__file__)
    for pat in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        hits = sorted(glob.glob(os.path.join(here, pat)))
        if hits:
            return hits[0]
    return None


def _address(lib, name) -> int:
    return int(ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)


def _load():
    step1 = step2 = clock = 0
    path = _find_mujoco_lib()
    if path:
        try:
            lib = ctypes.CDLL(path)
            step1, step2 = _address(lib, "mj_step1"), _address(lib, "mj_step2")
        except (OSError, AttributeError):
            step1 = step2 = 0
    try:
        clock = _address(ctypes.CDLL(ctypes.util.find_library("c")), "clock_gettime")
    except (OSError, AttributeError, TypeError):
        clock = 0
    return path, step1, step2, clock


LIBRARY, STEP1, STEP2, CLOCK = _load()
AVAILABLE = STEP1 != 0 and STEP2 != 0


@intrinsic
def call_model_data(typingctx, fptr, m, d):
    """Call ``void f(const mjModel*, mjData*)`` at address ``fptr``."""
    sig = types.void(fptr, m, d)

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [vp, vp]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def call_clock(typingctx, fptr, clock_id, ts):
    """``int clock_gettime(int, struct timespec*)`` at address ``fptr``."""
    sig = types.int32(fptr, clock_id, ts)

    def codegen(context, builder, signature, args):
        vp = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        f = builder.inttoptr(args[0], ir.FunctionType(i32, [i32, vp]).as_pointer())
        return builder.call(f, [builder.trunc(args[1], i32), builder.inttoptr(args[2], vp)])
    return sig, codegen


@njit(forceinline=True)
def now(clock, ts):
    """Time [s] of the clock ``ts[2]`` (:func:`clock_buffer`: monotonic);
    ``clock`` the address of ``clock_gettime`` (0: none, the time reads 0),
    ``ts`` an int64 (3,) array: the timespec's scratch, then the clock id."""
    if clock == 0:
        return 0.0
    if call_clock(clock, ts[2], ts.ctypes.data) != 0:
        return 0.0
    return ts[0] + 1e-9 * ts[1]


def clock_buffer(clock_id: int = CLOCK_ID) -> np.ndarray:
    """The scratch of :func:`now`, reading clock ``clock_id`` (default
    monotonic; ``time.CLOCK_THREAD_CPUTIME_ID``: this thread's CPU time, what
    a benchmark on a shared machine reads, at ~0.1-0.3 us a reading)."""
    return np.array([0, 0, clock_id], dtype=np.int64)
