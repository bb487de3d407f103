"""The one helper that turns `ZenohSettings` into a `zenoh.Config` for every process.

- peer mode with explicit endpoints on one machine (what `islandgp evolve --islands`
  uses: each island listens on its own loopback port and connects to the others);
- client mode to a router across machines (`--connect tcp/HOST:7447`);
- router mode for the coordinator's own session (`--zenoh-listen tcp/0.0.0.0:7447`);
- multicast scouting off unless asked for;
- Zenoh's own TLS (and mTLS) and user/password authentication when configured.

Sessions must be closed before the interpreter exits (eclipse-zenoh 1.10 hangs on exit
while a callback subscriber is declared): use `with open_session(settings) as s:`.
"""

from __future__ import annotations

import json
from typing import Literal

import zenoh
from pydantic import Field, field_validator, model_validator

from islandgp.common.errors import IslandGPError
from islandgp.common.settings import FrozenModel


class ZenohError(IslandGPError, ConnectionError):
    """Zenoh could not be joined (port busy, router unreachable, bad credentials); the
    message names the endpoints and the reason in one line."""


class ZenohSettings(FrozenModel):
    """How a process joins the Zenoh network (one helper turns this into a zenoh.Config)."""

    mode: Literal["peer", "client", "router"] = Field("peer")
    connect: list[str] = Field(default_factory=list, description="endpoints to connect to")
    listen: list[str] = Field(default_factory=list, description="endpoints to listen on")
    multicast: bool = Field(False, description="multicast scouting (off unless asked for)")
    tls_root_ca: str | None = Field(None, description="CA certificate file (TLS)")
    tls_certificate: str | None = Field(None, description="own certificate (TLS listen / mTLS)")
    tls_private_key: str | None = Field(None, description="own private key (TLS listen / mTLS)")
    tls_mtls: bool = Field(False, description="require client certificates (mTLS)")
    user: str | None = Field(None, description="user/password authentication: user")
    password: str | None = Field(None, description="user/password authentication: password")
    credentials_file: str | None = Field(
        None, description="router side: file of user:password lines"
    )
    lease_ms: int = Field(3000, ge=500, description="link lease: how fast a frozen peer is lost")
    connect_timeout_ms: int = Field(
        10000, ge=0, description="client: how long to keep trying to reach the router at start"
    )

    @field_validator("connect", "listen")
    @classmethod
    def _endpoints(cls, value: list[str]) -> list[str]:
        for ep in value:
            proto, sep, rest = ep.partition("/")
            if not sep or proto not in ("tcp", "udp", "tls", "quic", "unixsock-stream", "ws"):
                raise ValueError(f"endpoint {ep!r} must look like tcp/HOST:PORT or tls/HOST:PORT")
        return value

    @model_validator(mode="after")
    def _auth_pairs(self) -> ZenohSettings:
        if (self.user is None) != (self.password is None):
            raise ValueError("user and password must be given together")
        if self.mode == "client" and not self.connect:
            raise ValueError("client mode needs at least one connect endpoint")
        return self


def make_config(settings: ZenohSettings) -> zenoh.Config:
    cfg = zenoh.Config()

    def put(path: str, value) -> None:
        cfg.insert_json5(path, json.dumps(value))

    put("mode", settings.mode)
    put("connect/endpoints", settings.connect)
    put("listen/endpoints", settings.listen)
    put("scouting/multicast/enabled", settings.multicast)
    put("scouting/delay", 0)
    put("transport/link/tx/lease", settings.lease_ms)
    put("connect/timeout_ms", {"router": -1, "peer": -1, "client": settings.connect_timeout_ms})
    put(
        "connect/retry",
        {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 1.5},
    )
    tls: dict[str, object] = {}
    if settings.tls_root_ca:
        tls["root_ca_certificate"] = settings.tls_root_ca
    if settings.tls_certificate:
        side = "listen" if settings.mode == "router" else "connect"
        tls[f"{side}_certificate"] = settings.tls_certificate
        tls[f"{side}_private_key"] = settings.tls_private_key
    if settings.tls_mtls:
        tls["enable_mtls"] = True
    for name, value in tls.items():
        put(f"transport/link/tls/{name}", value)
    if settings.user is not None:
        put("transport/auth/usrpwd/user", settings.user)
        put("transport/auth/usrpwd/password", settings.password)
    if settings.credentials_file:
        put("transport/auth/usrpwd/dictionary_file", settings.credentials_file)
    return cfg


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """Open a session (a context manager: `with open_session(s) as session:`); a failure
    is a ZenohError naming the endpoints."""
    try:
        return zenoh.open(make_config(settings))
    except zenoh.ZError as exc:
        raise ZenohError(_explain(settings, exc)) from None


def _explain(settings: ZenohSettings, exc: Exception) -> str:
    text = " ".join(str(exc).split())
    where = []
    if settings.listen:
        where.append("listen on " + ", ".join(settings.listen))
    if settings.connect:
        where.append("connect to " + ", ".join(settings.connect))
    if "Address already in use" in text or "AddrInUse" in text:
        reason = "the port is already in use"
    elif "Unable to connect" in text:
        reason = "unreachable, or the credentials were refused"
    else:
        reason = text[:300]
    return f"cannot {' and '.join(where) or 'open a Zenoh session'}: {reason}"
