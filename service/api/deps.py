"""Dependencies of the routes: the service state and the caller's owner name."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request

from cem_service.api.problems import Problem
from cem_service.settings import Settings
from cem_service.store import JobStore
from cem_service.supervisor import Supervisor
from cem_service.tokens import ANONYMOUS, TokenStore

__all__ = ["Owner", "ServiceState", "State", "current_owner", "get_state"]


@dataclass
class ServiceState:
    settings: Settings
    store: JobStore
    tokens: TokenStore
    supervisor: Supervisor
    auth_required: bool  # fixed at start-up (cem_service.api.app.auth_mode)


def get_state(request: Request) -> ServiceState:
    state: ServiceState = request.app.state.cem
    return state


State = Annotated[ServiceState, Depends(get_state)]


def current_owner(request: Request, state: State) -> str:
    """The owner of the bearer token; ``anonymous`` on a server started without
    authentication (the mode never changes while it runs: a revoked last token gives 401)."""
    if not state.auth_required:
        return ANONYMOUS
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    owner = state.tokens.owner_of(token.strip()) if scheme.lower() == "bearer" else None
    if owner is None:
        raise Problem(
            401,
            "unauthorized",
            "Unauthorized",
            "send 'Authorization: Bearer <token>' (make one with 'cem token create')",
            headers={"WWW-Authenticate": 'Bearer realm="cem"'},
        )
    return owner


Owner = Annotated[str, Depends(current_owner)]
