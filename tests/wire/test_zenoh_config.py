"""The Zenoh config helper, with real sessions: user/password and TLS between processes'
sessions on loopback, and the checks on endpoints."""

from __future__ import annotations

import subprocess
import time

import pytest
import zenoh

from islandgp.common.errors import SettingsError
from islandgp.common.settings import parse_settings
from islandgp.island.local_processes import free_ports
from islandgp.wire.session import ZenohError, ZenohSettings, make_config, open_session


def round_trip(server: ZenohSettings, client: ZenohSettings) -> bytes:
    """Open both, publish from the client, return what the server's subscriber got."""
    got: list[bytes] = []
    with open_session(server) as srv:
        sub = srv.declare_subscriber("islandgp/test/ping", zenoh.handlers.RingChannel(8))
        try:
            with open_session(client) as cli:
                pub = cli.declare_publisher("islandgp/test/ping")
                deadline = time.monotonic() + 10
                while not got and time.monotonic() < deadline:
                    pub.put(b"hello")
                    time.sleep(0.05)
                    while (s := sub.try_recv()) is not None:
                        got.append(s.payload.to_bytes())
                pub.undeclare()
        finally:
            sub.undeclare()
    return got[0] if got else b""


def test_user_password_authentication(tmp_path):
    """A client with the right user/password reaches the router; a wrong one is refused."""
    (port,) = free_ports(1)
    ep = f"tcp/127.0.0.1:{port}"
    creds = tmp_path / "users.txt"
    creds.write_text("island:s3cret\n")
    router = ZenohSettings(
        mode="router", listen=[ep], credentials_file=str(creds), user="island", password="s3cret"
    )
    good = ZenohSettings(mode="client", connect=[ep], user="island", password="s3cret")
    assert round_trip(router, good) == b"hello"
    bad = ZenohSettings(
        mode="client", connect=[ep], user="island", password="wrong", connect_timeout_ms=500
    )
    with open_session(router), pytest.raises(ZenohError, match=ep):
        with open_session(bad):
            pass


def make_certs(tmp_path):
    """A CA and a v3 server certificate for 127.0.0.1 / localhost."""
    ext = tmp_path / "ext.cnf"
    ext.write_text("basicConstraints=CA:FALSE\nsubjectAltName=DNS:localhost,IP:127.0.0.1\n")

    def run(*args):
        subprocess.run(["openssl", *args], check=True, capture_output=True, cwd=tmp_path)

    run(
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=islandgp-test-ca",
    )
    run(
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
    )
    run(
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "ext.cnf",
    )
    return tmp_path / "ca.pem", tmp_path / "server.pem", tmp_path / "server.key"


def test_tls_between_router_and_client(tmp_path):
    """With TLS a client that trusts the CA talks to the router over tls/; plain tcp/ to
    the TLS port does not connect."""
    ca, cert, key = make_certs(tmp_path)
    (port,) = free_ports(1)
    router = ZenohSettings(
        mode="router",
        listen=[f"tls/localhost:{port}"],
        tls_certificate=str(cert),
        tls_private_key=str(key),
    )
    client = ZenohSettings(mode="client", connect=[f"tls/localhost:{port}"], tls_root_ca=str(ca))
    assert round_trip(router, client) == b"hello"
    plain = ZenohSettings(mode="client", connect=[f"tcp/127.0.0.1:{port}"], connect_timeout_ms=500)
    with open_session(router), pytest.raises(ZenohError, match=f"tcp/127.0.0.1:{port}"):
        with open_session(plain):
            pass


def test_the_compose_certificate_script_makes_what_zenoh_accepts(tmp_path):
    """deploy/compose/make-certs.sh (what `make up TLS=1` runs): its router certificate
    serves TLS to a client that trusts its CA, by name and by address, names the extra
    hosts given, keeps the keys private, and a second run keeps the certificates."""
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "deploy" / "compose" / "make-certs.sh"
    out = tmp_path / "tls"
    subprocess.run([str(script), str(out), "10.0.0.5", "main.lan"], check=True, timeout=120)
    text = subprocess.run(
        ["openssl", "x509", "-in", str(out / "router.pem"), "-noout", "-text"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "DNS:router" in text and "IP Address:10.0.0.5" in text and "DNS:main.lan" in text
    assert (out / "router.key").stat().st_mode & 0o077 == 0
    assert (out / "ca.key").stat().st_mode & 0o077 == 0
    before = (out / "router.pem").read_bytes()
    subprocess.run([str(script), str(out)], check=True, timeout=60)
    assert (out / "router.pem").read_bytes() == before
    (port,) = free_ports(1)
    router = ZenohSettings(
        mode="router",
        listen=[f"tls/0.0.0.0:{port}"],
        tls_certificate=str(out / "router.pem"),
        tls_private_key=str(out / "router.key"),
    )
    for host in ("localhost", "127.0.0.1"):
        client = ZenohSettings(
            mode="client", connect=[f"tls/{host}:{port}"], tls_root_ca=str(out / "ca.pem")
        )
        assert round_trip(router, client) == b"hello", host


def test_config_stays_on_loopback_without_multicast():
    """The helper turns multicast scouting off and uses only the endpoints given."""
    cfg = make_config(ZenohSettings(mode="peer", listen=["tcp/127.0.0.1:0"]))
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert cfg.get_json("mode") == '"peer"'
    on = make_config(ZenohSettings(multicast=True))
    assert on.get_json("scouting/multicast/enabled") == "true"


@pytest.mark.parametrize(
    "data, fault",
    [
        ({"connect": ["127.0.0.1:7447"]}, "tcp/HOST:PORT"),
        ({"mode": "client"}, "needs at least one connect endpoint"),
        ({"user": "u"}, "user and password"),
        ({"mode": "bridge"}, "mode"),
    ],
)
def test_bad_connection_settings_are_named(data, fault):
    """Bad connection settings are refused with the field and the reason."""
    with pytest.raises(SettingsError, match=fault):
        parse_settings(ZenohSettings, data)
