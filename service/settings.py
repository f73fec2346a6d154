"""Typed settings of the job service.

Every field can be set from the environment as ``CEM_<FIELD>`` (upper case), and the
``cem serve`` options override the few that users change most. Units are in the names:
``_s`` seconds, ``_bytes`` bytes.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

__all__ = ["Limits", "Settings", "SettingsError"]


class SettingsError(ValueError):
    """A setting that cannot be used; the message names it (field, variable) and its limit."""


# fields whose zero would stall the server (a lease that expires at once, a busy tick)
_POSITIVE = ("lease_s", "poll_s")


def _check_numbers(obj: Any, prefix: str, skip: tuple[str, ...] = ()) -> None:
    """Every number field of ``obj`` is >= 0 (> 0 for :data:`_POSITIVE`); none is meaningful
    below that, and a negative count or duration would be taken as written."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name in skip or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        positive = f.name in _POSITIVE
        if value < 0 or (positive and value == 0):
            limit = "greater than 0" if positive else "of at least 0"
            raise SettingsError(
                f"{f.name}: expected a number {limit}; got {value:g} ({prefix}{f.name.upper()})"
            )


@dataclass(frozen=True)
class Limits:
    """Per-job resource limits enforced on the worker subprocess (0 = no limit)."""

    memory_bytes: int = 4 * 1024**3  # RLIMIT_AS; keep >= 512 MiB or llvmlite fails to load
    cpu_s: int = 6 * 3600  # RLIMIT_CPU, counted from the start of the run (kernels loaded)
    output_bytes: int = 8 * 1024**3  # RLIMIT_FSIZE: largest single file a job may write
    wall_s: float = 12 * 3600.0  # the run is stopped after this long (compiling not counted)
    warmup_s: float = 3600.0  # loading or compiling the job's kernels may take this long
    nice: int = 10  # workers yield the CPU to the API and the supervisor (os.nice increment)

    def __post_init__(self) -> None:
        _check_numbers(self, "CEM_LIMIT_", skip=("nice",))  # a negative nice raises priority

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Settings:
    """Everything the store, the supervisor and the API need to know."""

    data_dir: Path = Path("cem-data")
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int = 1  # concurrent jobs on this server (local executor)
    executor: Literal["local", "dask"] = "local"
    # how callers are authenticated, fixed for the server's life: "tokens" (a bearer token on
    # every request) or "none" (every caller is the anonymous owner; loopback only); unset:
    # "tokens" when a token exists at start-up, else "none"
    auth: Literal["tokens", "none"] | None = None
    scheduler: str | None = None  # Dask scheduler address; None starts a LocalCluster
    numba_threads: int = 0  # NUMBA_NUM_THREADS of each worker; 0: cores // workers
    # Numba cache: unset, the one `cem run` uses (NUMBA_CACHE_DIR, else ~/.cache/cem/numba;
    # a subdirectory per version of the kernels), so the CLI and the server compile once
    numba_cache_root: Path | None = None  # a root of one subdirectory per cem version
    numba_cache_dir: Path | None = None  # one exact cache directory instead of one per version
    fork_server: bool = True  # fork each job's process from a pre-imported interpreter
    warm_spares: bool = True  # without the fork server: keep a pre-imported worker ready
    prime: bool = True  # compile the examples' step builds in the background while no job runs
    # durability
    lease_s: float = 15.0  # a running job's lease; renewed every lease_s / 3
    max_attempts: int = 3  # crashed attempts before a job fails with worker_lost
    retry_backoff_s: float = 0.5  # a crashed job waits 0.5 s, 1 s, 2 s ... before its retry
    poll_s: float = 0.1  # supervisor tick
    live_interval_s: float = (
        1.0  # a running job's live view (GET /jobs/{id}/live) is rewritten at most this often
    )
    stop_grace_s: float = 3.0  # cancel file -> SIGTERM -> SIGKILL, each after this long
    # quotas
    max_body_bytes: int = 2 * 1024**2
    max_elements: int = 200_000  # elements of one case (checked before building the scene)
    max_element_steps: int = 5 * 10**9  # elements x steps of one case
    max_output_bytes: int = 4 * 1024**3  # estimated output size of one case
    max_active_jobs_per_owner: int = 8  # accepted + running (a study counts once)
    max_study_members: int = 64  # member runs of one cem-sweep or cem-converge
    retry_after_s: int = 5
    # request bodies, checked before they are parsed (422): nesting and number-token length
    max_json_depth: int = 32
    max_json_number_chars: int = 64
    # HTTP: names a no-token server answers besides loopback ones (DNS rebinding guard), and
    # the origins allowed cross-origin access (CORS; none by default). Comma-separated in env.
    allowed_hosts: tuple[str, ...] = ()
    cors_origins: tuple[str, ...] = ()
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        _check_numbers(self, "CEM_")

    @property
    def threads_per_worker(self) -> int:
        if self.numba_threads > 0:
            return self.numba_threads
        return max(1, (os.cpu_count() or 1) // max(1, self.workers))

    @property
    def db_path(self) -> Path:
        return self.data_dir / "jobs.sqlite3"

    @property
    def work_dir(self) -> Path:
        return self.data_dir / "work"

    @property
    def results_dir(self) -> Path:
        return self.data_dir / "results"

    def numba_cache_path(self, version: str) -> Path | None:
        """The configured Numba cache of cem ``version``, or None: the CLI's cache."""
        if self.numba_cache_dir is not None:
            return self.numba_cache_dir
        return None if self.numba_cache_root is None else self.numba_cache_root / version

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None, **overrides: Any) -> Settings:
        """Build settings from ``CEM_*`` variables, then apply non-None ``overrides``."""
        env = dict(os.environ if env is None else env)
        values: dict[str, Any] = {}
        limit_values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            raw = env.get(f"CEM_{f.name.upper()}")
            if raw is not None and f.name != "limits":
                values[f.name] = _convert(f"CEM_{f.name.upper()}", getattr(cls(), f.name), raw)
        for f in dataclasses.fields(Limits):
            raw = env.get(f"CEM_LIMIT_{f.name.upper()}")
            if raw is not None:
                limit_values[f.name] = _convert(f"CEM_LIMIT_{f.name.upper()}", f.default, raw)
        values.update({k: v for k, v in overrides.items() if v is not None})
        if limit_values:
            base = values.get("limits", Limits())
            values["limits"] = dataclasses.replace(base, **limit_values)
        for name in ("data_dir", "numba_cache_root", "numba_cache_dir"):
            if values.get(name) is not None:
                values[name] = Path(values[name])
        return cls(**values)


def _convert(variable: str, default: Any, raw: str) -> Any:
    """The value of environment ``variable`` (text ``raw``) as the type of its ``default``."""
    if isinstance(default, bool):
        return raw.lower() in ("1", "true", "yes", "on")
    if isinstance(default, int | float):
        kind, words = (int, "a whole number") if isinstance(default, int) else (float, "a number")
        try:
            return kind(raw)
        except ValueError:
            raise SettingsError(f"{variable}: expected {words}; got {raw!r}") from None
    if isinstance(default, Path):
        return Path(raw)
    if isinstance(default, tuple):
        return tuple(part.strip() for part in raw.split(",") if part.strip())
    return raw
