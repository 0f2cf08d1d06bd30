"""Several hosts on one machine: Linux network namespaces on a bridge, each its own address.

For trying a multi-host deployment (and testing it) without more machines. Needs root and
iproute2. Host i lives in namespace `{name}-h{i}` with address `10.X.Y.(10+i)`; this
process (the root namespace) sits on the bridge at `10.X.Y.1` and reaches them all::

    with VirtualHosts(3) as hosts:
        router = subprocess.Popen(hosts.command(1, ["shapegrasp", "router", "--listen",
                                                     f"tcp/{hosts.address(1)}:7447"]))
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
from collections.abc import Sequence


def unavailable_reason() -> str | None:
    """Why namespaces cannot be made here, or None when they can."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "network namespaces need iproute2's ip command"
    probe = f"sgprobe{secrets.token_hex(3)}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _ip(*arguments: str) -> None:
    subprocess.run(["ip", *arguments], check=True, capture_output=True, text=True)


class VirtualHosts:
    """`count` namespaces, each joined to a bridge in the root namespace by a veth pair."""

    def __init__(self, count: int) -> None:
        self.count = count
        self.name = f"sg{secrets.token_hex(3)}"
        self.subnet = f"10.{secrets.randbelow(64) + 64}.{secrets.randbelow(256)}"
        self._bridge = f"{self.name}br"

    def namespace(self, host: int) -> str:
        return f"{self.name}-h{host}"

    def address(self, host: int) -> str:
        """Host `host`'s address (1-based); 0 is this process, on the bridge."""
        return f"{self.subnet}.{1 if host == 0 else 10 + host}"

    def command(self, host: int, argv: Sequence[str]) -> list[str]:
        """`argv` run inside host `host`."""
        return ["ip", "netns", "exec", self.namespace(host), *argv]

    def __enter__(self) -> VirtualHosts:
        try:
            _ip("link", "add", "name", self._bridge, "type", "bridge")
            _ip("addr", "add", f"{self.address(0)}/24", "dev", self._bridge)
            _ip("link", "set", self._bridge, "up")
            for host in range(1, self.count + 1):
                namespace, outside = self.namespace(host), f"{self.name}v{host}"
                _ip("netns", "add", namespace)
                _ip(
                    "link",
                    "add",
                    outside,
                    "type",
                    "veth",
                    "peer",
                    "name",
                    "eth0",
                    "netns",
                    namespace,
                )
                _ip("link", "set", outside, "master", self._bridge, "up")
                _ip("-n", namespace, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
                _ip("-n", namespace, "link", "set", "eth0", "up")
                _ip("-n", namespace, "link", "set", "lo", "up")
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        """Remove every namespace (their veth ends go with them) and the bridge."""
        for host in range(1, self.count + 1):
            subprocess.run(["ip", "netns", "del", self.namespace(host)], capture_output=True)
        subprocess.run(["ip", "link", "del", self._bridge], capture_output=True)
