"""The FastAPI application: wiring only (state, lifespan, routers, error handlers)."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi

from cem_service.api import routes_core, routes_jobs, routes_results, routes_studies, ui
from cem_service.api.deps import ServiceState
from cem_service.api.middleware import BodyGuard, HostGuard, ProblemGuard, is_loopback
from cem_service.api.problems import document_problems, install
from cem_service.db import Database
from cem_service.settings import Settings
from cem_service.store import JobStore
from cem_service.supervisor import Supervisor
from cem_service.tokens import TokenStore

__all__ = ["BindRefused", "build_state", "check_bind", "create_app"]

log = logging.getLogger("cem_service")
# what a page of an allowed origin may send and read (CORS); credentials are never included
CORS_REQUEST_HEADERS = (
    "Authorization",
    "Content-Type",
    "Idempotency-Key",
    "Prefer",
    "If-None-Match",
    "If-Range",
    "Range",
    "Last-Event-ID",
)
CORS_RESPONSE_HEADERS = (
    "Location",
    "ETag",
    "Preference-Applied",
    "Idempotent-Replayed",
    "Retry-After",
    "Repr-Digest",
    "Content-Range",
    "Accept-Ranges",
)


class BindRefused(RuntimeError):
    """No token is configured and the host is not a loopback address."""


def check_bind(settings: Settings, tokens: TokenStore) -> None:
    if not is_loopback(settings.host) and not tokens.any():
        raise BindRefused(
            f"refusing to listen on {settings.host}: no bearer token is configured. "
            f"Create one with 'cem token create --owner NAME --data-dir {settings.data_dir}', "
            "or bind to 127.0.0.1."
        )


def auth_mode(settings: Settings, tokens: TokenStore) -> str:
    """The authentication mode, decided once at start-up (:attr:`Settings.auth`): revoking
    the last token later leaves callers unauthorized, never anonymous."""
    mode = settings.auth or ("tokens" if tokens.any() else "none")
    if mode not in ("tokens", "none"):
        raise BindRefused(f"CEM_AUTH must be 'tokens' or 'none', not {mode!r}")
    if mode == "none" and not is_loopback(settings.host):
        raise BindRefused(
            f"refusing to listen on {settings.host} without authentication (CEM_AUTH=none): "
            "bind to 127.0.0.1 or use tokens"
        )
    if mode == "none" and "*" in settings.cors_origins:
        raise BindRefused(
            "refusing CEM_CORS_ORIGINS='*' without authentication (CEM_AUTH=none): every web "
            "page could read and submit jobs; name the origins, or use tokens"
        )
    return mode


def build_state(settings: Settings) -> ServiceState:
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    db = Database(settings.db_path)
    store = JobStore(db)
    tokens = TokenStore(db)
    check_bind(settings, tokens)
    auth = auth_mode(settings, tokens)
    if settings.executor == "dask":
        from cem_service.dask_executor import DaskExecutor

        executor: Any = DaskExecutor(settings)
    else:
        from cem_service.executors import LocalExecutor

        executor = LocalExecutor(settings)
    return ServiceState(
        settings=settings,
        store=store,
        tokens=tokens,
        supervisor=Supervisor(settings, store, executor),
        auth_required=auth == "tokens",
    )


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service app; the supervisor starts with the app's lifespan and stops with it."""
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state = build_state(settings)
        app.state.cem = state
        routes_core.process_description()  # import cem_core now, not on the first request
        state.supervisor.start()
        log.info(
            "cem service: data dir %s, executor %s, %d workers",
            settings.data_dir,
            settings.executor,
            settings.workers,
        )
        try:
            yield
        finally:
            state.supervisor.stop()
            state.store.db.close()

    from cem_service import __version__

    app = FastAPI(
        title="cem job service",
        version=__version__,
        lifespan=lifespan,
        description="OGC API - Processes - Part 1: Core 1.0 for CEM cases, with "
        "Idempotency-Key, ETags, server-sent events, /health, /ready.",
    )
    install(app)
    # the last added is the outermost: ProblemGuard sees every answer, then the Host check,
    # the web page for a browser, CORS and the body limits run before any route
    app.add_middleware(
        BodyGuard,
        max_bytes=settings.max_body_bytes,
        max_depth=settings.max_json_depth,
        max_number_chars=settings.max_json_number_chars,
    )
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "HEAD", "POST", "DELETE"],
            allow_headers=list(CORS_REQUEST_HEADERS),
            expose_headers=list(CORS_RESPONSE_HEADERS),
            max_age=600,
        )
    app.add_middleware(ui.HtmlPages)
    app.add_middleware(HostGuard, allowed=settings.allowed_hosts)
    app.add_middleware(ProblemGuard)
    app.include_router(routes_core.router)
    app.include_router(routes_studies.router)  # before the generic /processes/{id}/execution
    app.include_router(routes_jobs.router)
    app.include_router(routes_results.router)
    app.include_router(ui.router)
    ui.mount(app)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document, with the Case schema as the body of ``inputs.case``."""
    if app.openapi_schema:
        return app.openapi_schema
    doc = get_openapi(
        title=app.title, version=app.version, description=app.description, routes=app.routes
    )
    try:
        from cem_core import Case

        case = Case.model_json_schema(ref_template="#/components/schemas/{model}")
    except ImportError:
        case = None
    if case is not None:
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        for name, sub in case.pop("$defs", {}).items():
            schemas.setdefault(name, sub)
        schemas["Case"] = case
        inputs = schemas.get("ExecuteInputs", {}).get("properties", {})
        if "case" in inputs:
            inputs["case"] = {"$ref": "#/components/schemas/Case"}
    document_problems(doc)
    app.openapi_schema = doc
    return doc
