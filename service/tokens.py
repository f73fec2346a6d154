"""Bearer tokens: created by ``cem token create``, stored as sha256, compared in constant time.

A token is shown once, when it is made; the table holds only ``sha256(token)``. Checking a
presented token hashes it and compares that digest with *every* stored digest through
:func:`hmac.compare_digest`, so the time taken does not depend on which digest matched.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import threading
import time

from cem_service.db import Database

__all__ = ["ANONYMOUS", "TokenStore"]

ANONYMOUS = "anonymous"
PREFIX = "cem_"


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


class TokenStore:
    """Tokens of one data directory, cached in memory and re-read every ``refresh_s``."""

    def __init__(self, db: Database, refresh_s: float = 2.0) -> None:
        self.db = db
        self.refresh_s = refresh_s
        self._lock = threading.Lock()
        self._cache: list[tuple[str, str]] = []
        self._loaded_at = float("-inf")

    def create(self, *, owner: str, label: str = "") -> str:
        """Make a new token for ``owner`` and return it (the only time it is visible)."""
        if not owner or owner == ANONYMOUS:
            raise ValueError(f"owner must be a non-empty name other than {ANONYMOUS!r}")
        token = PREFIX + secrets.token_urlsafe(32)
        with self.db.write() as conn:
            conn.execute(
                "INSERT INTO tokens (hash, owner, label, created) VALUES (?, ?, ?, ?)",
                (_digest(token), owner, label, time.time()),
            )
        self._loaded_at = float("-inf")
        return token

    def revoke_owner(self, owner: str) -> int:
        with self.db.write() as conn:
            n = conn.execute("DELETE FROM tokens WHERE owner = ?", (owner,)).rowcount
        self._loaded_at = float("-inf")
        return int(n)

    def _entries(self) -> list[tuple[str, str]]:
        with self._lock:
            if time.monotonic() - self._loaded_at > self.refresh_s:
                rows = self.db.read().execute("SELECT hash, owner FROM tokens").fetchall()
                self._cache = [(r["hash"], r["owner"]) for r in rows]
                self._loaded_at = time.monotonic()
            return self._cache

    def any(self) -> bool:
        """True when at least one token exists: the server then requires one on every job call."""
        return bool(self._entries())

    def owner_of(self, token: str) -> str | None:
        """The owner of ``token``, or None. Compares against every digest (no early exit)."""
        presented = _digest(token)
        found: str | None = None
        for digest, owner in self._entries():
            if hmac.compare_digest(presented, digest):
                found = owner
        return found
