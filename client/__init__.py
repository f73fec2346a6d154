"""Python client of the CEM job service (OGC API – Processes – Part 1: Core 1.0).

    from cem_client import CemClient

    with CemClient("http://127.0.0.1:8000", token="...") as cem:
        job = cem.submit("uniaxial.json")
        cem.wait(job.job_id)                       # progress bar; raises JobFailed/JobDismissed
        cem.download(job.job_id, path="run.h5")    # resumes, verifies sha256
        curve = cem.ph_curve(job.job_id)           # numpy arrays height [cm], load [dyn/cm]
        table = cem.sweep("uniaxial.json", {"contacts.element_element.cohesion": [5e4, 1e5]})
        report = cem.converge("rebound", ["restitution"], tol="1%")   # as cem converge --json

The token goes only to the origin (scheme, host, port) of the base URL: hrefs, ``next``
links and redirects that lead elsewhere are followed without it.

:class:`AsyncCemClient` has the same methods as coroutines. The errors are drawn as a tree in
:mod:`cem_client.errors`. This package never imports the service, and needs ``cem_core``
only to accept a ``Case`` object (any object with ``model_dump``).
"""

from cem_client._async import AsyncCemClient, AsyncJobs, AsyncResults, AsyncStudies
from cem_client._base import RetryPolicy
from cem_client._sync import CemClient, Jobs, Results, Studies
from cem_client.errors import (
    APIConnectionError,
    APIStatusError,
    APITimeoutError,
    BadRequest,
    CemClientError,
    Conflict,
    DownloadCorrupt,
    Forbidden,
    Gone,
    InvalidCase,
    JobDismissed,
    JobError,
    JobFailed,
    NoSuchJob,
    NotFound,
    PayloadTooLarge,
    RateLimited,
    ResultNotReady,
    ServerError,
    Unauthorized,
    WaitTimeout,
)
from cem_client.models import (
    Job,
    JobList,
    JobStatus,
    Link,
    OutputRef,
    Peak,
    PHCurve,
    Problem,
    StudyResult,
)

__version__ = "0.1.0"

__all__ = [
    "APIConnectionError",
    "APIStatusError",
    "APITimeoutError",
    "AsyncCemClient",
    "AsyncJobs",
    "AsyncResults",
    "AsyncStudies",
    "BadRequest",
    "CemClient",
    "CemClientError",
    "Conflict",
    "DownloadCorrupt",
    "Forbidden",
    "Gone",
    "InvalidCase",
    "Job",
    "JobDismissed",
    "JobError",
    "JobFailed",
    "JobList",
    "JobStatus",
    "Jobs",
    "Link",
    "NoSuchJob",
    "NotFound",
    "OutputRef",
    "PHCurve",
    "PayloadTooLarge",
    "Peak",
    "Problem",
    "RateLimited",
    "ResultNotReady",
    "Results",
    "RetryPolicy",
    "ServerError",
    "Studies",
    "StudyResult",
    "Unauthorized",
    "WaitTimeout",
    "__version__",
]
