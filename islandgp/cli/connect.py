"""The flags that say how a process joins Zenoh, and the job spec file every command reads."""

from __future__ import annotations

import argparse

from islandgp.cli.options import add, read_json_file
from islandgp.common.errors import SettingsError
from islandgp.common.settings import JobSpec, parse_settings
from islandgp.wire.session import ZenohSettings


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    """Flags that say how a process joins the Zenoh network (see docs/islands.md: Connecting)."""
    g = p.add_argument_group("Zenoh")
    add(
        g,
        "--connect",
        action="append",
        help="Zenoh endpoint to connect to, e.g. tcp/HOST:7447 (repeatable; env: comma-separated)",
    )
    add(
        g,
        "--listen",
        action="append",
        help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)",
    )
    add(
        g,
        "--mode",
        choices=["peer", "client", "router"],
        help="Zenoh mode (default: client with --connect only, else peer)",
    )
    add(g, "--multicast", action="store_true", help="enable multicast scouting")
    add(g, "--tls-root-ca", metavar="FILE", help="CA certificate that signed the router's (TLS)")
    add(g, "--tls-cert", metavar="FILE", help="own certificate (a router's, or mTLS client's)")
    add(g, "--tls-key", metavar="FILE", help="private key of --tls-cert")
    add(g, "--tls-mtls", action="store_true", help="mutual TLS: require client certificates")
    add(g, "--user", help="Zenoh user/password authentication: user")
    add(g, "--password", help="Zenoh user/password authentication: password")
    add(
        g,
        "--credentials-file",
        metavar="FILE",
        help="router side: file of user:password lines",
    )
    add(
        g,
        "--zenoh-users",
        type=users,
        metavar="USER:PASSWORD,...",
        help="router side: the users who may connect (the user 'coordinator' may also send "
        "control messages and assignments; the others are workers)",
    )


def zenoh_settings(
    args: argparse.Namespace, mode: str | None = None, listen: list[str] | None = None
) -> ZenohSettings:
    """ZenohSettings from the flags of add_zenoh_args; `mode` and `listen` are defaults
    for commands that have their own (a router)."""
    connect = args.connect or []
    listen = args.listen or listen or []
    mode = args.mode or mode or ("client" if connect and not listen else "peer")
    return parse_settings(
        ZenohSettings,
        {
            "mode": mode,
            "connect": connect,
            "listen": listen,
            "multicast": bool(args.multicast),
            "tls_root_ca": args.tls_root_ca,
            "tls_certificate": args.tls_cert,
            "tls_private_key": args.tls_key,
            "tls_mtls": bool(args.tls_mtls),
            "user": args.user,
            "password": args.password,
            "credentials_file": args.credentials_file,
            "users": args.zenoh_users,
        },
    )


def users(text: str) -> dict[str, str]:
    """user:password,user:password"""
    out = {}
    for item in text.split(","):
        user, sep, password = item.strip().partition(":")
        if not sep or not user or not password:
            raise argparse.ArgumentTypeError("expected USER:PASSWORD,USER:PASSWORD")
        out[user] = password
    return out


def load_job_file(path: str) -> JobSpec:
    """A job spec file (as POST /api/v1/jobs takes), or one line naming the fault."""
    data = read_json_file(path, "a job spec")
    try:
        return parse_settings(JobSpec, data)
    except SettingsError as exc:
        raise SettingsError(f"{path}: {exc}") from None
