"""Shared dependencies: the coordinator, and the bearer-token checks."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from islandgp.coordinator.service import Coordinator

bearer = HTTPBearer(auto_error=False)


# The dependencies are `async def`: they never block, and a plain `def` would cost each
# request a hop through the thread pool per dependency.


async def get_coordinator(request: Request) -> Coordinator:
    return request.app.state.coordinator


CoordinatorDep = Annotated[Coordinator, Depends(get_coordinator)]


def _check(coordinator: Coordinator, creds: HTTPAuthorizationCredentials | None) -> None:
    token = coordinator.settings.token
    if token is None:
        return
    if creds is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing bearer token",
            headers={"WWW-Authenticate": "Bearer"},
        )
    if not secrets.compare_digest(creds.credentials.encode(), token.encode()):
        raise HTTPException(status.HTTP_403_FORBIDDEN, "wrong token")


async def require_writer(
    coordinator: CoordinatorDep,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer)],
):
    _check(coordinator, creds)


async def require_reader(coordinator: CoordinatorDep, request: Request):
    """Reads are open by default (so the OpenAPI document declares no security for them);
    with closed reads the same bearer token is checked, from the `Authorization` header
    or, for clients that cannot set headers (a browser's EventSource), from an
    `access_token` query parameter (RFC 6750, section 2.3)."""
    if coordinator.settings.open_reads:
        return
    scheme, _, value = request.headers.get("authorization", "").partition(" ")
    if not (scheme.lower() == "bearer" and value):
        value = request.query_params.get("access_token", "")
    creds = HTTPAuthorizationCredentials(scheme="Bearer", credentials=value) if value else None
    _check(coordinator, creds)
