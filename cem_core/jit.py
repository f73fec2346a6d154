"""The one place where Numba options are set.

Every kernel in :mod:`cem_core` is compiled through :func:`kernel` (serial) or
:func:`parallel_kernel` (``prange`` loops), with ``cache=True`` so that a warm start loads
machine code from ``NUMBA_CACHE_DIR`` instead of compiling. ``fastmath`` stays off: the
contact law is checked against closed forms to 1e-9 and we do not trade that for speed.

The threading layer is pinned to OpenMP (``omp``) unless the user set one: a ``prange``
launch costs far less with it (docs/PERFORMANCE.md), and our step loop enters a parallel
region every step.
"""

from __future__ import annotations

import hashlib
import os
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

if "NUMBA_THREADING_LAYER" not in os.environ:
    os.environ["NUMBA_THREADING_LAYER"] = "omp"


DEFAULT_CACHE_ROOT = Path.home() / ".cache" / "cem" / "numba"
"""The kernel cache's root when NUMBA_CACHE_DIR is unset: shared by ``cem`` and ``cem serve``."""


def kernel_cache_dir(base: str | None = None) -> str:
    """``base`` (default NUMBA_CACHE_DIR, else :data:`DEFAULT_CACHE_ROOT`) / a digest of the
    kernel sources: the cache of this version of the kernels.

    Numba checks only the timestamp of a function's own file, so a caller's cached machine
    code keeps an old copy of an inlined callee after the callee's file changes. Keying the
    directory on every kernel source makes a changed kernel set start a fresh cache.
    (Without the check below, every subprocess of a test or of ``cem`` nested a second
    cache inside the first and compiled everything again.)
    """
    root = Path(__file__).parent
    digest = hashlib.sha256()
    sources = [
        root / "jit.py",
        root / "status.py",
        root / "arrays.py",  # the constraint bits the step reads
        root / "inline_copies.py",  # how Numba inlines (the same code, faster to build)
        *root.glob("contact/*.py"),
        *root.glob("dynamics/*.py"),
    ]
    for path in sorted(sources):
        digest.update(path.read_bytes())
    base = base or os.environ.get("NUMBA_CACHE_DIR") or str(DEFAULT_CACHE_ROOT)
    name = f"cem-{digest.hexdigest()[:16]}"
    # a process started by one that imported this module inherits the directory itself
    return base if Path(base).name == name else str(Path(base) / name)


CACHE_DIR = kernel_cache_dir()
os.environ["NUMBA_CACHE_DIR"] = CACHE_DIR

import numba  # noqa: E402
import numpy as np  # noqa: E402
from llvmlite import ir  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.core import types as nbtypes  # noqa: E402
from numba.extending import intrinsic  # noqa: E402
from numba.np.arrayobj import make_array, populate_array  # noqa: E402

numba.config.CACHE_DIR = CACHE_DIR  # in case numba was imported before this module

from cem_core.compile_lock import install as _install_compile_lock  # noqa: E402

_install_compile_lock(CACHE_DIR)  # one compile at a time in this cache, across processes

from cem_core.inline_copies import install as _install_inline_copies  # noqa: E402

_install_inline_copies()

__all__ = [
    "CACHE_DIR",
    "DEFAULT_CACHE_ROOT",
    "PARTS",
    "borrow",
    "inline_kernel",
    "kernel",
    "kernel_cache_dir",
    "parallel_kernel",
    "prange",
    "prefetch_write",
    "specialize",
    "threaded",
    "threading_layer",
    "unsigned",
]

prange = numba.prange

_OPTIONS: dict[str, Any] = {"cache": True, "fastmath": False, "nogil": True, "error_model": "numpy"}

_BUILT: dict[Any, dict[str, Any]] = {}
"""Each kernel's compile options beyond _OPTIONS ({}, inline, parallel), for its twins."""


def _compile(fn: Callable[..., Any], **extra: Any) -> Any:
    dispatcher = numba.njit(**_OPTIONS, **extra)(fn)
    _BUILT[dispatcher] = extra
    return dispatcher


def kernel(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``fn`` as a serial nopython kernel with the project's options."""
    return _compile(fn)


def inline_kernel(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile a small helper that is inlined into its callers at Numba IR level.

    A call between compiled functions passes each array as a reference-counted struct, which
    costs tens of nanoseconds; the contact law's helpers run millions of times per second.
    """
    return _compile(fn, inline="always")


def parallel_kernel(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Compile a copy of ``fn`` with ``parallel=True`` so its ``prange`` loops run on threads.

    The copy gets its own ``__qualname__`` so that its on-disk cache entry never collides
    with the serial build of the same source (Numba keys cache files on the qualified name).
    """
    twin = types.FunctionType(
        fn.__code__, fn.__globals__, fn.__name__ + "_parallel", fn.__defaults__, fn.__closure__
    )
    twin.__qualname__ = fn.__qualname__ + "_parallel"
    twin.__doc__ = fn.__doc__
    twin.__module__ = fn.__module__
    return _compile(twin, parallel=True)


PARTS: dict[str, str] = {
    "WITH_THREADS": "t",  # prange kernels (a run with threads)
    "WITH_PAIRS": "p",  # element-element contact rows
    "WITH_WALLS": "w",  # element-wall contact rows
    "WITH_LOADS": "l",  # external loads
    "WITH_COHESION": "c",  # a contact class with c != 0: region III, tension, the split
    "WITH_FRICTION": "f",  # a class with mu != 0 and c = 0: the Mohr-Coulomb split
    "WITH_SAMPLED": "s",  # sampled integration (n_sample > 0)
    "WITH_LANES": "q",  # rows served four at a time (cem_core.dynamics.lanes)
    "WITH_LANES_FRICTIONLESS": "0",  # the lanes' three windows
    "WITH_LANES_BONDED": "1",
    "WITH_LANES_FRICTIONAL": "2",
    "WITH_ENERGY": "e",  # the booked energy terms: dashpots, tension, slip, region (output.energy)
}
"""The parts of a step that a scene may not use, each with a letter for the names of its
builds. Kernels read a part as a global flag that guards its branch (``if WITH_WALLS and
...``); the flags below are all True, a build that runs any scene. :func:`specialize`
compiles a twin that sees some of them False, and Numba prunes the branches they guard
before typing: a part a scene does not use is never compiled (docs/PERFORMANCE.md)."""

WITH_THREADS = WITH_PAIRS = WITH_WALLS = WITH_LOADS = True
WITH_COHESION = WITH_FRICTION = WITH_SAMPLED = True
WITH_LANES = WITH_LANES_FRICTIONLESS = WITH_LANES_BONDED = WITH_LANES_FRICTIONAL = True
WITH_ENERGY = True

FULL_BUILD = os.environ.get("CEM_BUILD") == "all"
"""CEM_BUILD=all: every Simulation steps with the build of all parts, which any scene can
use: one compile serves many scenes (the test suite sets it; tests/unit/test_parts.py checks
that a scene's own build gives the same bits)."""

_USES: dict[Any, frozenset[str]] = {}
_TWINS: dict[tuple[Any, tuple[tuple[str, bool], ...]], Any] = {}


def _names(code: types.CodeType) -> set[str]:
    """The global names that ``code`` and the code nested in it read."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


def _callees(dispatcher: Any) -> dict[str, Any]:
    """The kernels that ``dispatcher``'s function reads as globals, by name."""
    glob = dispatcher.py_func.__globals__
    found = {}
    for name in _names(dispatcher.py_func.__code__):
        obj = glob.get(name)
        if isinstance(obj, numba.core.dispatcher.Dispatcher) and obj in _BUILT:
            found[name] = obj
    return found


def parts_used(dispatcher: Any) -> frozenset[str]:
    """The parts (:data:`PARTS`) that ``dispatcher`` or a kernel it calls reads; a parallel
    kernel uses WITH_THREADS (without it, its twin compiles serially)."""
    if dispatcher not in _USES:
        _USES[dispatcher] = frozenset()  # a recursion guard; kernels do not recurse
        used = set(_names(dispatcher.py_func.__code__)) & PARTS.keys()
        if _BUILT[dispatcher].get("parallel"):
            used.add("WITH_THREADS")
        for callee in _callees(dispatcher).values():
            used |= parts_used(callee)
        _USES[dispatcher] = frozenset(used)
    return _USES[dispatcher]


def specialize(dispatcher: Any, parts: dict[str, bool]) -> Any:
    """``dispatcher`` compiled for a scene that uses only the ``parts`` that are True.

    The twin runs the same source (so the same results to the bit) with each part flag it
    or its callees read set from ``parts`` (missing ones stay True); every callee that reads
    one is twinned the same way, and a parallel kernel without WITH_THREADS compiles
    serially. Each twin's qualified name carries its flags, so its on-disk cache entry is
    its own. Twins are made once per process."""
    used = parts_used(dispatcher)
    flags = tuple(sorted((name, bool(parts.get(name, True))) for name in used))
    if all(on for _, on in flags):
        return dispatcher
    key = (dispatcher, flags)
    if key not in _TWINS:
        fn = dispatcher.py_func
        overlay: dict[str, Any] = dict(flags)
        for name, callee in _callees(dispatcher).items():
            overlay[name] = specialize(callee, parts)
        glob = {**fn.__globals__, **overlay}
        twin = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
        twin.__qualname__ = (
            fn.__qualname__ + "__" + "".join(PARTS[name] + str(int(on)) for name, on in flags)
        )
        twin.__doc__ = fn.__doc__
        twin.__module__ = fn.__module__
        extra = dict(_BUILT[dispatcher])
        if not dict(flags).get("WITH_THREADS", True):
            extra.pop("parallel", None)
        _TWINS[key] = _compile(twin, **extra)
    return _TWINS[key]


def threaded(kernel: Any, threads: bool) -> Any:
    """The parallel kernel ``kernel``, or without ``threads`` its serial build, which
    compiles in a fraction of the time (no parallel lowering)."""
    return kernel if threads else specialize(kernel, {"WITH_THREADS": False})


def threading_layer() -> str:
    """The threading layer Numba actually uses (valid after a parallel kernel has run)."""
    try:
        return str(numba.threading_layer())
    except ValueError:
        return str(numba.config.THREADING_LAYER)


def _unowned(context: Any, builder: Any, ty: nbtypes.Type, value: Any) -> Any:
    """``value`` with every array in it re-made without its reference-count owner."""
    if isinstance(ty, nbtypes.Array):
        src = make_array(ty)(context, builder, value=value)
        dst = make_array(ty)(context, builder)
        populate_array(
            dst,
            data=src.data,
            shape=src.shape,
            strides=src.strides,
            itemsize=src.itemsize,
            meminfo=None,
        )
        return dst._getvalue()
    if isinstance(ty, nbtypes.BaseTuple):
        for k, member in enumerate(ty):
            part = _unowned(context, builder, member, builder.extract_value(value, k))
            value = builder.insert_value(value, part, k)
        return value
    context.nrt.incref(builder, ty, value)  # the result of an intrinsic is a new reference
    return value


@inline_kernel
def unsigned(i: int) -> int:
    """The index ``i`` (never negative) as an unsigned integer. Numba indexes an array with a
    signed integer through the wraparound of negative indices, a compare and a select at
    every access that LLVM keeps wherever it cannot prove i >= 0 (a lane count that grows
    row by row, an element number read from a table); an unsigned index has no wraparound."""
    return np.uint64(i)


@intrinsic
def prefetch_write(typingctx: Any, ary: nbtypes.Type, index: nbtypes.Type) -> Any:
    """Ask the cache for the line holding ``ary[index]`` (1-D), to be written soon.

    LLVM's ``llvm.prefetch`` (x86 ``prefetchw``); it never faults and changes no value.
    The pair rows write their result and force rows, which no earlier pass of the step
    reads: a store to a line that is not in the cache waits for it, a prefetch does not.
    """

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        aryty = sig.args[0]
        arr = make_array(aryty)(context, builder, value=args[0])
        ptr = cgutils.get_item_pointer(context, builder, aryty, arr, [args[1]], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        # (address, write = 1, locality = 3: keep in all levels, data cache = 1)
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(1), i32(3), i32(1)])
        return context.get_dummy_value()

    return nbtypes.none(ary, index), codegen


@intrinsic
def borrow(typingctx: Any, value: nbtypes.Type) -> Any:
    """The arrays in ``value`` (an array or a nested tuple of them) as borrowed views.

    Numba counts references to every array view it makes or passes, with an atomic
    increment and decrement each time, which dominated the contact-row loops
    (docs/PERFORMANCE.md). A borrowed view has no
    owner to count, so those operations vanish. It is valid while the caller's own
    reference keeps the memory alive, so kernels borrow their arguments on entry and never
    return or store a borrowed array. Serial kernels only: inside a ``parallel=True``
    kernel, Numba 0.68's parallel lowering sends a prange loop's stores to an array borrowed
    there into a copy, so parallel kernels take arrays that their serial caller borrowed.
    """

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        return _unowned(context, builder, sig.args[0], args[0])

    return value(value), codegen
