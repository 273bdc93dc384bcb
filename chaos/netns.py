"""Hosts on one machine: network namespaces joined by veth links to one bridge.

The hub namespace holds a bridge, the router and the world; every robot gets a host
namespace of its own with one veth link to that bridge, and the harness (in the root
namespace) has one too, as an observer host.  Robots reach the router and each other
over explicit TCP endpoints on this private subnet.  Taking a host's link down
partitions it from every other host, as a cut cable would; bringing it up heals it.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import secrets
import shutil
import subprocess
from dataclasses import dataclass, field

from chaos.errors import NetnsError

PREFIX = "swarm-chaos-"
SUBNET_BASE = "10.231"
"""Third octet chosen per topology, so that concurrent runs do not share a subnet."""


def _ip(*args: str) -> str:
    try:
        done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetnsError(f"ip {' '.join(args)}: {exc}") from exc
    if done.returncode != 0:
        raise NetnsError(f"ip {' '.join(args)}: {done.stderr.strip()}")
    return done.stdout


def require_root() -> None:
    """Namespaces and veth links need root (CAP_NET_ADMIN) and iproute2."""
    if os.geteuid() != 0:
        raise NetnsError("network namespaces need root: run as root (or without --netns)")
    if shutil.which("ip") is None:
        raise NetnsError("the `ip` command (iproute2) is not installed")


def _free_octet() -> int:
    used = _ip("-4", "-o", "addr", "show")
    for octet in range(10, 250):
        if f" {SUBNET_BASE}.{octet}." not in used:
            return octet
    raise NetnsError(f"no free {SUBNET_BASE}.x.0/24 subnet left for a topology")


@dataclass
class Topology:
    """One hub namespace with a bridge, host namespaces added one by one, an observer link."""

    tag: str = field(default_factory=lambda: secrets.token_hex(2))
    octet: int = 0
    hosts: dict[int, str] = field(default_factory=dict)
    """Host number (the robot id) -> namespace name."""
    _down: set[int] = field(default_factory=set)
    _created: list[str] = field(default_factory=list)

    @property
    def hub(self) -> str:
        return f"{PREFIX}{self.tag}-hub"

    @property
    def hub_ip(self) -> str:
        return f"{SUBNET_BASE}.{self.octet}.1"

    @property
    def observer_ip(self) -> str:
        return f"{SUBNET_BASE}.{self.octet}.2"

    def host_ip(self, host: int) -> str:
        """Hosts are numbered by robot id; addresses .10 to .249 of the subnet."""
        if not 0 <= host <= 239:
            raise NetnsError(f"host {host} is outside 0..239 (one /24 subnet per topology)")
        return str(ipaddress.ip_address(f"{SUBNET_BASE}.{self.octet}.10") + host)

    @property
    def _observer_link(self) -> str:
        return f"sc{self.tag}obs"

    def create(self) -> Topology:
        require_root()
        self.octet = self.octet or _free_octet()
        self._netns_add(self.hub)
        _ip("-n", self.hub, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.hub, "addr", "add", f"{self.hub_ip}/24", "dev", "br0")
        _ip("-n", self.hub, "link", "set", "br0", "up")
        _ip(
            "link",
            "add",
            self._observer_link,
            "type",
            "veth",
            "peer",
            "name",
            "obs",
            "netns",
            self.hub,
        )
        _ip("-n", self.hub, "link", "set", "obs", "master", "br0", "up")
        _ip("addr", "add", f"{self.observer_ip}/24", "dev", self._observer_link)
        _ip("link", "set", self._observer_link, "up")
        return self

    def _netns_add(self, name: str) -> None:
        _ip("netns", "add", name)
        self._created.append(name)
        _ip("-n", name, "link", "set", "lo", "up")

    def add_host(self, host: int) -> str:
        """A namespace for one robot, linked to the hub's bridge (idempotent)."""
        if host in self.hosts:
            return self.hosts[host]
        ip = self.host_ip(host)
        name = f"{PREFIX}{self.tag}-h{host}"
        self._netns_add(name)
        _ip(
            "-n",
            self.hub,
            "link",
            "add",
            f"h{host}",
            "type",
            "veth",
            "peer",
            "name",
            "eth0",
            "netns",
            name,
        )
        _ip("-n", self.hub, "link", "set", f"h{host}", "master", "br0", "up")
        _ip("-n", name, "addr", "add", f"{ip}/24", "dev", "eth0")
        _ip("-n", name, "link", "set", "eth0", "up")
        self.hosts[host] = name
        return name

    def exec_prefix(self, host: int | None) -> list[str]:
        """Command prefix that runs a program on `host` (None: the hub)."""
        return ["ip", "netns", "exec", self.hub if host is None else self.hosts[host]]

    def set_link(self, host: int, up: bool) -> None:
        """Partition (up=False) or heal one host: its only link, on the hub's side."""
        if host not in self.hosts:
            raise NetnsError(f"no host {host} in topology {self.tag}")
        _ip("-n", self.hub, "link", "set", f"h{host}", "up" if up else "down")
        (self._down.discard if up else self._down.add)(host)

    def partitioned(self) -> set[int]:
        return set(self._down)

    def close(self) -> None:
        """Delete every namespace made here (their veth links go with them); idempotent."""
        errors = []
        if self._created:  # the root side at once: a namespace's own links go asynchronously
            with contextlib.suppress(NetnsError):
                _ip("link", "del", self._observer_link)
        for name in reversed(self._created):
            try:
                _ip("netns", "del", name)
            except NetnsError as exc:
                errors.append(str(exc))
        self._created.clear()
        self.hosts.clear()
        if errors:
            raise NetnsError("; ".join(errors))


def leftover_namespaces() -> list[str]:
    """Namespaces of this harness still present (for example after a kill -9 of a run)."""
    out = _ip("netns", "list")
    return [line.split()[0] for line in out.splitlines() if line.startswith(PREFIX)]
