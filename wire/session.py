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

import atexit
import ipaddress
import json
import os
import tempfile
from typing import Literal

import zenoh
from pydantic import Field, field_validator, model_validator

from islandgp.common.errors import IslandGPError, SettingsError
from islandgp.common.frozen_model import FrozenModel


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
    users: dict[str, str] | None = Field(
        None,
        description="router side: user -> password, instead of a credentials file (written "
        "to a private file for Zenoh)",
    )
    coordinator_users: list[str] = Field(
        default_factory=lambda: ["coordinator"],
        description="router side: the users that may send control messages and assignments; "
        "every other user is a worker (Zenoh access control)",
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
        if self.users is not None and self.credentials_file is not None:
            raise ValueError("give users or a credentials file, not both")
        return self

    @property
    def authenticates_clients(self) -> bool:
        """Sessions that connect to this one must prove who they are."""
        return bool(self.users or self.credentials_file or self.tls_mtls)

    @property
    def authenticated(self) -> bool:
        """This session proves who it is to those it connects to."""
        return self.user is not None or bool(self.tls_mtls and self.tls_certificate)

    def beyond_loopback(self) -> list[str]:
        """The endpoints that are not on this machine's loopback."""
        return [ep for ep in [*self.listen, *self.connect] if not is_loopback_endpoint(ep)]

    def check_exposure(self) -> None:
        """Refuse to listen or connect beyond loopback without authentication: on a
        network, anybody could otherwise join and speak for a worker or the coordinator
        (SettingsError naming the endpoint and what to add)."""
        for ep in self.listen:
            if not is_loopback_endpoint(ep) and not self.authenticates_clients:
                raise SettingsError(
                    f"refusing to listen on {ep} without Zenoh authentication: give the users "
                    "(--zenoh-users USER:PASSWORD,... or --credentials-file) or --tls-mtls"
                )
        for ep in self.connect:
            if not is_loopback_endpoint(ep) and not self.authenticated:
                raise SettingsError(
                    f"refusing to connect to {ep} without Zenoh authentication: give --user "
                    "and --password (ISLANDGP_PASSWORD), or a client certificate with --tls-mtls"
                )


def is_loopback_endpoint(endpoint: str) -> bool:
    """tcp/127.0.0.1:7447, tls/localhost:7448, tcp/[::1]:7447 and unix sockets are local."""
    proto, _, rest = endpoint.partition("/")
    if proto == "unixsock-stream":
        return True
    return is_loopback_host(rest.split("#", 1)[0].rsplit(":", 1)[0].strip("[]"))


def is_loopback_host(host: str) -> bool:
    """localhost, 127.x.y.z and ::1 are this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def access_control(workers: list[str]) -> dict:
    """Zenoh access control for a router whose users are authenticated: the worker users
    may neither put control messages nor send assignment queries (only a coordinator
    does either)."""
    return {
        "enabled": True,
        "default_permission": "allow",
        "rules": [
            {
                "id": "no-control",
                "messages": ["put", "delete"],
                "flows": ["ingress"],  # what they send; they still receive the coordinator's
                "permission": "deny",
                "key_exprs": ["islandgp/*/control/*"],
            },
            {
                "id": "no-assign",
                "messages": ["query"],
                "flows": ["ingress"],
                "permission": "deny",
                "key_exprs": ["islandgp/workers/*/assign"],
            },
        ],
        "subjects": [{"id": "workers", "usernames": workers}],
        "policies": [{"rules": ["no-control", "no-assign"], "subjects": ["workers"]}],
    }


def _usernames(settings: ZenohSettings) -> list[str]:
    if settings.users:
        return list(settings.users)
    if settings.credentials_file:
        try:
            with open(settings.credentials_file, encoding="utf-8") as fh:
                return [ln.split(":", 1)[0] for ln in fh if ":" in ln]
        except OSError as exc:
            raise SettingsError(
                f"{settings.credentials_file}: cannot read: {exc.strerror}"
            ) from None
    return []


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
    if settings.users:
        put("transport/auth/usrpwd/dictionary_file", _dictionary_file(settings.users))
    workers = [u for u in _usernames(settings) if u not in settings.coordinator_users]
    if settings.mode == "router" and workers:
        put("access_control", access_control(workers))
    return cfg


def _remove(path: str) -> None:
    if os.path.exists(path):
        os.remove(path)


def _dictionary_file(users: dict[str, str]) -> str:
    """A private file of user:password lines for Zenoh (removed when the process ends)."""
    fd, path = tempfile.mkstemp(prefix="islandgp-zenoh-users-")
    with os.fdopen(fd, "w") as fh:  # mkstemp makes it readable by this user only
        fh.writelines(f"{u}:{p}\n" for u, p in users.items())
    atexit.register(_remove, path)
    return path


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
