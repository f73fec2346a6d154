"""Inlining without Numba's copies of the callee (cem_core.inline_copies) builds the same code."""

from __future__ import annotations

import copy
import re
from collections.abc import Callable
from typing import Any

import numba
import numpy as np
import pytest
from numba.core import inline_closurecall

import cem_core.jit  # noqa: F401  (installs the inliner)
from cem_core import inline_copies

pytestmark = pytest.mark.skipif(
    inline_closurecall.InlineWorker.inline_function is not inline_copies._inline_function,
    reason="the inliner is installed only on the Numba version it was written for",
)


def _kernels() -> Callable[..., Any]:
    """A caller that inlines one helper at two sites, which inlines another at two sites,
    with branches and loops, so that each inlined copy needs its own variables and blocks."""

    @numba.njit(inline="always")
    def clamp(x: float, lo: float) -> float:
        if x < lo:
            return lo
        return x

    @numba.njit(inline="always")
    def piece(a: np.ndarray, k: int) -> float:
        s = 0.0
        for j in range(a.shape[0]):
            s += clamp(a[j] * k, 0.5) - clamp(-a[j], 0.25)
        return s

    @numba.njit
    def caller(a: np.ndarray) -> float:
        total = piece(a, 2)
        if total > 1.0:
            total += piece(a[::-1], 3)
        return total

    return caller


def _code(dispatcher: Any) -> str:
    """The assembly of the one compiled signature, with symbol names (which carry Numba's
    per-compile unique ids) taken out."""
    (asm,) = dispatcher.inspect_asm().values()
    return re.sub(r"_ZN\S*|\b\w*\$\w*", "SYM", asm)


def _numbas_own(build: Callable[[], Any]) -> Any:
    """``build()`` compiled with Numba's own inliner (which copies the callee twice)."""
    worker = inline_closurecall.InlineWorker
    patched, copier = worker.inline_function, inline_closurecall.copy
    worker.inline_function, inline_closurecall.copy = inline_copies.NUMBAS_OWN, copy
    try:
        return build()
    finally:
        worker.inline_function, inline_closurecall.copy = patched, copier


def test_the_inlined_kernel_gives_the_python_result() -> None:
    a = np.array([0.3, -1.2, 0.8, 2.0, -0.1])
    caller = _kernels()
    assert caller(a) == caller.py_func(a)
    assert not inline_copies._Copier.owned  # copies are on again outside an inlining


def test_the_same_machine_code_as_numbas_own_inliner() -> None:
    a = np.array([0.3, -1.2, 0.8, 2.0, -0.1])
    ours = _kernels()
    ours(a)

    def numbas() -> Any:
        caller = _kernels()
        caller(a)
        return caller

    theirs = _numbas_own(numbas)
    assert _code(ours) == _code(theirs)
