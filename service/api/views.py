"""Job records to OGC documents (statusInfo, result manifests) and conditional-request helpers."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from typing import Any

from cem_service.store import JobRecord

__all__ = ["etag_matches", "iso", "public_manifest", "public_message", "status_etag", "status_info"]

PROCESS_ID = "cem-simulation"
# absolute paths: quoted (spaces allowed), or bare words not inside a word ("cm/s", "1/2")
_QUOTED_PATH = re.compile(r"""(['"])(/[^'"\n]*/[^'"\n]*)\1""")
_BARE_PATH = re.compile(r"(?<![\w.~-])/(?:[^\s/'\"(),:;]+/)+[^\s/'\"(),:;]*")


def public_message(job: JobRecord) -> str:
    """The job's message without server paths: a path under the job's own directory
    (``work/<job>.<attempt>/``, ``results/<job>/<attempt>/``) becomes its name there, any
    other absolute path its last part."""

    def relative(path: str) -> str:
        parts = [p for p in path.split("/") if p]
        for i, part in enumerate(parts):
            if part == job.id or part.startswith(job.id + "."):
                rest = parts[i + 1 :]
                if part == job.id and rest and rest[0].isdigit():  # results/<job>/<attempt>
                    rest = rest[1:]
                return "/".join(rest) or parts[-1]
        return parts[-1] if parts else path

    text = _QUOTED_PATH.sub(lambda m: m[1] + relative(m[2]) + m[1], job.message or "")
    return _BARE_PATH.sub(lambda m: relative(m[0]), text)


def iso(t: float | None) -> str | None:
    if t is None:
        return None
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def status_info(job: JobRecord) -> dict[str, Any]:
    base = f"/jobs/{job.id}"
    links = [
        {"href": base, "rel": "self", "type": "application/json", "title": "Job status"},
        {
            "href": f"{base}/events",
            "rel": "monitor",
            "type": "text/event-stream",
            "title": "Status and progress as server-sent events",
        },
        {"href": f"/processes/{job.process_id}", "rel": "up", "type": "application/json"},
    ]
    if job.parent is not None:
        links.append(
            {
                "href": f"/jobs/{job.parent}",
                "rel": "collection",
                "type": "application/json",
                "title": "The study this job is a member of",
            }
        )
    if job.is_study:
        links.append(
            {
                "href": f"{base}/members",
                "rel": "item",
                "type": "application/json",
                "title": "The study's member jobs",
            }
        )
    if job.status == "successful":
        links.append(
            {
                "href": f"{base}/results",
                "rel": "http://www.opengis.net/def/rel/ogc/1.0/results",
                "type": "application/json",
                "title": "Results",
            }
        )
    info = {
        "jobID": job.id,
        "processID": job.process_id,
        "type": "process",
        "status": job.status,
        "message": public_message(job),
        "created": iso(job.created),
        "started": iso(job.started),
        "finished": iso(job.finished),
        "updated": iso(job.updated),
        "progress": job.progress,
        "attempt": job.attempt,
        "failure": job.failure,
        "parentID": job.parent,
        "member": job.member,
        "members": job.members,
        "links": links,
    }
    return {k: v for k, v in info.items() if v is not None}  # OGC dates are never null


def status_etag(job: JobRecord) -> str:
    return f'"{job.id}.{job.version}"'


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """RFC 9110 §13.1.2 weak comparison of ``If-None-Match`` against ``etag``."""
    if not if_none_match:
        return False
    if if_none_match.strip() == "*":
        return True
    bare = etag.removeprefix("W/")
    return any(tag.strip().removeprefix("W/") == bare for tag in if_none_match.split(","))


def public_manifest(job: JobRecord) -> dict[str, Any]:
    """The results document: ``{output: {href, type, size, sha256, alternates}}``."""
    out: dict[str, Any] = {}
    for name, entry in (job.manifest or {}).items():
        out[name] = {
            "href": f"/jobs/{job.id}/results/{name}",
            "type": entry["type"],
            "size": entry["size"],
            "sha256": entry["sha256"],
            "alternates": [
                {"type": a["type"], "size": a["size"], "sha256": a["sha256"]}
                for a in entry.get("alternates", [])
            ],
        }
    return out
