"""The flags that say how a process joins Zenoh, and the job spec file every command reads."""

from __future__ import annotations

import argparse

from islandgp.cli.options import SHARED, add, read_json_file
from islandgp.common.errors import SettingsError
from islandgp.common.settings import JobSpec, parse_settings
from islandgp.wire.session import ZenohSettings


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    """Flags that say how a process joins the Zenoh network (see docs/islands.md: Connecting)."""
    g = p.add_argument_group("Zenoh")

    def shared(*flags: str, **kw) -> None:  # one concept in every command: ISLANDGP_<FLAG>
        add(g, *flags, env=SHARED, **kw)

    shared(
        "--connect",
        action="append",
        help="Zenoh endpoint to connect to, e.g. tcp/HOST:7447 (repeatable; env: comma-separated)",
    )
    shared(
        "--listen",
        action="append",
        help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)",
    )
    shared(
        "--mode",
        choices=["peer", "client", "router"],
        help="Zenoh mode (default: client with --connect only, else peer)",
    )
    shared("--multicast", action="store_true", help="enable multicast scouting")
    shared("--tls-root-ca", metavar="FILE", help="CA certificate that signed the router's (TLS)")
    shared("--tls-cert", metavar="FILE", help="own certificate (a router's, or mTLS client's)")
    shared("--tls-key", metavar="FILE", help="private key of --tls-cert")
    shared("--tls-mtls", action="store_true", help="mutual TLS: require client certificates")
    shared("--user", help="Zenoh user/password authentication: user")
    shared("--password", help="Zenoh user/password authentication: password")
    shared(
        "--credentials-file",
        metavar="FILE",
        help="router side: file of user:password lines",
    )
    shared(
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


def add_config_arg(p: argparse.ArgumentParser, help: str) -> None:
    """--config JOB.json, the job spec of every command that takes one (--job-file, the old
    spelling of island and run, still works)."""
    add(p, "--config", metavar="JOB.json", env=False, help=help)
    p.add_argument("--job-file", dest="config", help=argparse.SUPPRESS)


def load_job_file(path: str) -> JobSpec:
    """A job spec file (as POST /api/v1/jobs takes), or one line naming the fault."""
    data = read_json_file(path, "a job spec")
    try:
        return parse_settings(JobSpec, data)
    except SettingsError as exc:
        raise SettingsError(f"{path}: {exc}") from None
