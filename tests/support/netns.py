"""Machines on a private LAN of their own, on one box: Linux network namespaces.

`Lan()` makes a hub namespace holding a bridge; `lan.machine(name, octet)` makes a
namespace joined to the bridge by a veth pair, with the address `10.231.<net>.<octet>/24`
on its `eth0`; `lan.run(name, argv, ...)` starts a process inside it (`ip netns exec`
execs the command, so the Popen's pid is the process's own); `lan.link(name, up)` pulls a
machine's cable out and plugs it back (`ip link set eth0 down|up` inside it: its route to
the LAN goes, so its connections stall and new ones fail at once).

The root namespace is never touched: each veth pair is created straight inside its two
namespaces, and no namespace has a route off the LAN, so no traffic leaves the machine.
Names carry this process's id and a random part, so runs never collide. `close()` stops
whatever still runs inside the namespaces (only this run's processes can be there) and
deletes them, whatever happened before.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time


def unavailable() -> str | None:
    """Why this machine cannot make network namespaces here, or None."""
    if not sys.platform.startswith("linux"):
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "making network namespaces needs root (run the test as root)"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) to make network namespaces with"
    return None


class LanError(RuntimeError):
    """An `ip` command failed (the message has the command and what it said)."""


def ip(*args: str) -> str:
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise LanError(f"ip {' '.join(args)}: {r.stderr.strip() or r.returncode}")
    return r.stdout


class Lan:
    def __init__(self, net: int | None = None):
        self.tag = f"igp{os.getpid() % 100000}{random.getrandbits(16):04x}"
        self.net = net if net is not None else random.randrange(1, 255)
        self.namespaces: list[str] = []
        self.machines: dict[str, str] = {}  # name -> address
        self.hub = self._namespace("hub")
        ip("-n", self.hub, "link", "add", "br0", "type", "bridge")
        ip("-n", self.hub, "link", "set", "br0", "up")

    def _namespace(self, name: str) -> str:
        ns = f"{self.tag}-{name}"
        ip("netns", "add", ns)
        self.namespaces.append(ns)
        ip("-n", ns, "link", "set", "lo", "up")
        return ns

    def ns(self, name: str) -> str:
        return f"{self.tag}-{name}"

    def address(self, name: str) -> str:
        return self.machines[name]

    def machine(self, name: str, octet: int) -> str:
        """A machine on the LAN; returns its address."""
        ns = self._namespace(name)
        port = f"v-{name}"[:15]
        pair = ["eth0", "netns", ns, "type", "veth", "peer", "name", port, "netns", self.hub]
        ip("link", "add", *pair)
        ip("-n", self.hub, "link", "set", port, "master", "br0")
        ip("-n", self.hub, "link", "set", port, "up")
        addr = f"10.231.{self.net}.{octet}"
        ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
        ip("-n", ns, "link", "set", "eth0", "up")
        self.machines[name] = addr
        return addr

    def argv(self, name: str, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.ns(name), *argv]

    def run(self, name: str, argv: list[str], **popen) -> subprocess.Popen:
        return subprocess.Popen(self.argv(name, argv), **popen)

    def link(self, name: str, up: bool) -> None:
        ip("-n", self.ns(name), "link", "set", "eth0", "up" if up else "down")

    def close(self) -> None:
        for ns in self.namespaces:
            self._stop_inside(ns)
        for ns in reversed(self.namespaces):
            try:
                ip("netns", "del", ns)
            except LanError:
                pass
        self.namespaces = []

    @staticmethod
    def _stop_inside(ns: str) -> None:
        """SIGTERM, then SIGKILL, whatever still runs in `ns` (this run's own processes:
        nothing else can be inside its namespaces)."""
        for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 2.0)):
            try:
                pids = [int(p) for p in ip("netns", "pids", ns).split()]
            except LanError:
                return
            if not pids:
                return
            for pid in pids:
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(_alive(p) for p in pids):
                time.sleep(0.1)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie child of ours counts as gone
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
