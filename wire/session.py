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

import zenoh
from islandgp.common.settings import ZenohSettings

KEY_ROOT = "islandgp"


def key(job: str, kind: str, island: int | str) -> str:
    """Key expression `islandgp/<job>/<kind>/<island>` (kind: migrants, stats, ...)."""
    return f"{KEY_ROOT}/{job}/{kind}/{island}"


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
    tls = {}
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
    """Open a session (a context manager: `with open_session(s) as session:`)."""
    return zenoh.open(make_config(settings))
