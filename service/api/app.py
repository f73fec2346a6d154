"""The FastAPI application: wiring only (state, lifespan, routers, error handlers)."""

from __future__ import annotations

import ipaddress
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from cem_service.api import routes_core, routes_jobs, routes_results
from cem_service.api.deps import ServiceState
from cem_service.api.problems import BodyLimit, document_problems, install
from cem_service.db import Database
from cem_service.settings import Settings
from cem_service.store import JobStore
from cem_service.supervisor import Supervisor
from cem_service.tokens import TokenStore

__all__ = ["BindRefused", "build_state", "check_bind", "create_app"]

log = logging.getLogger("cem_service")


class BindRefused(RuntimeError):
    """No token is configured and the host is not a loopback address."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(settings: Settings, tokens: TokenStore) -> None:
    if not is_loopback(settings.host) and not tokens.any():
        raise BindRefused(
            f"refusing to listen on {settings.host}: no bearer token is configured. "
            f"Create one with 'cem token create --owner NAME --data-dir {settings.data_dir}', "
            "or bind to 127.0.0.1.")


def auth_mode(settings: Settings, tokens: TokenStore) -> str:
    """The authentication mode, decided once at start-up (:attr:`Settings.auth`): revoking
    the last token later leaves callers unauthorized, never anonymous."""
    mode = settings.auth or ("tokens" if tokens.any() else "none")
    if mode not in ("tokens", "none"):
        raise BindRefused(f"CEM_AUTH must be 'tokens' or 'none', not {mode!r}")
    if mode == "none" and not is_loopback(settings.host):
        raise BindRefused(
            f"refusing to listen on {settings.host} without authentication (CEM_AUTH=none): "
            "bind to 127.0.0.1 or use tokens")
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
    return ServiceState(settings=settings, store=store, tokens=tokens,
                        supervisor=Supervisor(settings, store, executor),
                        auth_required=auth == "tokens")


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service app; the supervisor starts with the app's lifespan and stops with it."""
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state = build_state(settings)
        app.state.cem = state
        routes_core.process_description()  # import cem_core now, not on the first request
        state.supervisor.start()
        log.info("cem service: data dir %s, executor %s, %d workers", settings.data_dir,
                 settings.executor, settings.workers)
        try:
            yield
        finally:
            state.supervisor.stop()
            state.store.db.close()

    from cem_service import __version__

    app = FastAPI(title="cem job service", version=__version__, lifespan=lifespan,
                  description="OGC API - Processes - Part 1: Core 1.0 for CEM cases, with "
                              "Idempotency-Key, ETags, server-sent events, /health, /ready.")
    install(app)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.include_router(routes_core.router)
    app.include_router(routes_jobs.router)
    app.include_router(routes_results.router)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app


def _openapi(app: FastAPI) -> dict[str, Any]:
    """FastAPI's document, with the Case schema as the body of ``inputs.case``."""
    if app.openapi_schema:
        return app.openapi_schema
    doc = get_openapi(title=app.title, version=app.version, description=app.description,
                      routes=app.routes)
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
