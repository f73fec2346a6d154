"""Numba's inlining of ``inline="always"`` kernels without its two copies of the callee.

To inline a call, Numba 0.68 runs the callee's untyped passes, which build a new IR, then
``InlineWorker.inline_ir`` deep-copies that IR twice, block by block: once to mutate it and
once to return an untouched copy, which the ``inline="always"`` pass drops. Each block's copy
copies the function's whole variable scope, so copying costs blocks x variables, and our
nested helpers (the law inside the lanes inside the pair rows) spent about a third of a
cold start in it (docs/PERFORMANCE.md). The IR that ``inline_function`` builds is its own,
used once, so here ``inline_ir`` mutates it in place: the same IR, the same machine code,
without the copies (as numba-cuda does with ``preserve_ir=False``). Other callers of
``inline_ir`` (the overload inliner, which may reuse an IR) still copy.
"""

from __future__ import annotations

import contextlib
import copy
from collections.abc import Iterator
from typing import Any

import numba
from numba.core import inline_closurecall

__all__ = ["install"]


class _Copier:
    """The ``copy`` module as ``inline_closurecall`` sees it: while ``owned`` is set (the
    callee IR is the inlining call's own), ``deepcopy`` hands back the object itself."""

    owned = False

    @staticmethod
    def deepcopy(value: Any, memo: dict[int, Any] | None = None) -> Any:
        return value if _Copier.owned else copy.deepcopy(value, memo)

    def __getattr__(self, name: str) -> Any:
        return getattr(copy, name)


@contextlib.contextmanager
def _owned() -> Iterator[None]:
    _Copier.owned = True
    try:
        yield
    finally:
        _Copier.owned = False


def _inline_function(
    self: Any, caller_ir: Any, block: Any, i: int, function: Any, arg_typs: Any = None
) -> Any:
    """``InlineWorker.inline_function``, with the callee IR mutated in place."""
    callee_ir = self.run_untyped_passes(function)
    with _owned():  # the callee's own passes (nested inlining) ran before, with copies off
        return self.inline_ir(
            caller_ir, block, i, callee_ir, function.__code__.co_freevars, arg_typs=arg_typs
        )


NUMBAS_OWN = inline_closurecall.InlineWorker.inline_function
"""Numba's ``inline_function``, which copies the callee twice (kept to compare with)."""


def install() -> None:
    """Use :func:`_inline_function` where Numba's ``inline_ir`` is the one this was written
    for (its only use of ``copy`` is the callee's copies); leave other versions alone."""
    if tuple(int(v) for v in numba.__version__.split(".")[:2]) != (0, 68):
        return
    inline_closurecall.copy = _Copier()  # type: ignore[assignment]
    inline_closurecall.InlineWorker.inline_function = _inline_function
