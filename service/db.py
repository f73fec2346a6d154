"""SQLite plumbing: one connection per thread, WAL, FULL sync, and ``BEGIN IMMEDIATE``.

The job table is the single source of truth of the service. Every read-then-write runs in
``BEGIN IMMEDIATE`` so two writers (the API and the supervisor, or two servers on one host)
never interleave; ``busy_timeout`` makes a writer wait instead of failing. ``synchronous=FULL``
makes a committed job survive a power loss. WAL needs every process on one host: never put
the data directory on NFS.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["Database"]

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    owner TEXT NOT NULL,
    process_id TEXT NOT NULL,
    status TEXT NOT NULL,
    case_json TEXT NOT NULL,
    request_hash TEXT NOT NULL,
    idem_key TEXT,
    cost_json TEXT NOT NULL DEFAULT '{}',
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    updated REAL NOT NULL,
    progress INTEGER NOT NULL DEFAULT 0,
    message TEXT NOT NULL DEFAULT '',
    failure TEXT,
    attempt INTEGER NOT NULL DEFAULT 0,
    crashes INTEGER NOT NULL DEFAULT 0,
    lease_owner TEXT,
    lease_expires REAL,
    not_before REAL,
    removed REAL,
    manifest_json TEXT,
    result_dir TEXT,
    version INTEGER NOT NULL DEFAULT 1
);
CREATE UNIQUE INDEX IF NOT EXISTS jobs_idem ON jobs(owner, idem_key) WHERE idem_key IS NOT NULL;
CREATE INDEX IF NOT EXISTS jobs_queue ON jobs(status, created);
CREATE INDEX IF NOT EXISTS jobs_owner ON jobs(owner, created);
CREATE TABLE IF NOT EXISTS attempts (
    job_id TEXT NOT NULL,
    attempt INTEGER NOT NULL,
    worker TEXT NOT NULL,
    started REAL NOT NULL,
    ended REAL,
    outcome TEXT,
    detail TEXT NOT NULL DEFAULT '',
    PRIMARY KEY (job_id, attempt)
);
-- when each owner last had a job claimed: the fair-share order of the queue
CREATE TABLE IF NOT EXISTS owner_turns (
    owner TEXT PRIMARY KEY,
    last_claim REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS tokens (
    hash TEXT PRIMARY KEY,
    owner TEXT NOT NULL,
    label TEXT NOT NULL DEFAULT '',
    created REAL NOT NULL
);
"""

# columns added after the first release: table -> [(name, declaration)]. A study (cem-sweep,
# cem-converge) is a parent job with ``members`` member jobs; each member names its
# ``parent`` and its index there (``member``). ``ran_on``: where an attempt ran (a Dask
# worker's address).
MIGRATIONS: dict[str, list[tuple[str, str]]] = {
    "jobs": [
        ("not_before", "REAL"),
        ("removed", "REAL"),
        ("parent", "TEXT"),
        ("member", "INTEGER"),
        ("members", "INTEGER"),
    ],
    "attempts": [("ran_on", "TEXT")],
}
INDEXES = "CREATE INDEX IF NOT EXISTS jobs_parent ON jobs(parent, member);"


class Database:
    """Thread-local connections to one SQLite file."""

    def __init__(self, path: Path, busy_timeout_s: float = 30.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.busy_timeout_s = busy_timeout_s
        self._local = threading.local()
        conn = self.connection()
        conn.executescript(SCHEMA)
        for table, added in MIGRATIONS.items():
            columns = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
            for name, decl in added:
                if name not in columns:
                    conn.execute(f"ALTER TABLE {table} ADD COLUMN {name} {decl}")
        conn.executescript(INDEXES)

    def connection(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(
                self.path,
                timeout=self.busy_timeout_s,
                isolation_level=None,
                check_same_thread=False,
            )
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute(f"PRAGMA busy_timeout={int(self.busy_timeout_s * 1000)}")
            self._local.conn = conn
        return conn

    @contextmanager
    def write(self) -> Iterator[sqlite3.Connection]:
        """A ``BEGIN IMMEDIATE`` transaction: committed on success, rolled back on error.

        A failed COMMIT (a full disk, a deferred constraint) may leave the transaction open;
        it is rolled back too, else every later ``BEGIN`` on this connection would fail."""
        conn = self.connection()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
            conn.execute("COMMIT")
        except BaseException:
            self._abandon(conn)
            raise

    def _abandon(self, conn: sqlite3.Connection) -> None:
        """Roll back an open transaction; drop the connection if even that fails."""
        if not conn.in_transaction:
            return
        try:
            conn.execute("ROLLBACK")
        except sqlite3.Error:
            conn.close()
            self._local.conn = None

    def read(self) -> sqlite3.Connection:
        """A connection for single-statement reads (each is its own snapshot)."""
        return self.connection()

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None
