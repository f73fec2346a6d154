"""Limits on a JSON request body that hold before it becomes Python objects.

One vectorised pass over the raw bytes finds what lies outside strings, and from it the
nesting depth and the longest number token; a body over either limit never reaches a
recursive parser or a number conversion. Only then, for the error message, are the fields
that hold an oversized number named (each such token is parsed as a marked string).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JsonLimitError", "check_json"]

_STRING = rb'"[^"\\]*(?:\\.[^"\\]*)*"'  # a JSON string, escapes included
_NUMBER_CHARS = b"-+.0123456789eE"  # outside strings, only number tokens are made of these
_MARK = "\x00oversized number:"  # no case holds a string that starts with a NUL


def _table(chars: bytes, value: int = 1) -> np.ndarray:
    t = np.zeros(256, np.int8)
    t[np.frombuffer(chars, np.uint8)] = value
    return t


_NESTING = _table(b"[{") - _table(b"]}")
_IS_NUMBER = _table(_NUMBER_CHARS).astype(bool)


@dataclass(frozen=True)
class JsonLimitError(Exception):
    """The body breaks ``limit`` (a setting's name); ``errors`` name the fields."""

    limit: str
    allowed: int
    requested: int
    errors: list[dict[str, str]]

    def __str__(self) -> str:
        return "; ".join(f"{e['field']}: {e['message']}" for e in self.errors)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) indices of the runs of True in ``mask``, end exclusive."""
    padded = np.concatenate(([False], mask, [False])).view(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return edges[::2], edges[1::2]


def scan(body: bytes) -> tuple[int, int]:
    """(nesting depth, longest number token) of the JSON text ``body``, outside strings."""
    b = np.frombuffer(body, np.uint8)
    quote = b == ord('"')
    start, end = _runs(b == ord("\\"))
    odd = end[((end - start) % 2 == 1) & (end < len(b))]
    quote[odd] = False  # a quote after an odd run of backslashes is escaped
    outside = (np.cumsum(quote, dtype=np.int32) % 2 == 0) & ~quote  # the closing one too
    nesting = np.cumsum(np.where(outside, _NESTING[b], 0), dtype=np.int32)
    start, end = _runs(outside & _IS_NUMBER[b])
    return int(nesting.max(initial=0)), int((end - start).max(initial=0))


def _oversized_fields(body: bytes, max_chars: int) -> list[dict[str, str]]:
    """The fields holding a number token longer than ``max_chars``: each such token becomes
    a marked string, never a number, and the parsed body is searched for the marks."""
    token = re.compile(rb"(%s)|[%s]{%d,}" % (_STRING, re.escape(_NUMBER_CHARS), max_chars + 1))

    def mark(m: re.Match[bytes]) -> bytes:
        return m.group(1) or b'"\\u0000oversized number:%d"' % len(m.group())

    try:
        doc = json.loads(token.sub(mark, body))
    except ValueError:
        return []
    found: list[dict[str, str]] = []

    def visit(obj: Any, path: str) -> None:
        if isinstance(obj, str) and obj.startswith(_MARK):
            found.append(
                {
                    "field": path or "body",
                    "message": f"a number of {obj[len(_MARK) :]} characters; the server's "
                    f"max_json_number_chars is {max_chars}",
                }
            )
        elif isinstance(obj, dict):
            for k, v in obj.items():
                visit(v, f"{path}.{k}" if path else str(k))
        elif isinstance(obj, list):
            for i, v in enumerate(obj):
                visit(v, f"{path}[{i}]")

    visit(doc, "")
    return found


def check_json(body: bytes, max_depth: int, max_number_chars: int) -> None:
    """Raise :class:`JsonLimitError` when ``body`` nests deeper than ``max_depth`` or holds a
    number token longer than ``max_number_chars``. A body that is not JSON may pass: the
    route's own parser reports it."""
    depth, longest = scan(body)
    if depth > max_depth:
        raise JsonLimitError(
            "max_json_depth",
            max_depth,
            depth,
            [
                {
                    "field": "body",
                    "message": f"nested {depth} deep; the server's max_json_depth is {max_depth}",
                }
            ],
        )
    if longest > max_number_chars:
        errors = _oversized_fields(body, max_number_chars) or [
            {
                "field": "body",
                "message": f"a number of {longest} characters; the server's "
                f"max_json_number_chars is {max_number_chars}",
            }
        ]
        raise JsonLimitError("max_json_number_chars", max_number_chars, longest, errors)
